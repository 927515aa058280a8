"""Gymnasium single-agent (centralised) form: all followers as one agent.

Observation: the N per-follower observations concatenated (``21·N`` float32). Action: the N
per-follower actions concatenated (``3·N``, same scaling). Reward: the team reward, the sum
of the followers' rewards. ``info`` stacks the per-agent infos into arrays (e.g.
``info["attitude"]`` is ``(N, 4)``), which is what Minari records.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.scenario import Scenario

__all__ = ["CoopAttitudeEnv", "stack_infos", "centralize_step"]


def stack_infos(infos: dict[str, dict], agents: list[str]) -> dict[str, Any]:
    """Stack per-agent info dicts into arrays with a leading agent axis."""
    out: dict[str, Any] = {}
    first = infos[agents[0]]
    for key, v in first.items():
        if isinstance(v, dict):
            out[key] = {k: np.array([infos[a][key][k] for a in agents]) for k in v}
        elif key == "t":
            out[key] = float(v)
        else:
            out[key] = np.array([infos[a][key] for a in agents])
    return out


def centralize_step(result: tuple, agents: list[str], obs_shape: tuple[int, ...]):
    """Turn a ParallelEnv ``step`` result into the centralised Gymnasium 5-tuple.

    Observations are concatenated in agent order (zeros once the episode is over and the
    env returns no agents), the reward is the team sum, ``terminated``/``truncated`` are
    "any agent", and ``info`` is :func:`stack_infos` plus ``agent_rewards``.
    """
    obs, rew, term, trunc, infos = result
    info = stack_infos(infos, agents)
    info["agent_rewards"] = np.array([rew[a] for a in agents])
    o = np.concatenate([obs[a] for a in agents]) if obs else np.zeros(obs_shape, np.float32)
    return o, float(sum(rew.values())), bool(any(term.values())), bool(any(trunc.values())), info


class CoopAttitudeEnv(gymnasium.Env):
    """Centralised Gymnasium env over :class:`CoopAttitudeParallelEnv` (see its manual)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(
        self,
        scenario: str | Scenario = "paper2022",
        render_mode: str | None = None,
        action_mode: str = "normalized",
        **overrides: Any,
    ) -> None:
        self.par = CoopAttitudeParallelEnv(scenario, render_mode, action_mode, **overrides)
        self.render_mode = render_mode
        n = self.par.num_followers
        a0 = self.par.possible_agents[0]
        osp, asp = self.par.observation_space(a0), self.par.action_space(a0)
        self.observation_space = gymnasium.spaces.Box(
            np.tile(osp.low, n), np.tile(osp.high, n), dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(
            np.tile(asp.low, n), np.tile(asp.high, n), dtype=np.float32)

    @property
    def agents(self) -> list[str]:
        return self.par.possible_agents

    @property
    def scenario(self) -> Scenario:
        return self.par.scenario or self.par.family

    @property
    def nominal_model(self):
        return self.par.nominal_model

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and self.par._rng is None:
            seed = int(self.np_random.integers(2**31))
        obs, infos = self.par.reset(seed=seed, options=options)
        return np.concatenate([obs[a] for a in self.agents]), stack_infos(infos, self.agents)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        n = self.par.num_followers
        if a.shape != (3 * n,):
            raise ValueError(f"action: expected shape ({3 * n},), got {a.shape}")
        acts = {ag: a[3 * i:3 * i + 3] for i, ag in enumerate(self.agents)}
        return centralize_step(self.par.step(acts), self.agents, self.observation_space.shape)

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()
