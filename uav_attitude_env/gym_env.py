"""Gymnasium single-agent (centralised) form: all followers as one agent.

:class:`CentralizedEnv` is the one centralised view of a PettingZoo ``ParallelEnv`` with
this project's conventions: observation = the N per-follower observations concatenated
in ``possible_agents`` order, action = the N per-follower actions concatenated, reward =
the team reward (the sum over followers), ``terminated``/``truncated`` = "any follower",
``info`` = the per-agent infos stacked into arrays with a leading agent axis (e.g.
``info["attitude"]`` is ``(N, 4)``, which is what Minari records) plus
``info["agent_rewards"]``. :class:`CoopAttitudeEnv` is it over
:class:`~uav_attitude_env.env.CoopAttitudeParallelEnv`, registered with Gymnasium as
``uav_attitude_env/CoopAttitude-v0`` and friends.

Seeding (Gymnasium's contract): ``reset(seed=s)`` seeds the wrapped env with ``s``; the
first ``reset()`` without a seed draws one from ``np_random``; later unseeded resets let
the wrapped env's generator continue.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.scenario import NominalModel, Scenario
from uav_attitude_env.task import DEFAULT_TASK, Task

__all__ = ["CentralizedEnv", "CoopAttitudeEnv", "stack_infos", "tile_box"]


def tile_box(box: gymnasium.spaces.Box, n: int) -> gymnasium.spaces.Box:
    """The Box of ``n`` concatenated copies of a 1-D float32 ``box``."""
    return gymnasium.spaces.Box(np.tile(box.low, n), np.tile(box.high, n), dtype=np.float32)


def stack_infos(infos: dict[str, dict], agents: list[str]) -> dict[str, Any]:
    """Stack per-agent info dicts into arrays with a leading agent axis (``t`` stays a float)."""
    out: dict[str, Any] = {}
    first = infos[agents[0]]
    for key, v in first.items():
        if key == "t":
            out[key] = float(v)
        else:
            out[key] = np.array([infos[a][key] for a in agents])
    return out


class CentralizedEnv(gymnasium.Env):
    """Centralised Gymnasium view of a ParallelEnv (module docstring).

    Args:
        par: the parallel env (all its agents must stay alive until the episode ends).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(self, par: Any) -> None:
        self.par = par
        self.render_mode = getattr(par, "render_mode", None)
        self._agents = list(par.possible_agents)
        n = len(self._agents)
        osp, asp = par.observation_space(self._agents[0]), par.action_space(self._agents[0])
        self._odim, self._adim = osp.shape[0], asp.shape[0]
        self.observation_space = tile_box(osp, n)
        self.action_space = tile_box(asp, n)
        self._started = False

    @property
    def agents(self) -> list[str]:
        return self._agents

    def joint_actions(self, action: Any) -> dict[str, NDArray]:
        """The per-agent action dict of a centralised action (shape checked)."""
        a = np.asarray(action, dtype=np.float64)
        n, d = len(self._agents), self._adim
        if a.shape != (d * n,):
            raise ValueError(f"action: expected shape ({d * n},), got {a.shape}")
        return {ag: a[d * i:d * i + d] for i, ag in enumerate(self._agents)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and not self._started:  # first reset unseeded: draw from np_random
            seed = int(self.np_random.integers(2**31))
        self._started = True
        obs, infos = self.par.reset(seed=seed, options=options)
        info = stack_infos(infos, self._agents)
        info["agent_rewards"] = np.zeros(len(self._agents))  # same keys as every step's info
        return np.concatenate([obs[a] for a in self._agents]), info

    def step(self, action):
        obs, rew, term, trunc, infos = self.par.step(self.joint_actions(action))
        info = stack_infos(infos, self._agents)
        info["agent_rewards"] = np.array([rew[a] for a in self._agents])
        o = (np.concatenate([obs[a] for a in self._agents]) if obs
             else np.zeros(self.observation_space.shape, np.float32))
        return (o, float(sum(rew.values())), bool(any(term.values())),
                bool(any(trunc.values())), info)

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()


class CoopAttitudeEnv(CentralizedEnv):
    """Centralised Gymnasium env over :class:`CoopAttitudeParallelEnv` (see its manual).

    Args: as :class:`~uav_attitude_env.env.CoopAttitudeParallelEnv`.
    """

    def __init__(self, scenario: str | Scenario = "paper2022", render_mode: str | None = None,
                 action_mode: str = "normalized", max_cycles: int | None = None,
                 task: Task = DEFAULT_TASK, **overrides: Any) -> None:
        super().__init__(CoopAttitudeParallelEnv(scenario, render_mode, action_mode,
                                                 max_cycles, task, **overrides))

    @property
    def scenario(self) -> Scenario:
        return self.par.scenario or self.par.family

    @property
    def nominal_model(self) -> NominalModel:
        return self.par.nominal_model
