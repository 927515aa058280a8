"""The closed choices of training and of saved agents, written once.

Every module of this package (the config, the CLI, the saved-agent format, the loaders)
takes its lists from here. Plug-ins are data (``"module:attribute"`` strings, resolved by
:func:`uav_attitude_env.registry.import_attr`, like Gymnasium's ``entry_point``), so this module and
:mod:`~uav_attitude_env.agents.config` import no trainer.
"""

from __future__ import annotations

__all__ = ["MODES", "LAYOUTS", "ALGO_NAMES", "FRAMEWORKS", "ACTIVATIONS", "OUTPUTS",
           "LR_SCHEDULES", "DEFAULT_LAYOUT", "FIXED_LAYOUT", "ACTOR_MODES", "EXPERT_MODES",
           "TRAINERS", "FRAMEWORK_CHECKS"]

#: what is learned (``TrainConfig.mode``, ``agent.json``'s ``mode``): a network acting
#: for the team (``centralized``) or for each follower (``shared``), a residual on the
#: expert, the expert's gains, or behaviour cloning of the expert
MODES = ("centralized", "shared", "residual", "gains", "bc")
#: how the network's rows map onto followers: one row per env (``centralized``, inputs
#: ``D·N``) or one row per follower (``shared``, parameter sharing, any N)
LAYOUTS = ("centralized", "shared")
#: the modes whose network acts directly (no expert)
ACTOR_MODES = ("centralized", "shared", "bc")
#: the modes that wrap the classical expert
EXPERT_MODES = ("residual", "gains")
#: the layout of a mode when none is given, and the modes that allow only one
DEFAULT_LAYOUT = {"centralized": "centralized", "shared": "shared", "residual": "shared",
                  "gains": "centralized", "bc": "centralized"}
FIXED_LAYOUT = {"centralized": "centralized", "shared": "shared", "gains": "centralized",
                "bc": "centralized"}
ALGO_NAMES = ("ppo", "sac", "td3")
ACTIVATIONS = ("tanh", "relu")
#: the actor's output squashing: ``clip`` (PPO's deterministic action), ``tanh`` (SAC/TD3)
OUTPUTS = ("clip", "tanh")
LR_SCHEDULES = ("constant", "linear")

#: ``framework -> "module:function"`` of its trainer, called as
#: ``fn(cfg, progress=..., overwrite=..., **options)`` by :func:`agents.train.train`
TRAINERS: dict[str, str] = {
    "sb3": "uav_attitude_env.agents.sb3.training:train_sb3",
    "rllib": "uav_attitude_env.agents.rllib:train_rllib",
    "fast": "uav_attitude_env.agents.fast_ppo:train_fast",
}
FRAMEWORKS = tuple(TRAINERS)
#: ``framework -> "module:function"`` of a config check beyond TrainConfig's own, called
#: as ``fn(cfg)`` (``fast`` also when a config sets ``fast`` options)
FRAMEWORK_CHECKS: dict[str, str] = {
    "fast": "uav_attitude_env.agents.fast_ppo:check_fast_config",
}

