"""Tianshou 2.1 DDPG (high-level API) on the registered centralised Gymnasium id."""

from tianshou.highlevel.config import OffPolicyTrainingConfig
from tianshou.highlevel.env import EnvFactoryRegistered, VectorEnvType
from tianshou.highlevel.experiment import DDPGExperimentBuilder, ExperimentConfig

import uav_attitude_env  # noqa: F401  (registers the Gymnasium ids)

if __name__ == "__main__":
    experiment = ExperimentConfig(seed=0, device="cpu", watch=False, persistence_enabled=False)
    training = OffPolicyTrainingConfig(max_epochs=1, epoch_num_steps=2000, num_training_envs=2,
                                       num_test_envs=1, buffer_size=10_000,
                                       collection_step_num_env_steps=200, batch_size=64,
                                       start_timesteps=500, test_step_num_episodes=1)
    env = EnvFactoryRegistered(task="uav_attitude_env/CoopAttitude-v0",
                               venv_type=VectorEnvType.DUMMY, max_cycles=200)
    result = DDPGExperimentBuilder(env, experiment, training).build().run()
    print("Tianshou DDPG ran:", result.trainer_result)
