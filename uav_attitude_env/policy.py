"""One interface for every policy, classical or learned (SB3 ``predict`` style).

A policy acts on the joint observation dict of all followers (the paper's law (C) needs
every agent's sliding variable) and returns **physical torques in N·m** per agent. The
environment's action scaling is applied by :func:`torques_to_actions`, so classical and
learned policies go through the same clipping and saturation accounting.

Policies may keep state (observer integrators). ``reset(seed, nominal)`` starts an
episode; ``nominal`` is the episode's :class:`~uav_attitude_env.scenario.NominalModel`
(graph, J*, dt, torque limit) - the only model knowledge a policy gets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.scenario import NominalModel

__all__ = ["Policy", "torques_to_actions", "agent_index", "ZeroPolicy", "RandomPolicy"]


def agent_index(name: str) -> int:
    """Row index of an agent id ``"follower_<i>"`` (ids at the API, integers inside)."""
    try:
        return int(str(name).rsplit("_", 1)[1])
    except (IndexError, ValueError):
        raise ValueError(f"agent name {name!r} is not of the form 'follower_<i>'") from None


class Policy:
    """Base class. Subclasses implement :meth:`act` (and :meth:`reset` if stateful)."""

    #: short identifier used in leaderboards
    policy_id: str = "policy"

    def __init__(self, nominal: NominalModel | None = None) -> None:
        self.nominal = nominal

    def reset(self, seed: int | None = None, nominal: NominalModel | None = None) -> None:
        """Start an episode. ``nominal`` replaces the model knowledge if given."""
        if nominal is not None:
            self.nominal = nominal

    def act(self, observations: dict[str, NDArray]) -> dict[str, NDArray[np.float64]]:
        """Joint action: ``{agent: torque (3,) N·m}`` for every agent in ``observations``."""
        raise NotImplementedError

    def config(self) -> dict[str, Any]:
        """JSON-serialisable configuration (recorded in results and datasets)."""
        return {}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style adapter: stacked observations ``(N, 21)`` → stacked torques ``(N, 3)``.

        Returns ``(actions, state)`` like ``stable_baselines3`` policies. Agents are
        ``follower_0..follower_{N-1}`` in row order.
        """
        obs = np.asarray(observation)
        acts = self.act({f"follower_{i}": obs[i] for i in range(obs.shape[0])})
        return np.stack([acts[f"follower_{i}"] for i in range(obs.shape[0])]), state


def torques_to_actions(torques: dict[str, NDArray], torque_limit: NDArray,
                       action_mode: str = "normalized") -> dict[str, NDArray[np.float32]]:
    """Physical torques (N·m) → env actions (``u / torque_limit`` in normalized mode).

    Not clipped here: the env clips and reports saturation in ``infos[...]["saturated"]``.
    """
    if action_mode == "torque":
        return {a: np.asarray(u, dtype=np.float32) for a, u in torques.items()}
    lim = np.asarray(torque_limit, dtype=np.float64)
    return {a: (np.asarray(u, dtype=np.float64) / lim).astype(np.float32) for a, u in torques.items()}


class ZeroPolicy(Policy):
    """Floor: zero torque."""

    policy_id = "zero"

    def act(self, observations):
        return {a: np.zeros(3) for a in observations}


class RandomPolicy(Policy):
    """Floor: torques uniform in ``±torque_limit``, seeded by :meth:`reset`."""

    policy_id = "random"

    def __init__(self, nominal: NominalModel | None = None) -> None:
        super().__init__(nominal)
        self._rng = np.random.default_rng()

    def reset(self, seed=None, nominal=None):
        super().reset(seed, nominal)
        self._rng = np.random.default_rng(seed)

    def act(self, observations):
        lim = self.nominal.torque_limit if self.nominal is not None else np.ones(3)
        return {a: self._rng.uniform(-lim, lim) for a in observations}
