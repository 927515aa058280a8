"""Batched environments: B episodes of one scenario family stepped in one array call.

This module makes the batched core (:mod:`uav_attitude_env.simulator`) usable as an
environment. It has three layers:

* :class:`BatchedCoopAttitude` — the batched env core. Arrays in, arrays out: actions
  ``(B, N, 3)``, observations ``(B, N, 21)`` float32, rewards ``(B, N)``, flags ``(B,)``.
  One step is one validation kernel, one :func:`simulator.step` over all ``B·N`` rows and
  one compiled kernel for rewards, termination and observation clipping: there is no
  Python loop over environments or agents in the hot path. (Loops over environments
  remain only where each environment's own generator must draw: disturbance or sensor
  noise when the scenario has it, and resets.)
* :class:`CoopAttitudeVectorEnv` — a :class:`gymnasium.vector.VectorEnv` of the
  centralised form (:class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`): observations
  ``(B, 21·N)``, actions ``(B, 3·N)``, team reward ``(B,)``.
* The SB3 ``VecEnv`` for parameter sharing (``B·N`` slots) lives in
  :mod:`agents.vec_env` (torch/SB3 may only be imported under ``agents/``); it is built
  on :class:`BatchedCoopAttitude`.

Helpers for evaluation and data generation:

* :func:`rollout_batched` — one episode per seed, all seeds in one batch, with any batch
  policy (:class:`BatchPolicy`: ``reset_batch(nominals, B)`` + ``act_batch(obs)``,
  which :class:`baselines.fntsmc.FNTSMC` implements); returns a :class:`BatchedRollout`
  with returns, lengths, end flags, final errors and optionally per-step arrays.
* :class:`PerEnvPolicies` — adapts B ordinary :class:`~uav_attitude_env.policy.Policy`
  objects (one per environment, Python loop) to the batch interface.
* :class:`ZeroBatchPolicy` — zero torque.

Semantics (identical to B independent :class:`~uav_attitude_env.env.CoopAttitudeParallelEnv`):

**Seeding.** Each environment owns one ``np.random.Generator``. ``reset(seed=s)`` seeds
environment ``b`` with ``s + b`` (Gymnasium's ``SyncVectorEnv`` convention); a sequence
gives one seed per environment; ``None`` keeps an existing generator (fresh entropy on the
first reset). Every draw of environment ``b`` comes from its own generator in exactly the
single env's order (scenario sample, initial state, per-step held disturbance noise,
sensor noise), so env ``b`` of a batch reproduces ``CoopAttitudeParallelEnv.reset(seed=s + b)``
bit for bit, including its later episodes.

**Auto-reset: SAME_STEP** (``gymnasium.vector.AutoresetMode.SAME_STEP``). When an
environment terminates or truncates, :meth:`BatchedCoopAttitude.step` resets it in the same
call (``reset()`` without a seed, i.e. its generator continues, as a single env would) and
returns the *reset* observation in ``obs``; the last observation of the finished episode
is in ``final_obs`` and the finished state in ``attitude``/``angular_velocity``. Rewards,
flags and per-step infos are those of the finished step. The Gymnasium form puts them in
``infos["final_obs"]``/``infos["final_info"]`` exactly as ``SyncVectorEnv`` does in
SAME_STEP mode; the SB3 form in ``terminal_observation`` with ``TimeLimit.truncated``.

**Randomized families** draw per-environment inertias, graphs (same N), disturbances and
initial states at every (auto-)reset; the packed per-row constants of that environment are
replaced in place.

**Bad input.** A batch action of the wrong shape or with NaN/inf raises ``ValueError``
naming the environment index and the agent.

Performance (``uav-attitude benchmark --batched``, paper2022, N = 4, one core of the
2-core development VM, best CPU time): about 2.5 M agent-steps/s at B = 1024 with zero
actions (0.2 M at B = 1, 2.0 M at B = 64, 2.0-2.4 M at B = 8192) and about 1.3-1.5 M
with the FNTSMC+NDO expert in the loop; :func:`rollout_batched` runs 64 expert episodes
about 24x faster than a loop of ``run_episode``. More sinusoid terms cost more (``randomized`` has 3 per
axis: about 1.0 M). Scenarios with disturbance or sensor noise loop over the
environments' generators every step (exact per-env streams), about 1 µs per env each.
Resets run Python per environment (scenario sampling), once per episode.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from uav_attitude_env import dynamics as _dyn
from uav_attitude_env import quaternion as quat
from uav_attitude_env import simulator as sim
from uav_attitude_env.env import CoopAttitudeParallelEnv, _check_array
from uav_attitude_env.scenario import NominalModel, Scenario
from uav_attitude_env.task import (
    OBS_DIM,
    _first_nonfinite,
    _scale_clip_rows,
    _shell_rows,
    features,
)

__all__ = [
    "BatchStep",
    "BatchedCoopAttitude",
    "CoopAttitudeVectorEnv",
    "BatchPolicy",
    "PerEnvPolicies",
    "ZeroBatchPolicy",
    "BatchedRollout",
    "rollout_batched",
    "batch_seeds",
]

SeedArg = int | Sequence[int | None] | None


def batch_seeds(seed: SeedArg, num_envs: int) -> list[int | None]:
    """Per-environment seeds: ``int s`` → ``[s, s+1, …]``; a sequence is used as is."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + b for b in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed: got {len(seeds)} seeds for {num_envs} environments")
    return [None if s is None else int(s) for s in seeds]


