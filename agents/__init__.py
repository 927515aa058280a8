"""Learned agents: SB3 training (centralised, parameter sharing), residual RL on the
expert, gain tuning, behaviour cloning, recipes, and the safe saved-agent format.

This is the only package that imports torch and stable-baselines3, and it does so lazily:
importing it (as the CLI does to register ``train``) loads neither.

* :func:`load_policy` – an exported agent directory as a
  :class:`~uav_attitude_env.policy.Policy` outputting torques in N·m (no unpickling;
  ``trust_pickle=True`` for SB3 ``model.zip`` files you made yourself).
* :mod:`~uav_attitude_env.agents.config` – :class:`TrainConfig` and the recipes;
  :mod:`~uav_attitude_env.agents.constants` – the methods, layouts (and their allowed pairs), algorithms and trainers.
* :mod:`~uav_attitude_env.agents.train` – :func:`train`, which hands a config to its
  framework's trainer: :mod:`~uav_attitude_env.agents.sb3` (stable-baselines3),
  :mod:`~uav_attitude_env.agents.rllib`, :mod:`~uav_attitude_env.agents.fast_ppo`,
  :mod:`~uav_attitude_env.agents.fast_sac`.
* :mod:`~uav_attitude_env.agents.runs` – output folders, checkpoints, model selection.
* :mod:`~uav_attitude_env.agents.saved` – the saved-agent format and its loading.
* :mod:`~uav_attitude_env.agents.methods` – residual RL, gain tuning, behaviour cloning.
* :mod:`~uav_attitude_env.agents.benchmarl` – the BenchMARL task (``[marl]`` extra).
* :mod:`~uav_attitude_env.agents.report` – reading and plotting what runs wrote.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uav_attitude_env.policy import Policy

__all__ = ["load_policy"]


def load_policy(path: str | Path, trust_pickle: bool = False) -> Policy:
    """Load a saved agent as a Policy (see :func:`uav_attitude_env.agents.saved.loading.load_policy`)."""
    from uav_attitude_env.agents.saved.loading import load_policy as _load

    return _load(path, trust_pickle=trust_pickle)
