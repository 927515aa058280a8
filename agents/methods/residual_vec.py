"""Parameter-sharing residual RL: a ``VecEnvWrapper`` over :class:`agents.sb3.shared_vec_env.SharedPolicyVecEnv`.

Slot ``b·N + i`` is follower ``i`` of batched env ``b`` (as in the wrapped VecEnv). The
expert runs batch-first (``act_batch`` on ``(B, N, 21)``); each slot observes its 21 env
entries plus ``clip(u_expert,ᵢ / u_max, −1, 1)`` (24 float32) and acts with a residual
``aᵢ ∈ [−1, 1]³``; the executed torque is ``u_expert + scale·a⊙u_max`` (see
:mod:`agents.methods.residual`, whose observer sync and feature layout this reuses). Env ``b``
with a zero residual reproduces :class:`agents.methods.residual.ResidualParallelEnv` (and so the
expert) bit for bit.

Episode ends: the wrapped VecEnv resets finished envs in the same step; their
``terminal_observation`` is turned into features with a copy of the expert (so the
bootstrapped value sees the expert torque of the final state without disturbing the
live observer), and the expert is restarted for those envs with their new nominal model.
"""

from __future__ import annotations

import copy
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper
from uav_attitude_env.agents.methods.residual import (
    EXPERT_FEATURES,
    apply_residual,
    check_residual_args,
    make_expert,
    residual_features,
)
from uav_attitude_env.agents.sb3.shared_vec_env import SharedPolicyVecEnv

from uav_attitude_env.scenario import Scenario

__all__ = ["ResidualVecEnv"]


class ResidualVecEnv(VecEnvWrapper):
    """Residual actions on B batched envs × N followers (one SB3 slot per follower).

    Args:
        scenario: scenario name or :class:`Scenario`.
        num_envs: B, batched env copies (SB3 sees B·N slots).
        scale: residual authority (fraction of the torque limit), > 0.
        expert: baseline name; ``expert_kwargs`` its options.
        penalty: residual-magnitude cost weight (see :class:`agents.methods.residual.ResidualParallelEnv`).
        gate: residual gate ε (see :func:`agents.methods.residual.error_gate`), or None.
        **overrides: scenario overrides.
    """

    def __init__(self, scenario: str | Scenario = "paper2022", num_envs: int = 1,
                 scale: float = 0.1, expert: str = "fntsmc",
                 expert_kwargs: dict[str, Any] | None = None, penalty: float = 0.0,
                 gate: float | None = None, **overrides: Any) -> None:
        check_residual_args(scale, penalty, gate)
        self.penalty = float(penalty)
        self.gate = None if gate is None else float(gate)
        venv = SharedPolicyVecEnv(scenario, num_envs, **overrides)
        base = venv.observation_space
        hi = np.concatenate([base.high, np.ones(EXPERT_FEATURES, np.float32)])
        super().__init__(venv, observation_space=gymnasium.spaces.Box(-hi, hi, dtype=np.float32),
                         action_space=gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32))
        self.core = venv.core
        self.B, self.N = venv.num_batch_envs, venv.num_followers
        self.scale = float(scale)
        self.expert = make_expert(expert, None, **dict(expert_kwargs or {}))
        self._u: NDArray | None = None
        self._lim = np.ones((self.B, 1, 3))
        self._res = np.zeros((self.B, self.N, 3))
        self._obs_raw: NDArray | None = None

    def _restart_expert(self, mask: NDArray | None = None) -> None:
        noms = self.core.nominal_models()
        if mask is None or mask.all():
            self.expert.reset_batch(noms)
        else:  # a randomized family draws a new graph / J* for the finished envs
            new = (None if self.core.family.randomization is None
                   else [noms[b] for b in np.flatnonzero(mask)])
            self.expert.reset_envs(mask, new)
        self._lim = self.core.torque_limits[:, None, :]

    def _features(self, obs: NDArray) -> NDArray[np.float32]:
        o = np.asarray(obs).reshape(self.B, self.N, -1)
        self._obs_raw = o
        self._u = self.expert.act_batch(o)
        return residual_features(o, self._u, self._lim).reshape(self.B * self.N, -1)

    def reset(self) -> NDArray[np.float32]:
        obs = self.venv.reset()
        self._restart_expert()
        return self._features(obs)

    def step_async(self, actions: NDArray) -> None:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.B * self.N, 3):
            raise ValueError(f"actions: expected shape {(self.B * self.N, 3)}, got {a.shape}")
        lim = self._lim
        u, self._res = apply_residual(self.expert, self._u, a.reshape(self.B, self.N, 3),
                                      self._obs_raw, lim, self.scale, self.gate)
        self.venv.step_async((u / lim).astype(np.float32).reshape(self.B * self.N, 3))

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        if self.penalty > 0:
            dt = np.array([s.control_dt for s in self.core.scenarios])[:, None]
            cost = self.penalty * dt * np.sum(self._res * self._res, axis=2)
            rew = (rew - cost.reshape(-1)).astype(np.float32)
        done_env = np.asarray(dones).reshape(self.B, self.N)[:, 0]
        if done_env.any():
            final = np.array(obs, dtype=np.float32).reshape(self.B, self.N, -1)
            for b in np.flatnonzero(done_env):
                for i in range(self.N):
                    final[b, i] = infos[b * self.N + i]["terminal_observation"]
            shadow = copy.deepcopy(self.expert)
            feats_T = residual_features(final, shadow.act_batch(final), self._lim)
            for b in np.flatnonzero(done_env):
                for i in range(self.N):
                    infos[b * self.N + i]["terminal_observation"] = feats_T[b, i]
            self._restart_expert(done_env)
        return self._features(obs), rew, dones, infos
