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

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

from uav_attitude_env import dynamics as _dyn
from uav_attitude_env import quaternion as quat
from uav_attitude_env import simulator as sim
from uav_attitude_env.batch_step import BatchStep
from uav_attitude_env.budget import check_env_batch
from uav_attitude_env.inputs import (
    ACTION_MODES,
    MAX_NUM_ENVS,
    RESET_OPTIONS,
    SeedArg,
    actions_msg_rows,
    actions_rows,
    agent_names,
    batch_seeds,
    check_actions,
    check_threads,
    reset_options,
    where,
)
from uav_attitude_env.pipeline import link_blocks, obs32_rows, run_blocks, step_blocks
from uav_attitude_env.scenario import NominalModel, Scenario, make_scenario
from uav_attitude_env.task import DEFAULT_TASK, Task, TaskContext, features, outputs_rows
from uav_attitude_env.transmission import LinkStage

__all__ = ["BatchStep", "BatchedCoopAttitude", "batch_seeds", "ACTION_MODES", "RESET_OPTIONS",
           "MAX_NUM_ENVS", "agent_names"]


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
        threads: threads of the fused step (1: serial, the default). With n ≥ 2 the
            blocks of environments run on n threads (:func:`pipeline.run_blocks`);
            results are bit for bit those of ``threads=1``. At most
            :data:`~uav_attitude_env.inputs.MAX_THREADS`.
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
                 threads: int = 1, **overrides: Any) -> None:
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
        B, N = int(num_envs), family.num_followers
        #: the communication stage (None with perfect information: the original path)
        self._link: LinkStage | None = None
        if family.limited_information:
            self._link = LinkStage(family, B)
            task = task.with_communication(self._link.entries)
        #: M, floats of message in each action after the 3 torque components
        self.message_dim = family.communication.message_dim
        self._act_dim = 3 + self.message_dim
        self._tau = family.actuator.time_constant
        self._Ua = np.zeros((B * N, 3))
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
        mb = np.full(self.message_dim, family.communication.message_bound, np.float32)
        if action_mode == "normalized":  # torques and messages as fractions of their bounds
            lim = np.ones(3, np.float32)
            mb = np.ones(self.message_dim, np.float32)
        hi_act = np.concatenate([lim, mb])
        self.single_action_space = gymnasium.spaces.Box(-hi_act, hi_act, (self._act_dim,),
                                                        np.float32)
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
        self._lr = np.empty((B, 6))  # leader rates at the step end (fused steps)
        self.threads = check_threads(threads)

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
    def _where(self, e: int, i: int | None = None) -> str:
        """``env e, agent 'follower_i'`` (just the agent when B = 1)."""
        return where(e, i, self.num_envs, self.possible_agents)

    def check_actions(self, actions: Any, finite: bool = True) -> NDArray[np.float64]:
        """Validate a batch action and return it as ``(B, N, A)`` float64, ``A = 3 + M``
        (:func:`uav_attitude_env.inputs.check_actions`)."""
        return check_actions(actions, self.num_envs, self.num_followers, self._act_dim,
                             self.possible_agents, finite)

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
        Qo, Wo = reset_options(options, idx, B, self.num_followers, self.possible_agents)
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
        info = {"attitude": s.Q.copy(), "angular_velocity": s.W.copy(),
                "attitude_error_deg": err, "leader_attitude": s.Qd.copy(), "t": s.t.copy()}
        if self._link is not None:
            info["link_age"] = self._link.link_age(s.k)
        return info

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
        _dyn.sinusoid_rows(p.leader_amp[idx], p.leader_freq[idx], p.leader_phase[idx], p.leader_offset[idx], t, lr,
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
        if self._link is not None:
            return self._observe_link_rows(idx, out)
        lr = np.empty((len(idx), 6))
        _dyn.sinusoid_rows(p.leader_amp[idx], p.leader_freq[idx], p.leader_phase[idx], p.leader_offset[idx], s.t[idx],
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
        obs32_rows(obs, self.obs_high, o32)
        out[idx] = o32
        return out

    def _observe_link_rows(self, idx: NDArray, out: NDArray[np.float32]
                           ) -> NDArray[np.float32]:
        """Reset path with a communication stage: restart its buffers for envs ``idx``
        from their step-0 state and observe through it."""
        p, s, link = self._params, self._state, self._link
        B, N = self.num_envs, self.num_followers
        Qm, Wm = s.Q.copy(), s.W.copy()
        sn = self._sensor_noise(idx)
        if sn is not None:
            Qm[idx] = quat.multiply(s.Q[idx], quat.exp_rotvec(sn[0][idx]))
            Wm[idx] = s.W[idx] + sn[1][idx]
        link.set_episodes(idx, np.stack([self.scenarios[b].adjacency for b in idx]),
                          np.stack([self.scenarios[b].pinning for b in idx]))
        wd, wdd = sim.leader_rates(p, s.t)
        link.reset_rows(idx, self._rngs, s.Q, s.W, Qm, Wm, s.Qd,
                        np.concatenate([wd, wdd], axis=1))
        self._Ua.reshape(B, N, 3)[idx] = 0.0
        if len(link.seg_steps):
            p.A[idx], p.b[idx] = link.graph[0][idx], link.graph[1][idx]
        active = np.zeros(B, dtype=np.bool_)
        active[idx] = True
        obs = np.zeros((B, N, self.task.obs_dim))
        link.observe(s.k, active, Qm, Wm, obs)
        obs = obs[idx]
        if self._ext:
            ctx = TaskContext(Qm[idx], Wm[idx], s.Qd[idx], wd[idx], wdd[idx], p.A[idx],
                              p.b[idx], np.zeros((len(idx), N, 3)), self._lim[idx], obs)
            self.task.fill_extensions(ctx, None, obs, np.zeros(obs.shape[:2] + (1,)))
        o32 = np.empty(obs.shape, dtype=np.float32)
        obs32_rows(obs, self.obs_high, o32)
        out[idx] = o32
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
        msg = None
        if self._act_dim > 3:  # torque, then the message (docs/communication.md)
            msg = np.empty((B, N, self.message_dim))
            bad = actions_msg_rows(raw.reshape(B * N, self._act_dim), self._lim_rows,
                                   self.action_mode == "normalized",
                                   self.family.communication.message_bound,
                                   torque.reshape(B * N, 3), msg.reshape(B * N, -1),
                                   saturated.reshape(B * N))
            width = self._act_dim
        else:
            bad = actions_rows(raw.reshape(B * N, 3), self._lim_rows,
                               self.action_mode == "normalized", torque.reshape(B * N, 3),
                               saturated.reshape(B * N))
            width = 3
        if bad >= 0:
            e, i = divmod(bad // width, N)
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
        applied = torque
        link_age = None
        link = self._link
        # the fast paths, chosen here only: one compiled call per step
        fused = not (self._sensor or self._ext or partial)
        if fused and link is not None:
            lag = sim.NO_LAG
            if self._tau > 0:  # the applied torque is a state (docs/communication.md §4)
                applied = self._Ua.reshape(B, N, 3).copy()
                lag = (self._Ua, self._tau)
            if len(link.seg_steps):  # terms and links use the graph in force
                link.graph_in_force(old.k + 1)
                p.A[:], p.b[:] = link.graph
            state, res = sim.step_buffers(p, self.task, with_obs=False)
            link_age = np.empty((B, N, N + 1), dtype=np.int64)
            ndone = run_blocks(
                link_blocks, B, self.threads,
                (old.Q, old.W, old.Qd, old.t, old.k), torque.reshape(B * N, 3),
                sim.bias_rows(p, noise), p.kernel_args,
                (state.Q, state.W, state.Qd, state.k, state.t),
                (res.disturbance, res.lumped, res.obs, res.terms), lag, self._lr, link.fbuf,
                link.ibuf,
                np.zeros((B, N, 0)) if msg is None else msg, link_age,
                (self._w, applied, self._lim, self._wdiv, self._max_rate, self._num_steps,
                 self.obs_high, obs32, reward, err, team, term, trunc, div))
            terms = res.terms
        elif fused:
            state, res = sim.step_buffers(p, self.task)
            ndone = run_blocks(
                step_blocks, B, self.threads,
                (old.Q, old.W, old.Qd, old.t, old.k), torque.reshape(B * N, 3),
                sim.bias_rows(p, noise), p.kernel_args,
                (state.Q, state.W, state.Qd, state.k, state.t),
                (res.disturbance, res.lumped, res.obs, res.terms), sim.NO_LAG, self._lr,
                (self._w, torque, self._lim, self._wdiv, self._max_rate, self._num_steps,
                 self.obs_high, obs32, reward, err, team, term, trunc, div))
            terms = res.terms
        else:
            lag = sim.NO_LAG
            if self._tau > 0:  # the applied torque is a state (docs/communication.md §4)
                applied = self._Ua.reshape(B, N, 3).copy()
                lag = (self._Ua, self._tau)
            if link is not None and len(link.seg_steps):  # terms use the links in force
                link.graph_in_force(old.k + drawing)
                p.A[:], p.b[:] = link.graph
            state, res = sim.step(p, old, torque, noise, self.task, lag)
            if partial:
                off = ~act
                for name in ("t", "Q", "W", "Qd", "k"):
                    getattr(state, name)[off] = getattr(old, name)[off]
                if self._tau > 0:
                    self._Ua.reshape(B, N, 3)[off] = applied[off]
            obs = res.obs
            sn = self._sensor_noise(np.flatnonzero(drawing)) if self._sensor else None
            Qm, Wm = state.Q, state.W
            if link is not None:  # measurement → transmission → observation
                Qm, Wm = link.measure(state.k, drawing, state.Q, state.W)
                if sn is not None:
                    Qm = quat.multiply(Qm, quat.exp_rotvec(sn[0]))
                    Wm = Wm + sn[1]
                wd, wdd = sim.leader_rates(p, state.t)
                link.transmit(state.k, drawing, Qm, Wm,
                              np.zeros((B, N, 0)) if msg is None else msg, state.Qd,
                              np.concatenate([wd, wdd], axis=1))
                obs = np.zeros((B, N, self._D))
                link.observe(state.k, drawing, Qm, Wm, obs)
                link_age = link.link_age(state.k)
            elif sn is not None:
                Qm = quat.multiply(state.Q, quat.exp_rotvec(sn[0]))
                Wm = state.W + sn[1]
                obs, _ = sim.observe(p, state, Qm, Wm, self.task)
            terms = res.terms
            if self._ext:
                idx = np.arange(B)
                self.task.fill_extensions(
                    self._context(Qm, Wm, state.Qd, state.t, idx, applied, obs),
                    self._context(state.Q, state.W, state.Qd, state.t, idx, applied, res.obs),
                    obs, terms)
            ndone = outputs_rows(obs, terms, self._w, applied, self._lim, state.Q, state.W,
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
            terms[off] = 0.0
            ndone = int(flags.any(axis=0).sum())
        out = BatchStep(obs32, reward, team, term, trunc, obs32, state.Q.copy(),
                        state.W.copy(), applied, saturated, res.disturbance, res.lumped, terms,
                        err, state.t.copy(), div, drawing, state.Qd.copy(), self.task,
                        link_age)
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
