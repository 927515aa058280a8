"""stable-baselines3: the training envs of a config (:mod:`.envs`), the parameter-sharing
VecEnv (:mod:`.shared_vec_env`), models and their export (:mod:`.model`) and the trainer
with its callbacks (:mod:`.training`). Nothing is imported here, so importing
:mod:`uav_attitude_env.agents` loads neither torch nor stable-baselines3.
"""
