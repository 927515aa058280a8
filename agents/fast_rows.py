"""The rows the fast trainer (:mod:`~uav_attitude_env.agents.fast_ppo`) learns on.

:class:`_Rows` stacks the follower rows of one or more batched envs (``fast.mix``);
:class:`_ResidualRows` is the expert plus a learned residual on one batched env
(``method = "residual"``); :func:`_stagger` spreads the episodes over the horizon before the
first rollout (``fast.stagger``). Each gives ``(R, D)`` observation rows and takes
``(R, A)`` actions in [−1, 1].
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from uav_attitude_env.agents.config import TrainConfig

__all__: list[str] = []


class _Rows:
    """The follower rows of one or more batched envs (``fast.mix``) as one batch:
    ``(R, D)`` observations and ``(R,)`` rewards and episode ends, ``R = Σ B_e·N_e``
    (env ``e`` first, in its ``(B, N)`` order)."""

    def __init__(self, envs: list[Any]) -> None:
        self.envs = envs
        for what, vals in (("observation width", {e.single_observation_space.shape[0] for e in envs}),
                           ("action size", {e.single_action_space.shape[0] for e in envs}),
                           ("control step", {e.family.control_dt for e in envs})):
            if len(vals) > 1:
                raise ValueError(f"fast.mix: the scenarios differ in their {what} "
                                 f"({sorted(vals)}); they must share it")
        self.D = envs[0].single_observation_space.shape[0]
        self.A = envs[0].single_action_space.shape[0]
        self.dt = envs[0].family.control_dt
        self.Bs = [e.num_envs for e in envs]
        self.Ns = [e.num_followers for e in envs]
        self.cuts = np.cumsum([0] + [b * n for b, n in zip(self.Bs, self.Ns)])
        self.R = int(self.cuts[-1])
        self.num_envs = sum(self.Bs)

    def reset(self, seed: int) -> np.ndarray:
        """Env ``j`` of the stack gets seed ``seed + j``."""
        off = np.cumsum([0] + self.Bs)
        return np.concatenate([e.reset(seed=seed + int(o))[0].reshape(-1, self.D)
                               for e, o in zip(self.envs, off)])

    def stagger(self, obs: np.ndarray) -> np.ndarray:
        parts = [_stagger(e, obs[a:b].reshape(e.num_envs, e.num_followers, self.D))
                 for e, a, b in zip(self.envs, self.cuts[:-1], self.cuts[1:])]
        return np.concatenate([p.reshape(-1, self.D) for p in parts])

    def step(self, a: np.ndarray):
        """``(obs, reward, done, time-limit end, final obs, env return, env done)``; the
        last two per env: the followers' mean reward and whether its episode ended."""
        rs = [e.step(a[lo:hi].reshape(e.num_envs, e.num_followers, self.A))
              for e, lo, hi in zip(self.envs, self.cuts[:-1], self.cuts[1:])]
        cat = np.concatenate
        obs = cat([r.obs.reshape(-1, self.D) for r in rs])
        rew = cat([r.reward.reshape(-1) for r in rs])
        done = cat([np.repeat(r.done, n) for r, n in zip(rs, self.Ns)])
        tl = cat([np.repeat(r.truncated & ~r.terminated, n) for r, n in zip(rs, self.Ns)])
        final = cat([r.final_obs.reshape(-1, self.D) for r in rs]) if tl.any() else None
        env_ret = cat([r.reward.sum(axis=1) / n for r, n in zip(rs, self.Ns)])
        env_done = cat([r.done for r in rs])
        return obs, rew, done, tl, final, env_ret, env_done


