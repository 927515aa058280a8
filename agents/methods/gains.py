"""Gain tuning (method ``gains``): the learned action picks the FNTSMC expert's gains, every control step.

The action ``a ∈ [−1, 1]^K`` (one entry per tuned gain, shared by the whole team) maps
log-uniformly onto bounds around the expert's base gains::

    gain_k = base_k · ratio_k^{a_k},      gain_k ∈ [base_k / ratio_k, base_k · ratio_k]

Default tuned gains and ratios (:data:`DEFAULT_GAIN_BOUNDS`): the sliding surface
``k1``, ``k2`` and the reaching law ``z``, ``beta``, ``alpha``, each within a factor 3
of the paper's value. The observer gains are not tuned (the observer must stay a valid
estimator whatever the action). ``a = 0`` gives the base gains exactly, so a zero action
reproduces the expert bit for bit.

**Schedule: per step.** Gains are applied at every control step before the expert acts
(gain scheduling, the expert's public ``set_gain_multipliers``), and the observer state is
carried over unchanged (it does not depend on the surface or reaching gains). A
per-episode choice is the special case of a constant action.

The training env is :class:`GainEnv`, a centralised Gymnasium env (one team-wide gain
vector per step; observation = the followers' observations concatenated), and
:class:`GainPolicy` is the evaluation-time :class:`~uav_attitude_env.policy.Policy`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.agents.methods.residual import make_expert
from uav_attitude_env.agents.saved.predictor import as_predictor

from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.gym_env import CentralizedEnv
from uav_attitude_env.policy import Policy, torques_to_actions
from uav_attitude_env.scenario import Scenario

__all__ = ["DEFAULT_GAIN_BOUNDS", "GainSchedule", "GainEnv", "GainPolicy"]

#: gain name -> max multiplicative deviation from the base value (> 1)
DEFAULT_GAIN_BOUNDS: dict[str, float] = {"k1": 3.0, "k2": 3.0, "z": 3.0, "beta": 3.0,
                                         "alpha": 3.0}


class GainSchedule:
    """Maps actions to FNTSMC gain multipliers and applies them to a live expert.

    Args:
        expert: an FNTSMC expert (``uav_attitude_env.baselines.FNTSMC``).
        bounds: ``{gain: ratio}`` with ratio > 1; names must be in
            ``FNTSMC.SCHEDULABLE_GAINS``.
    """

    def __init__(self, expert: Policy, bounds: dict[str, float] | None = None) -> None:
        from uav_attitude_env.baselines import FNTSMC

        if not isinstance(expert, FNTSMC):
            raise ValueError(f"gain tuning needs an FNTSMC expert, got {expert.policy_id!r}")
        bounds = dict(DEFAULT_GAIN_BOUNDS if bounds is None else bounds)
        unknown = sorted(set(bounds) - set(FNTSMC.SCHEDULABLE_GAINS))
        if unknown:
            raise ValueError(f"gain bounds: unknown gain(s) {unknown}; valid are "
                             f"{sorted(FNTSMC.SCHEDULABLE_GAINS)}")
        for k, v in bounds.items():
            if not (np.isfinite(v) and v > 1.0):
                raise ValueError(f"gain bounds[{k!r}]: ratio must be a finite number > 1, got {v!r}")
        if not bounds:
            raise ValueError("gain bounds: need at least one gain to tune")
        self.expert = expert
        self.names = list(bounds)
        self.log_ratio = np.log(np.array([bounds[k] for k in self.names], dtype=np.float64))
        self.bounds = bounds
        self.base = expert.gains

    @property
    def dim(self) -> int:
        return len(self.names)

    def multipliers(self, action: NDArray) -> NDArray[np.float64]:
        """``ratio^a`` per gain for actions ``(K,)`` or ``(B, K)`` in [−1, 1] (clipped)."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if a.shape[-1:] != (self.dim,):
            raise ValueError(f"action: expected {self.dim} gain exponents, got shape {a.shape}")
        return np.exp(a * self.log_ratio)

    def gains_for(self, action: NDArray) -> dict[str, Any]:
        """Gains ``{name: value}`` at the paper's scale for one action ``(K,)``."""
        m = self.multipliers(np.asarray(action).reshape(self.dim))
        return {k: getattr(self.base, k) * m[j] for j, k in enumerate(self.names)}

    def apply(self, action: NDArray) -> None:
        """Set the expert's gains for its next step (``action (K,)`` for every env, or
        ``(B, K)`` one row per env); its observer and law-J memory are kept."""
        m = self.multipliers(action)
        self.expert.set_gain_multipliers({k: m[..., j] for j, k in enumerate(self.names)})


