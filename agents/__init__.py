"""Learned agents: SB3 training (centralised, parameter sharing), residual RL on the
expert, gain tuning, and behaviour cloning.

This is the only package that imports torch and stable-baselines3, and it does so lazily:
importing ``agents`` (as the CLI does to register ``train``) loads neither.

* :func:`load_policy` – a saved agent (``DIR``, ``DIR/model.zip`` or a checkpoint) as a
  :class:`~uav_attitude_env.policy.Policy` outputting torques in N·m.
* :mod:`agents.train` – :class:`~agents.train.TrainConfig` and :func:`~agents.train.train`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uav_attitude_env.policy import Policy

__all__ = ["load_policy"]


def load_policy(path: str | Path) -> Policy:
    """Load a trained agent as a Policy (see :func:`agents.policies.load_policy`)."""
    from uav_attitude_env.agents.policies import load_policy as _load

    return _load(path)