class _ResidualRows:
    """Residual rows (``method = "residual"``) on one batched env, the interface of
    :class:`_Rows`: each follower row observes its 21 entries and ``clip(u_e/u_max)`` of
    the expert (24 floats, :func:`~uav_attitude_env.agents.methods.residual.residual_features`)
    and acts with a residual in [−1, 1]³; the torque is ``u_e + scale·gate·a⊙u_max``
    (:func:`~uav_attitude_env.agents.methods.residual.apply_residual`, the mapping of
    :class:`~uav_attitude_env.agents.methods.residual_vec.ResidualVecEnv` and of the
    saved :class:`~uav_attitude_env.agents.methods.residual.ResidualPolicy`), and the
    learner's reward is charged ``penalty·dt·‖a‖²``. Finished envs: the final
    observation's features use a copy of the expert (the live observer is not disturbed),
    then the expert restarts those envs with their new nominal model."""

    def __init__(self, env: Any, cfg: TrainConfig) -> None:
        from uav_attitude_env.agents.methods.residual import (
            EXPERT_FEATURES,
            check_residual_args,
            make_expert,
        )

        check_residual_args(cfg.residual_scale, cfg.residual_penalty, cfg.residual_gate)
        if env.single_action_space.shape[0] != 3:
            raise ValueError("mode 'residual': the scenario must take 3 torques per follower "
                             "(no communication.message_dim)")
        self.env = env
        self.expert = make_expert(cfg.expert, None, **dict(cfg.expert_kwargs))
        self.scale, self.penalty, self.gate = (float(cfg.residual_scale),
                                               float(cfg.residual_penalty), cfg.residual_gate)
        self.B, self.N = env.num_envs, env.num_followers
        self.num_envs, self.R, self.A = self.B, self.B * self.N, 3
        self.D = env.single_observation_space.shape[0] + EXPERT_FEATURES
        self.dt = env.family.control_dt
        self._obs = self._u = None

    def _restart(self, mask: np.ndarray | None = None) -> None:
        noms = self.env.nominal_models()
        if mask is None:
            self.expert.reset_batch(noms)
        else:
            self.expert.reset_envs(mask, [noms[b] for b in np.flatnonzero(mask)])
        self._lim = self.env.torque_limits[:, None, :]

    def _features(self, obs: np.ndarray) -> np.ndarray:
        from uav_attitude_env.agents.methods.residual import residual_features

        self._obs = obs
        self._u = self.expert.act_batch(obs)
        return residual_features(obs, self._u, self._lim).reshape(self.R, self.D)

    def reset(self, seed: int) -> np.ndarray:
        obs = self.env.reset(seed=seed)[0]
        self._restart()
        return self._features(obs)

    def stagger(self, obs: np.ndarray) -> np.ndarray:
        """:func:`_stagger` with zero torque, then the expert restarts on every env (its
        observer starts at the staggered state)."""
        raw = _stagger(self.env, self._obs)
        self._restart()
        return self._features(raw)

    def step(self, a: np.ndarray):
        from uav_attitude_env.agents.methods.residual import apply_residual, residual_features

        B, N, lim = self.B, self.N, self._lim
        u, res = apply_residual(self.expert, self._u, a.reshape(B, N, 3), self._obs, lim,
                                self.scale, self.gate)
        r = self.env.step(u / lim)
        env_rew = r.reward.reshape(-1)
        rew = env_rew - self.penalty * self.dt * np.sum(res * res, axis=2).reshape(-1)
        done = np.repeat(r.done, N)
        tl = np.repeat(r.truncated & ~r.terminated, N)
        final = None
        if r.done.any():
            if tl.any():
                shadow = copy.deepcopy(self.expert)
                final = residual_features(r.final_obs, shadow.act_batch(r.final_obs),
                                          lim).reshape(self.R, self.D)
            self._restart(r.done)
        env_ret = r.reward.sum(axis=1) / N
        return self._features(r.obs), rew, done, tl, final, env_ret, r.done


def _stagger(env, obs: np.ndarray) -> np.ndarray:
    """Spread the environments over the episode: env ``b`` first runs ``⌊b·H/B⌋`` steps
    with zero torque (``H`` the episode length; not counted as training steps). Without
    it all B episodes start and end together and every rollout of ``n_steps ≪ H`` holds
    states of one phase only (the transient, or the steady state), so consecutive updates
    fit different data."""
    B, H = env.num_envs, env.family.num_steps
    offsets = (np.arange(B) * H) // B
    zero = np.zeros((B, env.num_followers, env.single_action_space.shape[0]))
    for j in range(int(offsets.max())):
        r = env.step(zero, mask=offsets > j)
        live = offsets > j
        obs = np.where(live[:, None, None], r.obs, obs)
    return obs