class GainEnv(CentralizedEnv):
    """Centralised Gymnasium env whose action is the team's gain vector.

    **Observation.** The followers' 21 observations concatenated (``21·N``), as in
    :class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`.
    **Action.** ``Box(-1, 1, (K,))``, mapped by :class:`GainSchedule`.
    **Reward.** The team reward. ``info`` adds ``gains`` (the applied values).
    """

    def __init__(self, scenario: str | Scenario = "paper2022", bounds: dict[str, float] | None = None,
                 expert: str = "fntsmc", expert_kwargs: dict[str, Any] | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        super().__init__(CoopAttitudeParallelEnv(scenario, render_mode=render_mode, **overrides))
        self.expert = make_expert(expert, self.par.nominal_model, **dict(expert_kwargs or {}))
        self.schedule = GainSchedule(self.expert, bounds)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (self.schedule.dim,), np.float32)
        self._obs: dict[str, NDArray] | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self.expert.reset(nominal=self.par.nominal_model)
        self._obs = {a: obs[i * self._odim:(i + 1) * self._odim]
                     for i, a in enumerate(self.agents)}
        return obs, info

    def joint_actions(self, action: Any) -> dict[str, NDArray]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.schedule.dim,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected {self.schedule.dim} finite numbers, got {a!r}")
        self.schedule.apply(a)
        u = self.expert.act(self._obs)
        lim = self.par.scenario.torque_limit
        return {ag: torques_to_actions(u[ag], lim, self.par.action_mode) for ag in self.agents}

    def step(self, action):
        o, r, te, tr, info = super().step(action)
        self._obs = {a: o[i * self._odim:(i + 1) * self._odim] for i, a in enumerate(self.agents)}
        info["gains"] = self.schedule.gains_for(np.asarray(action, dtype=np.float64))
        return o, r, te, tr, info


class GainPolicy(Policy):
    """Expert whose gains a learned model picks each step, as a batch-first :class:`Policy`.

    Args:
        expert: an FNTSMC expert.
        predictor: ``(B, 21N) obs -> (B, K) action in [−1, 1]``.
        bounds: as for :class:`GainSchedule`.
        policy_id: leaderboard name.
        config: extra configuration recorded by :meth:`config`.
    """

    def __init__(self, expert: Policy, predictor: Callable[[NDArray], NDArray],
                 bounds: dict[str, float] | None = None, policy_id: str = "gains",
                 config: dict[str, Any] | None = None) -> None:
        super().__init__(expert.nominal)
        self.expert = expert
        self.schedule = GainSchedule(expert, bounds)
        self.predictor = as_predictor(predictor)
        self.policy_id = policy_id
        self._config = dict(config or {})

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        self.expert.reset_batch(nominals, seeds)
        self.predictor.reset(len(nominals))  # one row per env; no frame history carried over

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        self.expert.reset_envs(mask, nominals, seeds)
        self.predictor.reset_rows(np.flatnonzero(np.asarray(mask, dtype=bool)))

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        obs = np.asarray(obs, dtype=np.float32)
        self.schedule.apply(np.asarray(self.predictor(obs.reshape(obs.shape[0], -1))))
        return self.expert.act_batch(obs)

    def internals_batch(self) -> dict[str, NDArray]:
        return self.expert.internals_batch()

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "gain_bounds": self.schedule.bounds,
                "schedule": "per-step", "expert": self.expert.config(), **self._config}
