"""Gymnasium ``VectorEnv`` of the centralised form, over the batched shell.

B centralised envs (:class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`) in one array call:
observations ``(B, D·N)`` float32 (the N per-follower observations concatenated), actions
``(B, 3·N)``, rewards ``(B,)`` (the team reward). ``reset(seed=s)`` seeds env b with
``s + b``. Made by ``gymnasium.make_vec(id, num_envs=B,
vectorization_mode="vector_entry_point")``.

**Auto-reset.** ``NEXT_STEP`` by default, Gymnasium's own default, which its vector
wrappers (``NormalizeObservation``, ``FlattenObservation``, ``DtypeObservation`` …)
require: the step after an env finishes resets it (its action is ignored, its reward is 0
and its flags False) and returns the reset observation. ``autoreset_mode=SAME_STEP``
resets in the same step and reports the finished step in ``infos["final_obs"]`` /
``infos["final_info"]``. In both modes the results are exactly those of
``gymnasium.vector.SyncVectorEnv(..., autoreset_mode=...)`` over B ``CoopAttitudeEnv``
seeded ``s + b`` (tested), including the infos: per-key ``(B, ...)`` arrays with ``_key``
masks, the same keys at reset and at every step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from uav_attitude_env.batched import BatchedCoopAttitude, BatchStep, SeedArg
from uav_attitude_env.gym_env import tile_box
from uav_attitude_env.scenario import Scenario

__all__ = ["CoopAttitudeVectorEnv"]

_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


class CoopAttitudeVectorEnv(VectorEnv):
    """B centralised envs stepped in one call (see the module docstring).

    Args:
        scenario, num_envs, action_mode, overrides: see
            :class:`~uav_attitude_env.batched.BatchedCoopAttitude`.
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP`` (or their
            string values).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, scenario: str | Scenario = "paper2022", num_envs: int = 1,
                 action_mode: str = "normalized",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **overrides: Any) -> None:
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode: {autoreset_mode!r} not in "
                             f"{[m.value for m in _MODES]}") from None
        if mode not in _MODES:
            raise ValueError(f"autoreset_mode: {mode} is not supported; use one of "
                             f"{[m.value for m in _MODES]}")
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.core = BatchedCoopAttitude(scenario, num_envs, action_mode,
                                        autoreset=mode == AutoresetMode.SAME_STEP, **overrides)
        n = self.core.num_followers
        self.num_envs = self.core.num_envs
        self.single_observation_space = tile_box(self.core.single_observation_space, n)
        self.single_action_space = tile_box(self.core.single_action_space, n)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)

    @property
    def agents(self) -> list[str]:
        return self.core.possible_agents

    # ------------------------------------------------------------------ infos
    def _reset_values(self, info: dict[str, NDArray]) -> dict[str, NDArray]:
        """Per-key ``(B, ...)`` values of a reset (zeros for the per-step keys)."""
        B, N = self.num_envs, self.core.num_followers
        z3 = np.zeros((B, N, 3))
        vals = {"attitude": info["attitude"], "angular_velocity": info["angular_velocity"],
                "torque": z3, "attitude_error_deg": info["attitude_error_deg"],
                "disturbance": z3.copy(), "lumped_disturbance": z3.copy(),
                "saturated": np.zeros((B, N), dtype=bool), "t": info["t"]}
        for t in self.core.task.reward_terms:
            vals[f"reward/{t.name}"] = np.zeros((B, N))
        vals["agent_rewards"] = np.zeros((B, N))
        return vals

    @staticmethod
    def _step_values(r: BatchStep) -> dict[str, NDArray]:
        vals = {"attitude": r.attitude, "angular_velocity": r.angular_velocity,
                "torque": r.torque, "attitude_error_deg": r.attitude_error_deg,
                "disturbance": r.disturbance, "lumped_disturbance": r.lumped_disturbance,
                "saturated": r.saturated, "t": r.t}
        vals.update(r.term_info())
        vals["agent_rewards"] = r.reward
        return vals

    def _infos(self, vals: dict[str, NDArray]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in vals.items():
            out[k] = np.array(v, copy=True)
            out[f"_{k}"] = np.ones(self.num_envs, dtype=bool)
        return out

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: SeedArg = None, options: dict | None = None):
        """Reset all envs (or ``options["reset_mask"]``); seeds as in SyncVectorEnv."""
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"reset options: expected a dict or None, got "
                            f"{type(options).__name__}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        obs, info = self.core.reset(seed, options or None, mask)
        self._needs_reset = (np.zeros(self.num_envs, dtype=bool) if mask is None
                             else self._needs_reset & ~np.asarray(mask, dtype=bool))
        return obs.reshape(self.num_envs, -1), self._infos(self._reset_values(info))

    def step(self, actions):
        B, N = self.num_envs, self.core.num_followers
        a = _flat_actions(actions, B, N, self.core.single_action_space.shape[0])
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            r = self.core.step(a)
            vals = self._step_values(r)
            done = r.done
            if not done.any():
                return r.obs.reshape(B, -1), r.team_reward, r.terminated, r.truncated, \
                    self._infos(vals)
            infos = self._infos(vals)
            s = self.core.state
            after = self._reset_values({"attitude": s.Q, "angular_velocity": s.W,
                                        "attitude_error_deg": _error_deg(s), "t": s.t})
            for k, v in after.items():
                infos[k][done] = v[done]
            final_obs = np.full(B, None, dtype=object)
            fo = r.final_obs.reshape(B, -1)
            for b in np.flatnonzero(done):
                final_obs[b] = fo[b].copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            fin = self._infos(vals)
            for k in list(fin):
                if not k.startswith("_"):
                    fin[k][~done] = 0
                    fin[f"_{k}"] = done.copy()
            infos["final_info"], infos["_final_info"] = fin, done.copy()
            return r.obs.reshape(B, -1), r.team_reward, r.terminated, r.truncated, infos
        need = self._needs_reset.copy()
        r = self.core.step(a, mask=~need)
        vals = self._step_values(r)
        obs = r.obs
        if need.any():
            ro, rinfo = self.core.reset(mask=need)
            obs = obs.copy()
            obs[need] = ro[need]
            for k, v in self._reset_values(rinfo).items():
                vals[k] = np.array(vals[k], copy=True)
                vals[k][need] = v[need]
        self._needs_reset = r.done.copy()
        return obs.reshape(B, -1), r.team_reward, r.terminated, r.truncated, self._infos(vals)

    def close_extras(self, **kwargs: Any) -> None:
        pass


def _error_deg(s) -> NDArray:
    from uav_attitude_env import quaternion as quat

    return np.rad2deg(quat.error_angle(s.Qd[:, None, :], s.Q))


def _flat_actions(actions: Any, B: int, N: int, A: int = 3) -> Any:
    """Centralised ``(B, A·N)`` actions → ``(B, N, A)``, ``A = 3 + message_dim`` (bad
    shapes go to the diagnoser)."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        return actions
    if a.shape == (B, A * N):
        return a.reshape(B, N, A)
    if a.ndim == 2:
        return list(a)  # per-env flat rows; the diagnoser names env and agent
    return actions

