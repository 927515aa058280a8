"""The one environment shell: B episodes of one scenario family, stepped as arrays.

Every environment form is a view of :class:`BatchedCoopAttitude`: the PettingZoo
``ParallelEnv`` (:mod:`uav_attitude_env.env`) is the B = 1 case, the Gymnasium
``VectorEnv`` (:mod:`uav_attitude_env.vector_env`) and the SB3 parameter-sharing ``VecEnv``
(``uav_attitude_env.agents.vec_env``) wrap it for B > 1. There is therefore one
implementation of action validation, reset options, sensor and disturbance noise,
rewards, termination and auto-reset.

Arrays in, arrays out: actions ``(B, N, 3)``, observations ``(B, N, D)`` float32 (D = 21
for :data:`~uav_attitude_env.task.DEFAULT_TASK`), rewards ``(B, N)``, flags ``(B,)``.
One step is one validation kernel, one :func:`simulator.step` over all ``B·N`` rows and
one compiled kernel for rewards, termination and observation clipping
(:func:`task.outputs_rows`): no Python loop over environments or agents in the hot path
(environments loop only where each one's own generator must draw: disturbance or sensor
noise when the scenario has it, and resets).

**Seeding.** Each environment owns one ``np.random.Generator``. ``reset(seed=s)`` seeds
environment ``b`` with ``s + b`` (Gymnasium's ``SyncVectorEnv`` convention); a sequence
gives one seed per environment; ``None`` keeps an existing generator (fresh entropy on the
first reset). Every draw of environment ``b`` comes from its own generator in a fixed
order (scenario sample, initial state, per-step held disturbance noise, sensor noise), so
env ``b`` of a batch reproduces a B = 1 env reset with ``s + b`` bit for bit, including
its later episodes.

**Auto-reset.** With ``autoreset=True`` (SAME_STEP, what SB3 expects) a finished
environment is reset inside :meth:`~BatchedCoopAttitude.step`; ``obs`` holds the reset
observation and ``final_obs`` the last one of the finished episode. With ``False``,
finished environments keep their final state and must be restarted with
``reset(mask=...)``; :meth:`~BatchedCoopAttitude.step` takes a ``mask`` of the
environments to advance, which is how the Gymnasium adapter implements NEXT_STEP.

**Ownership.** Every array returned (observations, infos, :class:`BatchStep` fields,
:attr:`~BatchedCoopAttitude.state`) is the caller's: it is never written by the env
afterwards, and writing to it does not change the simulation.

**Bad input.** Wrong shapes, NaN/inf, missing or unknown agents raise ``ValueError``
naming the environment index and the agent; reset options that are not a dict raise
``TypeError``; unknown option keys are warned about and ignored (PettingZoo's API test
passes ``options={"options": 1}``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from numba import njit
from numpy.typing import NDArray

from uav_attitude_env import dynamics as _dyn
from uav_attitude_env import quaternion as quat
from uav_attitude_env import simulator as sim
from uav_attitude_env.budget import check_env_batch
from uav_attitude_env.errors import check_real
from uav_attitude_env.scenario import NominalModel, Scenario, make_scenario
from uav_attitude_env.task import (
    DEFAULT_TASK,
    Task,
    TaskContext,
    actions_rows,
    features,
    first_nonfinite,
    outputs_rows,
    reward_info,
)

__all__ = ["BatchStep", "BatchedCoopAttitude", "batch_seeds", "ACTION_MODES", "RESET_OPTIONS",
           "MAX_NUM_ENVS", "agent_names"]

SeedArg = int | Sequence[int | None] | None

ACTION_MODES = ("normalized", "torque")
#: keys ``reset(options=...)`` understands
RESET_OPTIONS = ("attitude", "angular_velocity")
#: largest batch (memory of B·N rows of per-step arrays)
MAX_NUM_ENVS = 1_000_000


def agent_names(n: int) -> list[str]:
    """``["follower_0", …, "follower_{n-1}"]``: string ids at the API, integers inside."""
    return [f"follower_{i}" for i in range(n)]


def batch_seeds(seed: SeedArg, num_envs: int) -> list[int | None]:
    """Per-environment seeds: ``int s`` → ``[s, s+1, …]``; a sequence is used as is.

    Raises:
        ValueError: a seed that is not an integer in ``[0, 2**63)``, or a sequence of the
            wrong length.
    """
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        seeds: list[int | None] = [int(seed) + b for b in range(num_envs)]
    elif isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence | np.ndarray):
        raise TypeError(f"seed: expected None, an int or a sequence of ints, got "
                        f"{type(seed).__name__}")
    else:
        seeds = list(seed)
        if len(seeds) != num_envs:
            raise ValueError(f"seed: got {len(seeds)} seeds for {num_envs} environments")
    out: list[int | None] = []
    for s in seeds:
        if s is None:
            out.append(None)
            continue
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise TypeError(f"seed: expected an int, got {s!r}")
        if not 0 <= int(s) < 2**63:
            raise ValueError(f"seed: must lie in [0, 2**63), got {s}")
        out.append(int(s))
    return out


def _check_array(x: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a


def _numeric(x: Any) -> bool:
    try:
        np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True


@njit(cache=True, error_model="numpy")
def _obs32_rows(obs, hi, obs32):
    """float32 observations clipped to ``±hi`` (the reset path of ``outputs_rows``)."""
    for e in range(obs.shape[0]):
        for i in range(obs.shape[1]):
            for j in range(obs.shape[2]):
                v = np.float32(obs[e, i, j])
                h = hi[j]
                if v > h:
                    v = h
                elif v < -h:
                    v = -h
                obs32[e, i, j] = v


@njit(cache=True, error_model="numpy")
def _fused_step(Q0, W0, Qd0, t, k0, U, bias, J, Jinv, Js, amp, freq, phase, lamp, lfreq,
                lphase, loffset, A, b, dt, nsub, Q, W, Qd, k, t1, d, lumped, obs, cost,
                w, torque, lim, wdiv, max_rate, num_steps, hi, obs32, reward, err, team,
                term, trunc, div):
    """``simulator.step_rows`` then ``task.outputs_rows`` in one compiled call (the step of
    a batch without sensor noise or extension terms); composes them, no new math."""
    sim.step_rows(Q0, W0, Qd0, t, k0, U, bias, J, Jinv, Js, amp, freq, phase, lamp, lfreq,
                  lphase, loffset, A, b, dt, nsub, Q, W, Qd, k, t1, d, lumped, obs, cost)
    return outputs_rows(obs, cost, w, torque, lim, Q, W, k, wdiv, dt, max_rate, num_steps, hi,
                        obs32, reward, err, team, term, trunc, div)


@dataclass(eq=False)
class BatchStep:
    """Result of :meth:`BatchedCoopAttitude.step` for B environments of N followers.

    Attributes:
        obs: ``(B, N, D)`` float32 observations to act on next; for environments that
            were auto-reset this step (``done``) the first observation of their new episode.
        reward: ``(B, N)`` per-agent rewards of the step.
        team_reward: ``(B,)`` sum over agents (the centralised reward).
        terminated: ``(B,)`` divergence (non-finite state or ``|ω| > max_rate``).
        truncated: ``(B,)`` time limit reached (``scenario.num_steps`` steps).
        final_obs: ``(B, N, D)`` float32 observation at the end of the step, before any
            auto-reset (equal to ``obs`` where not ``done``).
        attitude: ``(B, N, 4)`` true attitude at the end of the step (before auto-reset).
        angular_velocity: ``(B, N, 3)`` body rates, rad/s, same time.
        torque: ``(B, N, 3)`` applied (clipped) torque, body frame, N·m.
        saturated: ``(B, N)`` a torque axis was clipped.
        disturbance: ``(B, N, 3)`` true ``d_i(t_k)``, N·m (step start).
        lumped_disturbance: ``(B, N, 3)`` exact ``ΔM_i(t_k)``, N·m (docs/spec.md §B.5).
        cost: ``(B, N, K)`` unweighted per-step reward terms (the task's step terms).
        attitude_error_deg: ``(B, N)`` error angle to the leader at the step end, deg.
        t: ``(B,)`` time at the step end, s.
        divergence: ``(B,)`` the divergence term ``π²·(horizon − t_k)`` (0 unless diverged).
        active: ``(B,)`` environments that were advanced (all unless ``step(mask=...)``).
        leader_attitude: ``(B, 4)`` leader attitude at the step end.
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
    attitude_error_deg: NDArray[np.float64]
    t: NDArray[np.float64]
    divergence: NDArray[np.float64]
    active: NDArray[np.bool_]
    leader_attitude: NDArray[np.float64]
    task: Task = DEFAULT_TASK

    @property
    def done(self) -> NDArray[np.bool_]:
        """``terminated | truncated``, ``(B,)``."""
        return self.terminated | self.truncated

    def reward_info(self) -> dict[str, NDArray[np.float64]]:
        """``{"reward/<term>": (B, N)}``: the unweighted terms (the infos' ``reward/*``)."""
        return reward_info(self.task, self.cost, self.divergence)


class BatchedCoopAttitude:
    """B environments of one scenario family, stepped as arrays (see the module docstring).

    Args:
        scenario: scenario name or :class:`Scenario` (a family if randomized).
        num_envs: B, an integer in ``[1, MAX_NUM_ENVS]``.
        action_mode: ``"normalized"`` (actions in [-1, 1] scaled by ``torque_limit``) or
            ``"torque"`` (N·m); clipped to the limit either way.
        autoreset: reset finished environments inside :meth:`step` (SAME_STEP).
        task: the observation layout and reward terms (:mod:`uav_attitude_env.task`).
        max_cycles: episode length in control steps; sets ``horizon = max_cycles ·
            control_dt`` (an explicit ``horizon`` override as well is refused).
        **overrides: scenario field overrides (``make_scenario``).

    Attributes:
        num_envs, num_followers: B and N.
        family: the scenario family; ``scenarios[b]`` the concrete scenario of env b.
        task: the task definition.
        possible_agents: ``["follower_0", …]``.
        single_observation_space / single_action_space: per-agent float32 Boxes.
        state_space: the global-state Box of one env (``7N + 8``).
        episode_seeds: ``(B,)`` seed that created each env's generator (None = entropy).
        episode_index: ``(B,)`` episodes started by each env since its generator was seeded.
    """

    #: no rendering in the batched form (SB3/Gymnasium look this attribute up)
    render_mode: str | None = None

    def __init__(self, scenario: str | Scenario = "paper2022", num_envs: int = 1,
                 action_mode: str = "normalized", autoreset: bool = True,
                 task: Task = DEFAULT_TASK, max_cycles: int | None = None,
                 **overrides: Any) -> None:
        if (isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer))
                or not 1 <= num_envs <= MAX_NUM_ENVS):
            raise ValueError(f"num_envs: must be an integer in [1, {MAX_NUM_ENVS}], "
                             f"got {num_envs!r}")
        if not isinstance(action_mode, str) or action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: {action_mode!r} not in {list(ACTION_MODES)}")
        if not isinstance(task, Task):
            raise TypeError(f"task: expected a uav_attitude_env.task.Task, got "
                            f"{type(task).__name__}")
        task.check_runnable()
        family = make_scenario(scenario, **overrides)
        if max_cycles is not None:
            if "horizon" in overrides:
                raise ValueError("max_cycles and horizon both given; max_cycles sets the "
                                 "horizon (max_cycles · control_dt), pass only one")
            if (isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer))
                    or max_cycles < 1):
                raise ValueError(f"max_cycles: must be an integer >= 1, got {max_cycles!r}")
            family = family.replace(horizon=int(max_cycles) * family.control_dt)
        self.family: Scenario = family
        self.task = task
        self.max_cycles = family.num_steps
        self.action_mode = action_mode
        self.autoreset = bool(autoreset)
        self.num_envs = B = int(num_envs)
        self.num_followers = N = family.num_followers
        check_env_batch(B, N)  # memory budget of B × N before allocation (budget.py)
        self.possible_agents = agent_names(N)
        degree = float(N) if family.randomization is not None else (
            1.0 + float(np.max(family.adjacency.sum(axis=1))))
        self.obs_high = np.ascontiguousarray(task.observation_high(degree, family.max_rate))
        self.single_observation_space = gymnasium.spaces.Box(-self.obs_high, self.obs_high,
                                                             dtype=np.float32)
        lim = family.torque_limit.astype(np.float32)
        if action_mode == "normalized":
            self.single_action_space = gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32)
        else:
            self.single_action_space = gymnasium.spaces.Box(-lim, lim, (3,), np.float32)
        hi_state = np.full(7 * N + 8, np.float32(family.max_rate * 10 + 10))
        self.state_space = gymnasium.spaces.Box(-hi_state, hi_state, dtype=np.float32)
        self._w = task.weight_vector(family.reward_weights)
        self._wdiv = task.divergence_weight(family.reward_weights)
        self._rngs: list[np.random.Generator | None] = [None] * B
        self.episode_seeds: list[int | None] = [None] * B
        self.episode_index = np.zeros(B, dtype=np.int64)
        self.scenarios: list[Scenario] = [family] * B
        self._params: sim.EpisodeParams | None = None
        self._state: sim.SimState | None = None
        self._lim = np.empty((B, 3))
        self._lim_rows = np.empty((B * N, 3))
        self._finished = np.zeros(B, dtype=bool)
        self._any_finished = False
        self._obs: NDArray[np.float32] | None = None
        self._row_scen: list[Scenario] = list(self.scenarios)
        # per-step constants, looked up once
        self._sensor = family.sensor_noise.active
        self._ext = task.has_extensions
        self._dist_noise = False
        self._all = np.ones(B, dtype=bool)
        self._all.setflags(write=False)
        self._D, self._K = task.obs_dim, len(task.step_terms)
        self._dt, self._max_rate, self._num_steps = (family.control_dt, family.max_rate,
                                                     family.num_steps)

    # ------------------------------------------------------------------ properties
    @property
    def state(self) -> sim.SimState:
        """The true state of the batch (a read-only copy; see the module docstring)."""
        if self._state is None:
            raise RuntimeError("state before reset()")
        s = self._state.copy()
        for a in (s.t, s.Q, s.W, s.Qd, s.k):
            a.setflags(write=False)
        return s

    @property
    def params(self) -> sim.EpisodeParams:
        """Packed constants of the current episodes (do not modify)."""
        if self._params is None:
            raise RuntimeError("params before reset()")
        return self._params

    @property
    def torque_limits(self) -> NDArray[np.float64]:
        """``(B, 3)`` per-axis torque limit of each env's current episode, N·m."""
        return self._lim.copy()

    def nominal_models(self) -> list[NominalModel]:
        """What a controller may know about each env's current episode (graph, J*, dt)."""
        return [s.nominal() for s in self.scenarios]

    def leader_rates(self) -> tuple[NDArray, NDArray]:
        """``(ω_d, ω̇_d)`` of each env at its current time, ``(B, 3)`` each, leader frame."""
        return sim.leader_rates(self.params, self._state.t)

    # ------------------------------------------------------------------ reset
    def _reset_options(self, options: Any, idx: NDArray) -> tuple[Any, Any]:
        """Validated initial-state overrides ``(Q (B,N,4) | None, W (B,N,3) | None)``."""
        if options is None:
            return None, None
        if not isinstance(options, dict):
            raise TypeError(f"reset options: expected a dict or None, got "
                            f"{type(options).__name__}")
        unknown = sorted(set(map(str, options)) - set(RESET_OPTIONS))
        if unknown:
            gymnasium.logger.warn(f"reset options: ignoring unknown key(s) {unknown}; valid "
                                  f"are {sorted(RESET_OPTIONS)}")
        Qo = Wo = None
        if options.get("attitude") is not None:
            Qo = self._option_array(options["attitude"], 4, "options['attitude']")
            with np.errstate(over="ignore", invalid="ignore"):
                norms = np.linalg.norm(Qo[idx], axis=-1)
            bad = np.argwhere(np.abs(norms - 1.0) > 1e-6)
            if bad.size:
                e, i = idx[bad[0, 0]], bad[0, 1]
                raise ValueError(f"options['attitude']: {self._where(e, i)}: not a unit "
                                 f"quaternion (norm {norms[bad[0, 0], i]})")
        if options.get("angular_velocity") is not None:
            Wo = self._option_array(options["angular_velocity"], 3,
                                    "options['angular_velocity']")
        return Qo, Wo

    def _option_array(self, x: Any, k: int, name: str) -> NDArray[np.float64]:
        """A per-follower reset option as ``(B, N, k)``; for B = 1 ``(N, k)`` is expected."""
        B, N = self.num_envs, self.num_followers
        if B == 1:
            a = np.asarray(x) if _numeric(x) else x
            if getattr(a, "shape", None) == (1, N, k):
                a = a[0]
            return _check_array(a, (N, k), name)[None]
        return _check_array(x, (B, N, k), name)

    def _where(self, e: int, i: int | None = None) -> str:
        """``env e, agent 'follower_i'`` (just the agent when B = 1)."""
        ag = "" if i is None else f"agent {self.possible_agents[i]!r}"
        if self.num_envs == 1 and ag:
            return ag
        return f"env {e}" + (f", {ag}" if ag else "")

    def reset(self, seed: SeedArg = None, options: dict | None = None,
              mask: NDArray | None = None) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start new episodes (all environments, or those where ``mask (B,)`` is True).

        Args:
            seed: None (keep each generator), an int ``s`` (env b gets ``s + b``) or a
                sequence of B seeds (entries may be None).
            options: ``{"attitude": (B,N,4), "angular_velocity": (B,N,3)}`` initial-state
                overrides (rows of masked-out envs are ignored).
            mask: reset only these environments.

        Returns:
            ``(obs (B,N,D) float32, info)``, info as :meth:`state_info`.
        """
        B = self.num_envs
        seeds = batch_seeds(seed, B)
        if mask is None:
            idx = np.arange(B)
        else:
            m = np.asarray(mask)
            if m.shape != (B,) or m.dtype != np.bool_:
                raise ValueError(f"mask: expected a boolean array of shape ({B},), got "
                                 f"{m.dtype} {m.shape}")
            idx = np.flatnonzero(m)
        if self._state is None and len(idx) < B:
            raise RuntimeError("reset(mask=...) before a full reset()")
        Qo, Wo = self._reset_options(options, idx)
        for b in idx:
            if seeds[b] is not None or self._rngs[b] is None:
                self._rngs[b] = np.random.default_rng(seeds[b])
                self.episode_seeds[b] = seeds[b]
                self.episode_index[b] = 0
        obs = self._reset_rows(idx, Qo, Wo, full=self._state is None or len(idx) == B)
        self._finished[idx] = False
        self._any_finished = bool(self._finished.any())
        if self._obs is None:
            self._obs = obs
        else:
            self._obs = self._obs.copy()
            self._obs[idx] = obs[idx]
        return self._obs.copy(), self.state_info()

    def state_info(self) -> dict[str, NDArray]:
        """The reset info of the current state: ``attitude (B,N,4)``, ``angular_velocity
        (B,N,3)``, ``attitude_error_deg (B,N)``, ``leader_attitude (B,4)``, ``t (B,)``."""
        s = self._state
        err = np.rad2deg(quat.error_angle(s.Qd[:, None, :], s.Q))
        return {"attitude": s.Q.copy(), "angular_velocity": s.W.copy(),
                "attitude_error_deg": err, "leader_attitude": s.Qd.copy(), "t": s.t.copy()}

    def _draw_episode(self, b: int, Qo, Wo) -> tuple[Scenario, NDArray, NDArray]:
        """Draw env b's next episode from its generator (scenario, then initial state)."""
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
                self._params = sim.replace_episodes(self._params, idx[changed],
                                                    [scens[k] for k in changed],
                                                    self.scenarios)
            s0 = sim.initial_state(scens, Q0, W0)
            s = self._state
            s.t[idx], s.Q[idx], s.W[idx], s.Qd[idx], s.k[idx] = s0.t, s0.Q, s0.W, s0.Qd, s0.k
            for b, sc in zip(idx, scens):
                self._lim[b] = sc.torque_limit
        self._row_scen = list(self.scenarios)
        self._lim_rows = np.ascontiguousarray(np.repeat(self._lim, N, axis=0))
        self._dist_noise = bool(self._params.noise_std.max() > 0)
        return self._observe_rows(idx)

    def _sensor_noise(self, idx: NDArray) -> tuple[NDArray, NDArray] | None:
        """Per-env sensor-noise draws ``(B,N,3)`` ×2 for envs ``idx``: attitude (rad), rate."""
        if not self._sensor:
            return None
        noise = self.family.sensor_noise
        B, N = self.num_envs, self.num_followers
        # one standard_normal(2N·3) per env: N attitude rows then N rate rows, scaled for
        # all envs at once (normal(0, σ) is exactly 0.0 + σ·z in numpy)
        Z = np.zeros((B, 2 * N, 3))
        for b in idx:
            self._rngs[b].standard_normal(out=Z[b])
        return 0.0 + noise.attitude_std * Z[:, :N], 0.0 + noise.rate_std * Z[:, N:]

    def _context(self, Q, W, Qd, t, idx, torque, obs) -> TaskContext:
        p = self._params
        lr = np.empty((len(idx), 6))
        _dyn.sinusoid_rows(p.lamp[idx], p.lfreq[idx], p.lphase[idx], p.loffset[idx], t, lr,
                            True)
        return TaskContext(Q, W, Qd, lr[:, :3], lr[:, 3:], p.A[idx], p.b[idx], torque,
                           self._lim[idx], obs)

    def _observe_rows(self, idx: NDArray) -> NDArray[np.float32]:
        """float32 observations of envs ``idx`` at their current state (reset path)."""
        p, s = self._params, self._state
        B, N = self.num_envs, self.num_followers
        out = np.zeros((B, N, self.task.obs_dim), dtype=np.float32)
        if len(idx) == 0:
            return out
        lr = np.empty((len(idx), 6))
        _dyn.sinusoid_rows(p.lamp[idx], p.lfreq[idx], p.lphase[idx], p.loffset[idx], s.t[idx],
                            lr, True)
        Q, W = s.Q[idx], s.W[idx]
        sn = self._sensor_noise(idx)
        if sn is not None:
            Q = quat.multiply(Q, quat.exp_rotvec(sn[0][idx]))
            W = W + sn[1][idx]
        Q, W = np.ascontiguousarray(Q), np.ascontiguousarray(W)
        obs, _ = features(Q, W, s.Qd[idx], lr[:, :3].copy(), lr[:, 3:].copy(), p.A[idx],
                          p.b[idx], self.task)
        if self._ext:
            ctx = TaskContext(Q, W, s.Qd[idx], lr[:, :3], lr[:, 3:], p.A[idx], p.b[idx],
                              np.zeros((len(idx), N, 3)), self._lim[idx], obs)
            self.task.fill_extensions(ctx, None, obs, np.zeros(obs.shape[:2] + (1,)))
        o32 = np.empty(obs.shape, dtype=np.float32)
        _obs32_rows(obs, self.obs_high, o32)
        out[idx] = o32
        return out

    # ------------------------------------------------------------------ actions
    def check_actions(self, actions: Any, finite: bool = True) -> NDArray[np.float64]:
        """Validate a batch action and return it as ``(B, N, 3)`` float64.

        Accepts an array ``(B, N, 3)``, or a length-B sequence of per-env ``(N, 3)`` arrays
        or per-env dicts ``{agent: (3,)}``. Raises ``ValueError`` naming the environment
        index and the agent of the first bad entry (wrong shape, missing, unknown, NaN/inf;
        ``finite=False`` leaves the NaN/inf check to the caller).
        """
        B, N = self.num_envs, self.num_followers
        check_real(actions, "actions")  # numpy would drop the imaginary part silently
        a = None
        if isinstance(actions, np.ndarray):
            if actions.shape == (B, N, 3) and actions.dtype.kind in "fiu":
                a = actions.astype(np.float64, copy=False)
        elif isinstance(actions, (list, tuple)) and actions and isinstance(actions[0], dict):
            ags = self.possible_agents
            try:  # per-env dicts: exactly the agents, each a (3,) number array
                if len(actions) == B and all(len(r) == N for r in actions):
                    if B == 1:
                        a = np.array([actions[0][g] for g in ags], dtype=np.float64)[None]
                    else:
                        a = np.array([[r[g] for g in ags] for r in actions], dtype=np.float64)
            except (KeyError, TypeError, ValueError, AttributeError):
                a = None
        else:
            try:
                a = np.asarray(actions, dtype=np.float64)
            except (TypeError, ValueError):
                a = None
        if a is None or a.shape != (B, N, 3):  # slow path: name the first bad entry
            a = self._diagnose(actions)
        if finite:
            k = first_nonfinite(a)
            if k >= 0:
                e, i = divmod(k // 3, N)
                raise ValueError(f"actions: {self._where(e, i)}: contains NaN or inf: {a[e, i]}")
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
                        raise ValueError(f"actions: {self._where(e)}: unknown agent {ag!r}; "
                                         f"agents are {agents}")
                per = [r.get(ag) for ag in agents]
            elif isinstance(r, (list, tuple)):  # per-agent rows, possibly ragged
                if len(r) > N:
                    raise ValueError(f"actions: {self._where(e)}: action for unknown agent "
                                     f"index {N} (got {len(r)} agents, expected {N})")
                per = list(r) + [None] * (N - len(r))
            else:
                try:
                    arr = np.asarray(r, dtype=np.float64)
                except (TypeError, ValueError) as err:
                    raise ValueError(f"actions: {self._where(e)}: not a numeric array "
                                     f"({err})") from None
                if arr.ndim != 2 or arr.shape[0] > N:
                    if arr.ndim == 2 and arr.shape[0] > N:
                        raise ValueError(f"actions: {self._where(e)}: action for unknown "
                                         f"agent index {N} (got {arr.shape[0]} agents, "
                                         f"expected {N})")
                    if arr.ndim == 1 and arr.size % 3 == 0 and arr.size // 3 > N:
                        raise ValueError(f"actions: {self._where(e)}: action for unknown "
                                         f"agent index {N}")
                    i = 0 if arr.ndim != 1 else min(arr.size // 3, N - 1)
                    shape = arr.shape if arr.ndim != 1 else (arr.size - 3 * i,)
                    raise ValueError(f"actions: {self._where(e, i)}: expected shape (3,), got "
                                     f"{shape} (batch shape {arr.shape}, expected {(N, 3)})")
                per = list(arr) + [None] * (N - arr.shape[0])
            for i, v in enumerate(per):
                if v is None:
                    raise ValueError(f"actions: {self._where(e, i)}: missing action")
                try:
                    v = np.asarray(v, dtype=np.float64)
                except (TypeError, ValueError) as err:
                    raise ValueError(f"actions: {self._where(e, i)}: not a numeric array "
                                     f"({err})") from None
                if v.shape != (3,):
                    raise ValueError(f"actions: {self._where(e, i)}: expected shape (3,), got "
                                     f"{v.shape}")
                if not np.all(np.isfinite(v)):
                    raise ValueError(f"actions: {self._where(e, i)}: contains NaN or inf: {v}")
                out[e, i] = v
        return out

    # ------------------------------------------------------------------ step
    def step(self, actions: Any, mask: NDArray | None = None) -> BatchStep:
        """Advance the environments by one control step (see :class:`BatchStep`).

        Args:
            actions: ``(B, N, 3)`` (or a per-env sequence, see :meth:`check_actions`) in
                the env's action mode: fractions of ``torque_limit`` or N·m, body frame.
            mask: ``(B,)`` booleans, the environments to advance (default: all). The
                others keep their state and draw nothing; their rewards are 0, their flags
                False and their ``obs`` is their current observation.
        """
        if self._state is None:
            raise RuntimeError("step() before reset()")
        B, N = self.num_envs, self.num_followers
        if mask is None:
            act = None
            live = self._finished
        else:
            act = np.asarray(mask)
            if act.shape != (B,) or act.dtype != np.bool_:
                raise ValueError(f"mask: expected a boolean array of shape ({B},), got "
                                 f"{act.dtype} {act.shape}")
            live = self._finished & act
        if self._any_finished and live.any():
            e = int(np.flatnonzero(live)[0])
            raise RuntimeError(f"step(): env {e} has finished its episode (autoreset=False); "
                               "call reset(mask=...) first")
        torque = np.empty((B, N, 3))
        saturated = np.empty((B, N), dtype=np.bool_)
        raw = self.check_actions(actions, finite=False)
        bad = actions_rows(raw.reshape(B * N, 3), self._lim_rows,
                            self.action_mode == "normalized", torque.reshape(B * N, 3),
                            saturated.reshape(B * N))
        if bad >= 0:
            e, i = divmod(bad // 3, N)
            raise ValueError(f"actions: {self._where(e, i)}: contains NaN or inf: {raw[e, i]}")
        drawing = self._all if act is None else act
        p = self._params
        noise = None
        if self._dist_noise:  # held torque noise, normal(0, σ, (N,3)) = 0.0 + σ·z
            Z = np.zeros((B, N, 3))
            for b in np.flatnonzero((p.noise_std > 0) & drawing):
                self._rngs[b].standard_normal(out=Z[b])
            noise = 0.0 + p.noise_std[:, None, None] * Z
        old = self._state
        partial = act is not None and not act.all()
        obs32 = np.empty((B, N, self._D), dtype=np.float32)
        out64 = np.empty((4, B, N))  # reward, error angle, then team and divergence columns
        reward, err = out64[0], out64[1]
        team, div = out64[2, :, 0], out64[3, :, 0]
        flags = np.empty((2, B), dtype=np.bool_)
        term, trunc = flags[0], flags[1]
        if not (self._sensor or self._ext or partial):  # one compiled call
            state, res = sim.step_buffers(p, self.task)
            ndone = _fused_step(old.Q, old.W, old.Qd, old.t, old.k, torque.reshape(B * N, 3),
                                sim.bias_rows(p, noise), *p.kernel_args, state.Q, state.W,
                                state.Qd, state.k, state.t, res.disturbance, res.lumped,
                                res.obs, res.cost, self._w, torque, self._lim, self._wdiv,
                                self._max_rate, self._num_steps, self.obs_high, obs32,
                                reward, err, team, term, trunc, div)
            cost = res.cost
        else:
            state, res = sim.step(p, old, torque, noise, self.task)
            if partial:
                off = ~act
                for name in ("t", "Q", "W", "Qd", "k"):
                    getattr(state, name)[off] = getattr(old, name)[off]
            obs = res.obs
            sn = self._sensor_noise(np.flatnonzero(drawing)) if self._sensor else None
            if sn is not None:
                Qm = quat.multiply(state.Q, quat.exp_rotvec(sn[0]))
                obs, _ = sim.observe(p, state, Qm, state.W + sn[1], self.task)
            cost = res.cost
            if self._ext:
                idx = np.arange(B)
                Qm_, Wm_ = (state.Q, state.W) if sn is None else (Qm, state.W + sn[1])
                self.task.fill_extensions(
                    self._context(Qm_, Wm_, state.Qd, state.t, idx, torque, obs),
                    self._context(state.Q, state.W, state.Qd, state.t, idx, torque, res.obs),
                    obs, cost)
            ndone = outputs_rows(obs, cost, self._w, torque, self._lim, state.Q, state.W,
                                 state.k, self._wdiv, self._dt, self._max_rate,
                                 self._num_steps, self.obs_high, obs32, reward, err, team,
                                 term, trunc, div)
        if partial:
            off = ~act
            obs32[off] = self._obs[off]
            reward[off] = 0.0
            team[off] = 0.0
            term[off] = trunc[off] = False
            div[off] = 0.0
            cost[off] = 0.0
            ndone = int(flags.any(axis=0).sum())
        out = BatchStep(obs32, reward, team, term, trunc, obs32, state.Q.copy(),
                        state.W.copy(), torque, saturated, res.disturbance, res.lumped, cost,
                        err, state.t.copy(), div, drawing, state.Qd.copy(), self.task)
        self._state = state
        if ndone:
            done = term | trunc
            idx = np.flatnonzero(done)
            if self.autoreset:
                new = self._reset_rows(idx)
                out.obs = obs32.copy()
                out.obs[idx] = new[idx]
            else:
                self._finished[idx] = True
                self._any_finished = True
        self._obs = out.obs.copy()
        return out