# --------------------------------------------------------------------------------------
# Compiled shell kernels (all arithmetic mirrors CoopAttitudeParallelEnv.step exactly)
# --------------------------------------------------------------------------------------


def _clip32(obs: NDArray, hi: NDArray[np.float32]) -> NDArray[np.float32]:
    out = obs.astype(np.float32)
    np.minimum(out, hi, out=out)
    np.maximum(out, -hi, out=out)
    return out


# --------------------------------------------------------------------------------------
# The batched core
# --------------------------------------------------------------------------------------


@dataclass(eq=False)
class BatchStep:
    """Result of :meth:`BatchedCoopAttitude.step` for B environments of N followers.

    Attributes:
        obs: ``(B, N, 21)`` float32 observations to act on next; for environments that
            ended this step (``done``) the first observation of their new episode.
        reward: ``(B, N)`` per-agent rewards of the step.
        team_reward: ``(B,)`` sum over agents (the centralised reward).
        terminated: ``(B,)`` divergence (non-finite state or ``|ω| > max_rate``).
        truncated: ``(B,)`` time limit reached (``scenario.num_steps`` steps).
        final_obs: ``(B, N, 21)`` float32 observation at the end of the step, before any
            auto-reset (equal to ``obs`` where not ``done``).
        attitude: ``(B, N, 4)`` true attitude at the end of the step (before auto-reset).
        angular_velocity: ``(B, N, 3)`` body rates, rad/s, same time.
        torque: ``(B, N, 3)`` applied (clipped) torque, body frame, N·m.
        saturated: ``(B, N)`` a torque axis was clipped.
        disturbance: ``(B, N, 3)`` true ``d_i(t_k)``, N·m (step start).
        lumped_disturbance: ``(B, N, 3)`` exact ``ΔM_i(t_k)``, N·m.
        cost: ``(B, N, 3)`` unweighted (attitude, rate, disagreement) terms.
        effort: ``(B, N)`` unweighted effort term ``‖u/u_max‖²``.
        attitude_error_deg: ``(B, N)`` error angle to the leader at the step end, deg.
        t: ``(B,)`` time at the step end, s.
        divergence: ``(B,)`` the divergence charge ``π²·(horizon − t)`` (0 unless diverged).
    """

    obs: NDArray[np.float32]
    reward: NDArray[np.float64]
    team_reward: NDArray[np.float64]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    final_obs: NDArray[np.float32]
    attitude: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    torque: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    disturbance: NDArray[np.float64]
    lumped_disturbance: NDArray[np.float64]
    cost: NDArray[np.float64]
    effort: NDArray[np.float64]
    attitude_error_deg: NDArray[np.float64]
    t: NDArray[np.float64]
    divergence: NDArray[np.float64]

    @property
    def done(self) -> NDArray[np.bool_]:
        """``terminated | truncated``, ``(B,)``."""
        return self.terminated | self.truncated

    def reward_terms(self) -> dict[str, NDArray[np.float64]]:
        """Unweighted reward terms, each ``(B, N)`` (the single env's ``reward_terms``)."""
        c = self.cost
        return {"attitude": c[..., 0], "rate": c[..., 1], "effort": self.effort,
                "disagreement": c[..., 2],
                "divergence": np.repeat(self.divergence[:, None], c.shape[1], axis=1)}


