"""Gain-tuning mode: the learned action picks the FNTSMC expert's gains, every control step.

The action ``a ∈ [−1, 1]^K`` (one entry per tuned gain, shared by the whole team) maps
log-uniformly onto bounds around the expert's base gains::

    gain_k = base_k · ratio_k^{a_k},      gain_k ∈ [base_k / ratio_k, base_k · ratio_k]

Default tuned gains and ratios (:data:`DEFAULT_GAIN_BOUNDS`): the sliding surface
``k1``, ``k2`` and the reaching law ``z``, ``beta``, ``alpha``, each within a factor 3
of the paper's value. The observer gains are not tuned (the observer must stay a valid
estimator whatever the action). ``a = 0`` gives the base gains exactly, so a zero action
reproduces the expert bit for bit.

**Schedule: per step.** Gains are applied at every control step before the expert acts
(gain scheduling), and the observer state is carried over unchanged (it does not depend
on the surface or reaching gains). This is the finer of the two choices the issue
allows; a per-episode choice is the special case of a constant action.

The training env is :class:`GainEnv`, a centralised Gymnasium env (one team-wide gain
vector per step; observation = the followers' observations concatenated), and
:class:`GainPolicy` is the evaluation-time :class:`~uav_attitude_env.policy.Policy`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.agents.residual import make_expert

from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.gym_env import centralize_step, stack_infos
from uav_attitude_env.policy import Policy, torques_to_actions
from uav_attitude_env.scenario import NominalModel, Scenario

__all__ = ["DEFAULT_GAIN_BOUNDS", "GainSchedule", "GainEnv", "GainPolicy"]

#: gain name -> max multiplicative deviation from the base value (> 1)
DEFAULT_GAIN_BOUNDS: dict[str, float] = {"k1": 3.0, "k2": 3.0, "z": 3.0, "beta": 3.0,
                                         "alpha": 3.0}


#: gains whose change only touches the surface / reaching-law arrays of the expert
_FAST_GAINS = frozenset({"k1", "k2", "z", "beta", "alpha", "phi"})


class GainSchedule:
    """Maps actions to FNTSMC gains and applies them to a live expert.

    Args:
        expert: an FNTSMC expert (``baselines.FNTSMC``), reset for the episode.
        bounds: ``{gain: ratio}`` with ratio > 1; names must be fields of ``FNTSMCGains``.
    """

    def __init__(self, expert: Policy, bounds: dict[str, float] | None = None) -> None:
        from uav_attitude_env.baselines import FNTSMC, FNTSMCGains

        if not isinstance(expert, FNTSMC):
            raise ValueError(f"gain tuning needs an FNTSMC expert, got "
                             f"{getattr(expert, 'policy_id', type(expert).__name__)!r}")
        bounds = dict(DEFAULT_GAIN_BOUNDS if bounds is None else bounds)
        valid = {f.name for f in dataclasses.fields(FNTSMCGains)}
        unknown = sorted(set(bounds) - valid)
        if unknown:
            raise ValueError(f"gain bounds: unknown gain(s) {unknown}; valid are {sorted(valid)}")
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
        self.current: dict[str, Any] = {}
        self._base_arrays: tuple | None = None

    @property
    def dim(self) -> int:
        return len(self.names)

    def _mult(self, action: NDArray) -> NDArray[np.float64]:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.dim), -1.0, 1.0)
        return np.exp(a * self.log_ratio)

    def gains_for(self, action: NDArray) -> dict[str, Any]:
        """Gains (``{name: value}``) for an action in [−1, 1]^K."""
        return {k: getattr(self.base, k) * m for k, m in zip(self.names, self._mult(action))}

    def apply(self, action: NDArray) -> None:
        """Set the expert's gains for this step, keeping its observer and law-J memory.

        ``expert.gains`` keeps the base gains; :attr:`current` holds the applied ones.
        """
        e = self.expert
        if e._nb is None or e.nominal is None:
            raise RuntimeError("GainSchedule.apply before the expert was reset with a nominal model")
        self.current = self.gains_for(action)
        if set(self.names) <= _FAST_GAINS:
            # The effective (scaled) surface and reaching-law gains are linear in each of
            # these gains (similarity law of baselines.fntsmc), so scale the base arrays.
            # A new episode (reset_batch → new NominalBatch) starts from the base gains,
            # because this path never changes expert.gains: cache those arrays then.
            if self._base_arrays is None or self._base_arrays[0] is not e._nb:
                self._base_arrays = (e._nb, e._kin.copy(), e._reach.copy(), e._phi.copy())
            _, kin, reach, phi = self._base_arrays
            kin, reach, phi = kin.copy(), reach.copy(), phi.copy()
            m = dict(zip(self.names, self._mult(action)))
            for k, col in (("k1", 0), ("k2", 1)):
                if k in m:
                    kin[:, col] *= m[k]
            for k, row in (("z", 0), ("beta", 1), ("alpha", 2)):
                if k in m:
                    reach[:, row, :] *= m[k]
            if "phi" in m:
                phi *= m["phi"]
            e._kin, e._reach, e._phi = kin, reach, phi
            return
        keep = {k: getattr(e, k).copy() for k in ("_p1", "_p2", "_v", "_init")}
        e.gains = dataclasses.replace(self.base, **self.current)
        e.reset_batch(e.nominal)  # recomputes every scaled gain array; state restored below
        for k, v in keep.items():
            setattr(e, k, v)


class GainEnv(gymnasium.Env):
    """Centralised Gymnasium env whose action is the team's gain vector.

    **Observation.** The followers' 21 observations concatenated (``21·N``), as in
    :class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`.
    **Action.** ``Box(-1, 1, (K,))``, mapped by :class:`GainSchedule`.
    **Reward.** The team reward. ``info`` adds ``gains`` (the applied values).
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, scenario: str | Scenario = "paper2022", bounds: dict[str, float] | None = None,
                 expert: str = "fntsmc", expert_kwargs: dict[str, Any] | None = None,
                 render_mode: str | None = None, **overrides: Any) -> None:
        self.par = CoopAttitudeParallelEnv(scenario, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        self.expert = make_expert(expert, self.par.nominal_model, **dict(expert_kwargs or {}))
        self.schedule = GainSchedule(self.expert, bounds)
        n = self.par.num_followers
        osp = self.par.observation_space(self.par.possible_agents[0])
        self.observation_space = gymnasium.spaces.Box(np.tile(osp.low, n), np.tile(osp.high, n),
                                                      dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (self.schedule.dim,), np.float32)
        self._obs: dict[str, NDArray] | None = None
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None and not self._started:
            seed = int(self.np_random.integers(2**31))
        self._started = True
        obs, infos = self.par.reset(seed=seed, options=options)
        self.expert.reset(seed=seed, nominal=self.par.nominal_model)
        self._obs = obs
        ag = self.par.possible_agents
        return np.concatenate([obs[a] for a in ag]), stack_infos(infos, ag)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.schedule.dim,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected {self.schedule.dim} finite numbers, got {a!r}")
        self.schedule.apply(a)
        u = self.expert.act(self._obs)
        lim = self.par.scenario.torque_limit
        res = self.par.step(torques_to_actions(u, lim, self.par.action_mode))
        self._obs = res[0]
        o, r, te, tr, info = centralize_step(res, self.par.possible_agents,
                                             self.observation_space.shape)
        info["gains"] = self.schedule.gains_for(a)
        return o, r, te, tr, info

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()


class GainPolicy(Policy):
    """Expert whose gains a learned model picks each step, as a :class:`Policy`.

    Args:
        expert: an FNTSMC expert.
        predictor: ``(21N,) obs -> (K,) action in [−1, 1]``.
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
        self.predictor = predictor
        self.policy_id = policy_id
        self._config = dict(config or {})

    def reset(self, seed: int | None = None, nominal: NominalModel | None = None) -> None:
        super().reset(seed, nominal)
        self.expert.reset(seed=seed, nominal=self.nominal)

    def act(self, observations: dict[str, NDArray]) -> dict[str, NDArray[np.float64]]:
        agents = sorted(observations, key=lambda s: int(str(s).rsplit("_", 1)[1]))
        x = np.concatenate([np.asarray(observations[a], dtype=np.float32) for a in agents])
        self.schedule.apply(self.predictor(x))
        return self.expert.act(observations)

    def internals(self) -> dict[str, NDArray]:
        return self.expert.internals()

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "gain_bounds": self.schedule.bounds,
                "schedule": "per-step", "expert": self.expert.config(), **self._config}