class BatchedCoopAttitude:
    """B environments of one scenario family, stepped as arrays (SAME_STEP auto-reset).

    Equivalent to B :class:`~uav_attitude_env.env.CoopAttitudeParallelEnv` objects seeded
    ``seed + b`` (see the module docstring for seeding, auto-reset and agreement).

    Args:
        scenario: scenario name or :class:`Scenario` (a family if randomized).
        num_envs: B ≥ 1.
        action_mode: ``"normalized"`` (actions in [-1, 1] scaled by ``torque_limit``) or
            ``"torque"`` (N·m); clipped to the limit either way.
        autoreset: reset finished environments inside :meth:`step` (default). With False,
            finished environments keep their final state and further steps raise
            ``RuntimeError`` until :meth:`reset` (with ``mask``) restarts them.
        **overrides: scenario field overrides (e.g. ``control_dt=0.001``).

    Attributes:
        num_envs, num_followers: B and N.
        family: the scenario family; ``scenarios[b]`` the concrete scenario of env b.
        possible_agents: ``["follower_0", …]``.
        single_observation_space / single_action_space: per-agent Boxes, identical to the
            ParallelEnv's.
        episode_seeds: ``(B,)`` seed that created each env's generator (None = entropy).
        episode_index: ``(B,)`` episodes started by each env since its generator was seeded.
    """

    #: no rendering in the batched form (SB3/Gymnasium look this attribute up)
    render_mode: str | None = None

    def __init__(self, scenario: str | Scenario = "paper2022", num_envs: int = 1,
                 action_mode: str = "normalized", autoreset: bool = True,
                 **overrides: Any) -> None:
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs: must be an integer >= 1, got {num_envs!r}")
        proto = CoopAttitudeParallelEnv(scenario, action_mode=action_mode, **overrides)
        self.family: Scenario = proto.family
        self.action_mode = action_mode
        self.autoreset = bool(autoreset)
        self.num_envs = B = int(num_envs)
        self.num_followers = N = self.family.num_followers
        self.possible_agents = list(proto.possible_agents)
        a0 = self.possible_agents[0]
        self.single_observation_space: gymnasium.spaces.Box = proto.observation_space(a0)
        self.single_action_space: gymnasium.spaces.Box = proto.action_space(a0)
        self.obs_high = np.ascontiguousarray(self.single_observation_space.high,
                                             dtype=np.float32)
        w = self.family.reward_weights
        self._wvec = np.array([w.attitude, w.rate, w.disagreement])
        self._we = float(w.effort)
        self._wdiv = float(w.divergence)
        self._rngs: list[np.random.Generator | None] = [None] * B
        self.episode_seeds: list[int | None] = [None] * B
        self.episode_index = np.zeros(B, dtype=np.int64)
        self.scenarios: list[Scenario] = [self.family] * B
        self._params: sim.EpisodeParams | None = None
        self._state: sim.SimState | None = None
        self._lim = np.empty((B, 3))
        self._lim_rows = np.empty((B * N, 3))
        self._finished = np.zeros(B, dtype=bool)
        self._obs: NDArray[np.float32] | None = None
        self._row_scen: list[Scenario] = list(self.scenarios)

    # ------------------------------------------------------------------ properties
    @property
    def state(self) -> sim.SimState:
        """Current :class:`~uav_attitude_env.simulator.SimState` of the batch (true state)."""
        if self._state is None:
            raise RuntimeError("state before reset()")
        return self._state

    @property
    def params(self) -> sim.EpisodeParams:
        """Packed constants of the current episodes."""
        if self._params is None:
            raise RuntimeError("params before reset()")
        return self._params

    def nominal_models(self) -> list[NominalModel]:
        """What a controller may know about each env's current episode (graph, J*, dt)."""
        return [s.nominal() for s in self.scenarios]

    # ------------------------------------------------------------------ reset
    def reset(self, seed: SeedArg = None, options: dict | None = None,
              mask: NDArray | None = None) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start new episodes (all environments, or those where ``mask (B,)`` is True).

        Args:
            seed: None (keep each generator), an int ``s`` (env b gets ``s + b``) or a
                sequence of B seeds (entries may be None).
            options: ``{"attitude": (B,N,4), "angular_velocity": (B,N,3)}`` initial-state
                overrides (rows of masked-out envs are ignored), as in the single env.
            mask: reset only these environments.

        Returns:
            ``(obs (B,N,21) float32, info)`` with info ``attitude (B,N,4)``,
            ``angular_velocity (B,N,3)``, ``attitude_error_deg (B,N)``, ``t (B,)``.
        """
        B, N = self.num_envs, self.num_followers
        seeds = batch_seeds(seed, B)
        if mask is None:
            idx = np.arange(B)
        else:
            m = np.asarray(mask, dtype=bool)
            if m.shape != (B,):
                raise ValueError(f"mask: expected shape ({B},), got {m.shape}")
            idx = np.flatnonzero(m)
        if self._state is None and len(idx) < B:
            raise RuntimeError("reset(mask=...) before a full reset()")
        Qo = Wo = None
        if options:
            unknown = set(options) - {"attitude", "angular_velocity"}
            if unknown:
                raise ValueError(f"reset options: unknown key(s) {sorted(unknown)}; valid are "
                                 "['angular_velocity', 'attitude']")
            if options.get("attitude") is not None:
                Qo = _check_array(options["attitude"], (B, N, 4), "options['attitude']")
                norms = np.linalg.norm(Qo[idx], axis=-1)
                bad = np.argwhere(np.abs(norms - 1.0) > 1e-6)
                if bad.size:
                    e, i = idx[bad[0, 0]], bad[0, 1]
                    raise ValueError(f"options['attitude']: env {e}, agent "
                                     f"{self.possible_agents[i]!r}: not a unit quaternion "
                                     f"(norm {norms[bad[0, 0], i]})")
            if options.get("angular_velocity") is not None:
                Wo = _check_array(options["angular_velocity"], (B, N, 3),
                                  "options['angular_velocity']")
        for b in idx:
            if seeds[b] is not None or self._rngs[b] is None:
                self._rngs[b] = np.random.default_rng(seeds[b])
                self.episode_seeds[b] = seeds[b]
                self.episode_index[b] = 0
        obs = self._reset_rows(idx, Qo, Wo, full=self._state is None or len(idx) == B)
        self._finished[idx] = False
        if self._obs is None:
            self._obs = obs
        else:
            self._obs = self._obs.copy()
            self._obs[idx] = obs[idx]
        s = self._state
        err = np.rad2deg(quat.error_angle(s.Qd[:, None, :], s.Q))
        info = {"attitude": s.Q.copy(), "angular_velocity": s.W.copy(),
                "attitude_error_deg": err, "t": s.t.copy()}
        return self._obs.copy(), info

    def _draw_episode(self, b: int, Qo, Wo) -> tuple[Scenario, NDArray, NDArray]:
        """Draw env b's next episode from its generator, in the single env's order."""
        rng = self._rngs[b]
        scen = self.family.sample(rng)
        Q0, W0 = scen.initial_state.sample(rng, self.num_followers)
        if Qo is not None:
            Q0 = Qo[b]
        if Wo is not None:
            W0 = Wo[b]
        self.episode_index[b] += 1
        return scen, Q0, W0

    def _reset_rows(self, idx: NDArray, Qo=None, Wo=None, full: bool = False
                    ) -> NDArray[np.float32]:
        """Reset envs ``idx`` in place; return float32 observations (rows ``idx`` valid)."""
        N = self.num_followers
        drawn = [self._draw_episode(int(b), Qo, Wo) for b in idx]
        scens = [d[0] for d in drawn]
        Q0 = np.stack([d[1] for d in drawn])
        W0 = np.stack([d[2] for d in drawn])
        for b, sc in zip(idx, scens):
            self.scenarios[b] = sc
        if full:
            self._params = sim.episode_params(self.scenarios)
            self._state = sim.initial_state(self.scenarios, Q0, W0)
            self._lim[:] = np.stack([s.torque_limit for s in self.scenarios])
        else:
            changed = [k for k, b in enumerate(idx) if scens[k] is not self._row_scen[b]]
            if changed:
                self._write_params(idx[changed], [scens[k] for k in changed])
            s0 = sim.initial_state(scens, Q0, W0)
            s = self._state
            s.t[idx], s.Q[idx], s.W[idx], s.Qd[idx], s.k[idx] = s0.t, s0.Q, s0.W, s0.Qd, s0.k
            for b, sc in zip(idx, scens):
                self._lim[b] = sc.torque_limit
        self._row_scen = list(self.scenarios)
        self._lim_rows = np.ascontiguousarray(np.repeat(self._lim, N, axis=0))
        return self._observe_rows(idx)

    def _write_params(self, idx: NDArray, scens: list[Scenario]) -> None:
        """Replace the packed constants of envs ``idx`` with those of ``scens``."""
        p, N = self._params, self.num_followers
        one = sim.episode_params(scens)
        if one.amp.shape[-1] > p.amp.shape[-1] or one.lamp.shape[-1] > p.lamp.shape[-1]:
            self._params = sim.episode_params(self.scenarios)  # more sinusoid terms: repack
            return
        K, Kl = p.amp.shape[-1], p.lamp.shape[-1]
        rows = (idx[:, None] * N + np.arange(N)).ravel()
        p.J[rows], p.Jinv[rows], p.Js[rows] = one.J, one.Jinv, one.Js
        for name in ("amp", "freq", "phase"):
            getattr(p, name)[rows] = sim._pad_last(getattr(one, name), K)
        p.bias[rows] = one.bias
        p.noise_std[idx] = one.noise_std
        for name in ("lamp", "lfreq", "lphase"):
            getattr(p, name)[idx] = sim._pad_last(getattr(one, name), Kl)
        p.loffset[idx], p.A[idx], p.b[idx] = one.loffset, one.A, one.b

    def _sensor_noise(self, idx: NDArray) -> tuple[NDArray, NDArray] | None:
        """Per-env sensor-noise draws ``(B,N,3)`` x2 for envs ``idx`` (single-env order)."""
        noise = self.family.sensor_noise
        if not noise.active:
            return None
        B, N = self.num_envs, self.num_followers
        # the single env draws normal(0, σ_att, (N,3)) then normal(0, σ_rate, (N,3)); one
        # standard_normal(6N) per env is the same stream, and normal(0, σ) is exactly
        # 0.0 + σ·z in numpy, so the scaling is done for all envs at once
        Z = np.zeros((B, 2 * N, 3))
        for b in idx:
            self._rngs[b].standard_normal(out=Z[b])
        return 0.0 + noise.attitude_std * Z[:, :N], 0.0 + noise.rate_std * Z[:, N:]

    def _observe_rows(self, idx: NDArray) -> NDArray[np.float32]:
        """float32 observations of envs ``idx`` at their current state (reset path)."""
        p, s = self._params, self._state
        B, N = self.num_envs, self.num_followers
        out = np.zeros((B, N, OBS_DIM), dtype=np.float32)
        if len(idx) == 0:
            return out
        wd = np.empty((len(idx), 6))
        _dyn._sinusoid_rows(p.lamp[idx], p.lfreq[idx], p.lphase[idx], p.loffset[idx], s.t[idx],
                            wd, True)
        Q, W = s.Q[idx], s.W[idx]
        sn = self._sensor_noise(idx)
        if sn is not None:
            Q = quat.multiply(Q, quat.exp_rotvec(sn[0][idx]))
            W = W + sn[1][idx]
        obs, _ = features(np.ascontiguousarray(Q), np.ascontiguousarray(W), s.Qd[idx],
                          wd[:, :3].copy(), wd[:, 3:].copy(), p.A[idx], p.b[idx])
        out[idx] = _clip32(obs, self.obs_high)
        return out

    # ------------------------------------------------------------------ step
    def check_actions(self, actions: Any) -> NDArray[np.float64]:
        """Validate a batch action and return it as ``(B, N, 3)`` float64.

        Accepts an array ``(B, N, 3)``, or a length-B sequence of per-env ``(N, 3)`` arrays
        or per-env dicts ``{agent: (3,)}``. Raises ``ValueError`` naming the environment
        index and the agent of the first bad entry (wrong shape, missing, NaN/inf).
        """
        B, N = self.num_envs, self.num_followers
        try:
            a = np.asarray(actions, dtype=np.float64)
            ok = a.shape == (B, N, 3)
        except (TypeError, ValueError):
            ok = False
        if not ok:  # per-env sequences are assembled here, bad input raises
            a = self._diagnose(actions)
        k = _first_nonfinite(a)
        if k >= 0:
            e, i = divmod(k // 3, N)
            raise ValueError(f"actions: env {e}, agent {self.possible_agents[i]!r}: contains "
                             f"NaN or inf: {a[e, i]}")
        return a

    def _diagnose(self, actions: Any) -> NDArray[np.float64]:
        """Slow path of :meth:`check_actions`: name the offending env and agent, or return
        the per-env sequence assembled as ``(B, N, 3)`` if every entry is valid."""
        B, N = self.num_envs, self.num_followers
        agents = self.possible_agents
        if isinstance(actions, np.ndarray) and actions.ndim >= 1:
            rows = list(actions)
        elif isinstance(actions, (list, tuple)):
            rows = list(actions)
        else:
            raise ValueError(f"actions: expected an array of shape {(B, N, 3)} or a sequence "
                             f"of {B} per-env actions, got {type(actions).__name__}")
        out = np.empty((B, N, 3))
        for e in range(max(B, len(rows))):
            if e >= len(rows):
                raise ValueError(f"actions: env {e}: missing (got {len(rows)} envs, expected {B})")
            if e >= B:
                raise ValueError(f"actions: env {e}: unexpected (the batch has {B} envs)")
            r = rows[e]
            if isinstance(r, dict):
                for ag in r:
                    if ag not in agents:
                        raise ValueError(f"actions: env {e}: unknown agent {ag!r}; agents are "
                                         f"{agents}")
                per = [r.get(ag) for ag in agents]
            elif isinstance(r, (list, tuple)):  # per-agent rows, possibly ragged
                if len(r) > N:
                    raise ValueError(f"actions: env {e}: action for unknown agent index {N} "
                                     f"(got {len(r)} agents, expected {N})")
                per = list(r) + [None] * (N - len(r))
            else:
                try:
                    arr = np.asarray(r, dtype=np.float64)
                except (TypeError, ValueError) as err:
                    raise ValueError(f"actions: env {e}: not a numeric array ({err})") from None
                if arr.ndim != 2 or arr.shape[0] > N:
                    if arr.ndim == 2 and arr.shape[0] > N:
                        raise ValueError(f"actions: env {e}: action for unknown agent index "
                                         f"{N} (got {arr.shape[0]} agents, expected {N})")
                    if arr.ndim == 1 and arr.size % 3 == 0 and arr.size // 3 > N:
                        raise ValueError(f"actions: env {e}: action for unknown agent index {N}")
                    i = 0 if arr.ndim != 1 else min(arr.size // 3, N - 1)
                    shape = arr.shape if arr.ndim != 1 else (arr.size - 3 * i,)
                    raise ValueError(f"actions: env {e}, agent {agents[i]!r}: expected shape "
                                     f"(3,), got {shape} (batch shape {arr.shape}, expected "
                                     f"{(N, 3)})")
                per = list(arr) + [None] * (N - arr.shape[0])
            for i, v in enumerate(per):
                if v is None:
                    raise ValueError(f"actions: env {e}, agent {agents[i]!r}: missing action")
                try:
                    v = np.asarray(v, dtype=np.float64)
                except (TypeError, ValueError) as err:
                    raise ValueError(f"actions: env {e}, agent {agents[i]!r}: not a numeric "
                                     f"array ({err})") from None
                if v.shape != (3,):
                    raise ValueError(f"actions: env {e}, agent {agents[i]!r}: expected shape "
                                     f"(3,), got {v.shape}")
                if not np.all(np.isfinite(v)):
                    raise ValueError(f"actions: env {e}, agent {agents[i]!r}: contains NaN or "
                                     f"inf: {v}")
                out[e, i] = v
        return out

    def step(self, actions: Any) -> BatchStep:
        """Advance every environment by one control step (see :class:`BatchStep`).

        Args:
            actions: ``(B, N, 3)`` (or a per-env sequence, see :meth:`check_actions`) in
                the env's action mode: fractions of ``torque_limit`` or N·m, body frame.
        """
        if self._state is None:
            raise RuntimeError("step() before reset()")
        if self._finished.any():
            e = int(np.flatnonzero(self._finished)[0])
            raise RuntimeError(f"step(): env {e} has finished its episode (autoreset=False); "
                               "call reset(mask=...) first")
        B, N = self.num_envs, self.num_followers
        raw = self.check_actions(actions)
        torque = np.empty((B, N, 3))
        saturated = np.empty((B, N), dtype=np.bool_)
        _scale_clip_rows(raw.reshape(B * N, 3), self._lim_rows, self.action_mode == "normalized",
                         torque.reshape(B * N, 3), saturated.reshape(B * N))
        p = self._params
        noise = None
        if p.noise_std.max() > 0:  # held torque noise, normal(0, σ, (N,3)) = 0.0 + σ·z
            Z = np.zeros((B, N, 3))
            for b in np.flatnonzero(p.noise_std > 0):
                self._rngs[b].standard_normal(out=Z[b])
            noise = 0.0 + p.noise_std[:, None, None] * Z
        state, res = sim.step(p, self._state, torque, noise)
        obs = res.obs
        sn = self._sensor_noise(np.arange(B))
        if sn is not None:
            Qm = quat.multiply(state.Q, quat.exp_rotvec(sn[0]))
            obs, _ = sim.observe(p, state, Qm, state.W + sn[1])
        cw = np.matmul(res.cost, self._wvec)
        obs32 = np.empty((B, N, OBS_DIM), dtype=np.float32)
        reward = np.empty((B, N))
        effort = np.empty((B, N))
        err = np.empty((B, N))
        team = np.empty(B)
        term = np.empty(B, dtype=np.bool_)
        trunc = np.empty(B, dtype=np.bool_)
        fam = self.family
        div = np.empty(B)
        _shell_rows(obs, res.cost, cw, torque, self._lim, state.Q, state.W, state.k, self._we,
                    self._wdiv, fam.control_dt, fam.max_rate, fam.num_steps, self.obs_high, obs32,
                    reward, effort, err, team, term, trunc, div)
        out = BatchStep(obs32, reward, team, term, trunc, obs32, state.Q, state.W, torque,
                        saturated, res.disturbance, res.lumped, res.cost, effort, err, state.t, div)
        done = term | trunc
        self._state = state
        if done.any():
            idx = np.flatnonzero(done)
            if self.autoreset:
                self._state = state.copy()  # the finished state stays in `out`
                new = self._reset_rows(idx)
                out.obs = obs32.copy()
                out.obs[idx] = new[idx]
            else:
                self._finished[idx] = True
        self._obs = out.obs
        return out


# --------------------------------------------------------------------------------------
# Gymnasium VectorEnv (centralised form)
# --------------------------------------------------------------------------------------


class CoopAttitudeVectorEnv(VectorEnv):
    """B centralised envs (:class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`) in one call.

    Observations ``(B, 21·N)`` float32 (the N per-follower observations concatenated),
    actions ``(B, 3·N)``, rewards ``(B,)`` (team reward, the sum over followers). Auto-reset
    mode SAME_STEP (``metadata["autoreset_mode"]``). ``reset(seed=s)`` seeds env b with
    ``s + b``.

    ``infos`` are exactly what ``gymnasium.vector.SyncVectorEnv(..., autoreset_mode=
    SAME_STEP)`` over B ``CoopAttitudeEnv`` returns: per-key ``(B, ...)`` arrays with ``_key``
    masks (``attitude``, ``angular_velocity``, ``torque``, ``attitude_error_deg``,
    ``disturbance``, ``lumped_disturbance``, ``saturated``, ``reward_terms`` (dict),
    ``t``, ``agent_rewards``) and, for finished envs, ``final_obs`` (object array) and
    ``final_info``. For envs that were auto-reset, the step-only keys are masked out of
    the top level and the reset keys hold the new episode's values, as in SyncVectorEnv.

    Args:
        scenario, num_envs, action_mode, **overrides: see :class:`BatchedCoopAttitude`.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, scenario: str | Scenario = "paper2022", num_envs: int = 1,
                 action_mode: str = "normalized", **overrides: Any) -> None:
        self.core = BatchedCoopAttitude(scenario, num_envs, action_mode, **overrides)
        n = self.core.num_followers
        self.num_envs = self.core.num_envs
        osp, asp = self.core.single_observation_space, self.core.single_action_space
        self.single_observation_space = gymnasium.spaces.Box(
            np.tile(osp.low, n), np.tile(osp.high, n), dtype=np.float32)
        self.single_action_space = gymnasium.spaces.Box(
            np.tile(asp.low, n), np.tile(asp.high, n), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None

    @property
    def agents(self) -> list[str]:
        return self.core.possible_agents

    def reset(self, *, seed: SeedArg = None, options: dict | None = None):
        """Reset all envs (or ``options["reset_mask"]``); seeds as in SyncVectorEnv."""
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        obs, info = self.core.reset(seed, options or None, mask)
        B = self.num_envs
        m = np.ones(B, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        infos = {
            "attitude": _masked(info["attitude"], m), "_attitude": m.copy(),
            "angular_velocity": _masked(info["angular_velocity"], m),
            "_angular_velocity": m.copy(),
            "attitude_error_deg": _masked(info["attitude_error_deg"], m),
            "_attitude_error_deg": m.copy(),
            "t": _masked(info["t"], m), "_t": m.copy(),
        }
        return obs.reshape(B, -1), infos

    def step(self, actions):
        B, N = self.num_envs, self.core.num_followers
        a = _flat_actions(actions, B, N)
        r = self.core.step(a)
        done = r.done
        live = ~done
        step_info = {
            "attitude": r.attitude,
            "angular_velocity": r.angular_velocity,
            "torque": r.torque,
            "attitude_error_deg": r.attitude_error_deg,
            "disturbance": r.disturbance,
            "lumped_disturbance": r.lumped_disturbance,
            "saturated": r.saturated,
            "reward_terms": r.reward_terms(),
            "t": r.t,
            "agent_rewards": r.reward,
        }
        if not done.any():
            infos = _info_dict(step_info, live)
        else:
            infos = _info_dict(step_info, live)
            s = self.core.state
            reset_err = np.rad2deg(quat.error_angle(s.Qd[:, None, :], s.Q))
            for key, val in (("attitude", s.Q), ("angular_velocity", s.W),
                             ("attitude_error_deg", reset_err), ("t", s.t)):
                base = infos[key].copy() if key in infos else np.zeros_like(val)
                base[done] = val[done]
                infos[key] = base
                infos[f"_{key}"] = np.ones(B, dtype=bool)
            final_obs = np.full(B, None, dtype=object)
            fo = r.final_obs.reshape(B, -1)
            for b in np.flatnonzero(done):
                final_obs[b] = fo[b].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = _info_dict(step_info, done)
            infos["_final_info"] = done.copy()
        return r.obs.reshape(B, -1), r.team_reward, r.terminated, r.truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        pass


def _masked(x: NDArray, m: NDArray) -> NDArray:
    out = np.zeros_like(x)
    out[m] = x[m]
    return out


def _info_dict(values: dict[str, Any], m: NDArray) -> dict[str, Any]:
    """SyncVectorEnv-style ``{key: array, _key: mask}`` with zeros where ``m`` is False."""
    out: dict[str, Any] = {}
    if not m.any():  # SyncVectorEnv only creates keys that some env reported
        return out
    full = bool(m.all())
    for k, v in values.items():
        if isinstance(v, dict):
            out[k] = _info_dict(v, m)
        else:
            out[k] = v if full else _masked(v, m)
        out[f"_{k}"] = m.copy()
    return out


def _flat_actions(actions: Any, B: int, N: int) -> Any:
    """Centralised ``(B, 3·N)`` actions → ``(B, N, 3)`` (bad shapes go to the diagnoser)."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        return actions
    if a.shape == (B, 3 * N):
        return a.reshape(B, N, 3)
    if a.ndim == 2:
        return list(a)  # per-env flat rows; the diagnoser names env and agent
    return actions


# --------------------------------------------------------------------------------------
# Batch policies and the batched rollout
# --------------------------------------------------------------------------------------


class BatchPolicy(Protocol):
    """What :func:`rollout_batched` needs (``baselines.fntsmc.FNTSMC`` implements it)."""

    def reset_batch(self, nominals: Sequence[NominalModel], B: int | None = None) -> None:
        """Start B episodes with these nominal models (one per env). A policy whose
        ``reset_batch`` also takes ``seeds=`` gets the episodes' reset seeds."""

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        """Torques ``(B, N, 3)`` N·m, body frame, for observations ``(B, N, 21)``."""


class ZeroBatchPolicy:
    """Zero torque for every env and agent."""

    policy_id = "zero"

    def reset_batch(self, nominals, B=None, seeds=None) -> None:
        self._B = len(nominals) if B is None else int(B)

    def reset_envs(self, mask: NDArray) -> None:
        pass

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        return np.zeros(obs.shape[:-1] + (3,))


class PerEnvPolicies:
    """Batch interface over B ordinary :class:`~uav_attitude_env.policy.Policy` objects.

    A Python loop over environments (slow, but works for any policy): env b's policy is
    reset with ``seeds[b]`` and its nominal model, then acts on its observation dict.
    """

    def __init__(self, policies: Sequence[Any]) -> None:
        self.policies = list(policies)

    def reset_batch(self, nominals, B=None, seeds=None) -> None:
        seeds = [None] * len(self.policies) if seeds is None else list(seeds)
        for pol, nom, sd in zip(self.policies, nominals, seeds, strict=True):
            pol.reset(seed=sd, nominal=nom)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        B, N = obs.shape[:2]
        names = [f"follower_{i}" for i in range(N)]
        out = np.empty((B, N, 3))
        for b, pol in enumerate(self.policies):
            u = pol.act({a: obs[b, i] for i, a in enumerate(names)})
            out[b] = np.stack([np.asarray(u[a], dtype=np.float64) for a in names])
        return out


@dataclass
class BatchedRollout:
    """One episode per seed, run in one batch. Arrays have a leading env axis ``B``.

    Attributes:
        seeds: the reset seed of each episode.
        scenarios: the concrete scenario of each episode.
        returns: ``(B, N)`` undiscounted per-agent returns.
        team_return: ``(B,)`` sum over agents.
        length: ``(B,)`` control steps until the episode ended.
        terminated, truncated: ``(B,)`` how it ended.
        final_attitude_error_deg: ``(B, N)`` error angle at the last step, deg.
        records: name → ``(T, B, …)`` per-step arrays requested with ``record`` (steps
            after an env's end are NaN / False); the state-like ones (``obs``,
            ``attitude``, ``angular_velocity``, ``attitude_error_deg``) have ``T+1`` rows,
            the first at t = 0.
    """

    seeds: list[int | None]
    scenarios: list[Scenario]
    returns: NDArray[np.float64]
    team_return: NDArray[np.float64]
    length: NDArray[np.int64]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    final_attitude_error_deg: NDArray[np.float64]
    records: dict[str, NDArray] = field(default_factory=dict)


#: per-step quantities :func:`rollout_batched` can record (``BatchStep`` attribute names)
RECORDABLE = ("attitude_error_deg", "torque", "reward", "attitude", "angular_velocity",
              "disturbance", "lumped_disturbance", "saturated", "obs")


def rollout_batched(
    scenario: str | Scenario | BatchedCoopAttitude,
    policy: Any,
    seeds: Sequence[int | None] | int,
    num_envs: int | None = None,
    max_steps: int | None = None,
    record: Sequence[str] = (),
    **overrides: Any,
) -> BatchedRollout:
    """Roll out ``policy`` for one episode per seed, all in one batch.

    The batch equivalent of :func:`uav_attitude_env.rollout.run_episode`: env b is reset
    with ``seeds[b]`` and the policy gets the episodes' nominal models; torques (N·m) are
    turned into actions exactly as ``run_episode`` does (``(u / torque_limit)`` as float32
    in normalized mode), so returns agree with single-env rollouts.

    Args:
        scenario: scenario name / :class:`Scenario` (with ``overrides``), or a
            :class:`BatchedCoopAttitude` (its ``num_envs`` must equal ``len(seeds)``).
        policy: a :class:`BatchPolicy` (``reset_batch`` + ``act_batch``); plain
            :class:`~uav_attitude_env.policy.Policy` lists can be wrapped in
            :class:`PerEnvPolicies`.
        seeds: one seed per episode, or an int ``s`` with ``num_envs`` (seeds ``s + b``).
        num_envs: B when ``seeds`` is an int.
        max_steps: stop after this many steps (not counted as truncation).
        record: names from :data:`RECORDABLE` to keep per step (memory ``T·B·…``).

    Returns:
        A :class:`BatchedRollout`.
    """
    if isinstance(seeds, (int, np.integer)):
        if num_envs is None:
            raise ValueError("rollout_batched: num_envs is required when seeds is an int")
        seed_list = batch_seeds(int(seeds), num_envs)
    else:
        seed_list = list(seeds)
    B = len(seed_list)
    if isinstance(scenario, BatchedCoopAttitude):
        env = scenario
        if env.num_envs != B:
            raise ValueError(f"rollout_batched: env has {env.num_envs} envs for {B} seeds")
    else:
        env = BatchedCoopAttitude(scenario, B, **overrides)
    bad = set(record) - set(RECORDABLE)
    if bad:
        raise ValueError(f"record: unknown name(s) {sorted(bad)}; valid are {list(RECORDABLE)}")
    obs, info = env.reset(seed=seed_list)
    obs0 = obs.copy()
    scenarios = list(env.scenarios)
    params = inspect.signature(policy.reset_batch).parameters
    if "seeds" in params or any(q.kind is q.VAR_KEYWORD for q in params.values()):
        policy.reset_batch(env.nominal_models(), B, seeds=seed_list)
    else:
        policy.reset_batch(env.nominal_models(), B)
    N = env.num_followers
    steps = env.family.num_steps if max_steps is None else min(max_steps, env.family.num_steps)
    lim = env._lim[:, None, :]
    normalized = env.action_mode == "normalized"
    returns = np.zeros((B, N))
    length = np.zeros(B, dtype=np.int64)
    term = np.zeros(B, dtype=bool)
    trunc = np.zeros(B, dtype=bool)
    live = np.ones(B, dtype=bool)
    final_err = info["attitude_error_deg"].copy()
    rec: dict[str, list] = {k: [] for k in record}
    for _ in range(steps):
        u = np.asarray(policy.act_batch(obs), dtype=np.float64)
        act = (u / lim).astype(np.float32) if normalized else u.astype(np.float32)
        r = env.step(act)
        returns[live] += r.reward[live]
        length[live] += 1
        final_err[live] = r.attitude_error_deg[live]
        term |= r.terminated & live
        trunc |= r.truncated & live
        for k in record:
            v = r.final_obs if k == "obs" else getattr(r, k)
            v = v.copy()
            if v.dtype == np.bool_:
                v[~live] = False
            else:
                v[~live] = np.nan
            rec[k].append(v)
        live &= ~r.done
        if not live.any():
            break
        obs = r.obs
    first = {"attitude_error_deg": info["attitude_error_deg"], "obs": obs0,
             "attitude": info["attitude"], "angular_velocity": info["angular_velocity"]}
    records = {}
    for k, v in rec.items():
        if k in first:  # state-like records include t = 0
            v = [first[k]] + v
        records[k] = np.stack(v)
    return BatchedRollout(seed_list, scenarios, returns, returns.sum(axis=1), length, term,
                          trunc, final_err, records)
