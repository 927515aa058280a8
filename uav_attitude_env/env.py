"""PettingZoo ParallelEnv: cooperative attitude control of N follower UAVs.

The class holds one state value (:class:`~uav_attitude_env.simulator.SimState`) and one
``np.random.Generator``; all numerics are in the batched core (``simulator``, ``dynamics``,
``task``).
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from uav_attitude_env import quaternion as quat
from uav_attitude_env import simulator as sim
from uav_attitude_env.scenario import NominalModel, Scenario, make_scenario
from uav_attitude_env.task import _first_nonfinite, _scale_clip_rows, _shell_rows

__all__ = ["CoopAttitudeParallelEnv", "ActionMode"]

ActionMode = str  # "normalized" | "torque"
_ACTION_MODES = ("normalized", "torque")


class CoopAttitudeParallelEnv(ParallelEnv):
    """Cooperative attitude tracking of a virtual leader by N follower UAVs.

    **Description.** One virtual leader broadcasts the desired attitude ``Q_d(t)`` with
    rate ``ω_d`` and acceleration ``ω̇_d`` (SPEC A2). N followers (the agents) are rigid
    bodies with quaternion attitude, a true inertia ``J_i`` that differs from the nominal
    ``J*`` a controller knows, and external disturbance torques ``d_i(t)``. They exchange
    attitude and rate over a directed graph (``a_ij > 0``: i receives from j). Physics:
    RK4 with zero-order-hold torque, ``physics_substeps`` per control step.

    **Action space.** Per agent ``Box(-1, 1, (3,), float32)``: body torque as a fraction of
    the scenario's per-axis ``torque_limit`` (N·m), clipped. With
    ``action_mode="torque"`` the Box is in N·m, ``[-torque_limit, torque_limit]``, clipped.
    Actions that are NaN/inf, of the wrong shape, missing or for an unknown agent raise
    ``ValueError`` naming the agent.

    **Observation space.** Per agent ``Box((21,), float32)``:

    =====  =================================================  ======  ======
    index  meaning                                            frame   unit
    =====  =================================================  ======  ======
    0–3    attitude error ``Q̃_i = Q_d* ⊙ Q_i`` [x, y, z, w]   –       –
    4–6    rate error ``ω̃_i = ω_i − R(Q̃_i) ω_d``              body    rad/s
    7–9    leader rate ``R(Q̃_i) ω_d``                         body    rad/s
    10–12  leader acceleration ``R(Q̃_i) ω̇_d``                 body    rad/s²
    13–15  ``Σ_j a_ij vec(Q_j* ⊙ Q_i)``, neighbour attitude     body    –
    16–18  ``Σ_j a_ij (ω_i − R(Q_j*⊙Q_i) ω_j)``, neighbour rate  body    rad/s
    19     leader pinning ``b_i``                              –       –
    20     in-degree ``Σ_j a_ij``                              –       –
    =====  =================================================  ======  ======

    With ``sensor_noise`` the observation is computed from noisy measurements (a random
    small rotation of each attitude, additive rate noise); rewards use the true state.
    ``state()`` (``state_space``: ``7N + 8`` float32) is the global true state for
    centralised critics: all ``Q_i``, all ``ω_i``, ``Q_d``, ``ω_d``, ``t / horizon``.

    **Rewards.** ``r_i = −control_dt · Σ_k w_k c_k`` with named costs (weights in
    ``scenario.reward_weights``): ``attitude = θ_i²`` (rad², error angle),
    ``rate = ‖ω̃_i‖²``, ``effort = ‖u_i/u_max‖²``, ``disagreement = Σ_j a_ij θ_ij²``.
    The unweighted terms are in ``infos[agent]["reward_terms"]``. On the step an episode
    diverges, each follower is also charged ``w_divergence · π² · (horizon − t)`` (term
    ``divergence``): the attitude cost of a 180° error for the rest of the horizon.

    **Starting state.** ``scenario.initial_state`` (SPEC §B.9: ZYX Euler angles uniform in
    ±60°, rates uniform in ±0.1 rad/s for ``paper2022``), hemisphere chosen so
    ``Q̃_i0(0) ≥ 0``. ``reset(options={"attitude": (N,4), "angular_velocity": (N,3)})``
    overrides it.

    **Episode end.** Truncation after ``round(horizon / control_dt)`` steps. Termination
    (all agents) when the state is non-finite or any rate component exceeds
    ``scenario.max_rate``.

    **Infos** per agent: ``attitude`` (true ``Q_i``), ``angular_velocity`` (rad/s),
    ``torque`` (applied, N·m), ``attitude_error_deg``, ``disturbance`` (true ``d_i(t_k)``),
    ``lumped_disturbance`` (exact ``ΔM_i(t_k)``, SPEC §B.5), ``saturated`` (a torque axis
    was clipped), ``reward_terms``, ``t`` (s).

    **Arguments.** ``scenario`` (name or :class:`Scenario`), ``render_mode``
    (``"rgb_array"``, ``"human"`` or None), ``action_mode`` (``"normalized"`` or
    ``"torque"``), and any scenario override (e.g. ``control_dt=0.001``).

    **Version history.** v0: initial release.
    """

    metadata = {
        "name": "coop_attitude_v0",
        "render_modes": ["rgb_array", "human"],
        "is_parallelizable": True,
        "render_fps": 20,
    }

    def __init__(
        self,
        scenario: str | Scenario = "paper2022",
        render_mode: str | None = None,
        action_mode: ActionMode = "normalized",
        **overrides: Any,
    ) -> None:
        self.family: Scenario = make_scenario(scenario, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} not in {self.metadata['render_modes']}")
        if action_mode not in _ACTION_MODES:
            raise ValueError(f"action_mode: {action_mode!r} not in {_ACTION_MODES}")
        self.render_mode = render_mode
        self.action_mode = action_mode
        n = self.family.num_followers
        self.possible_agents = [f"follower_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        lim = self.family.torque_limit.astype(np.float32)
        if action_mode == "normalized":
            self._act_space = gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32)
        else:
            self._act_space = gymnasium.spaces.Box(-lim, lim, (3,), np.float32)
        self._obs_high = self._observation_high()
        self._obs_space = gymnasium.spaces.Box(-self._obs_high, self._obs_high, dtype=np.float32)
        hi_state = np.full(7 * n + 8, np.float32(self.family.max_rate * 10 + 10))
        self.state_space = gymnasium.spaces.Box(-hi_state, hi_state, dtype=np.float32)
        self._rng: np.random.Generator | None = None
        self.scenario: Scenario | None = None
        self._params: sim.EpisodeParams | None = None
        self._state: sim.SimState | None = None
        self._history: list[NDArray] = []
        self._fig = None

    # ------------------------------------------------------------------ spaces
    def _observation_high(self) -> NDArray[np.float32]:
        s = self.family
        deg = 1.0 + float(np.max(s.adjacency.sum(axis=1)))
        if s.randomization is not None:
            deg = float(s.num_followers)
        r = 4.0 * s.max_rate
        hi = np.concatenate([
            np.full(4, 1.0), np.full(9, r), np.full(3, deg), np.full(3, deg * r), [10.0, deg * 10.0]
        ])
        return hi.astype(np.float32)

    @functools.cache  # noqa: B019 - spaces must be the same object
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> int:
        try:
            return self._index[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    # ------------------------------------------------------------------ API
    @property
    def nominal_model(self) -> NominalModel:
        """What a controller may know about the current episode (graph, J*, dt, limits)."""
        return (self.scenario or self.family).nominal()

    @property
    def num_followers(self) -> int:
        return self.family.num_followers

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        rng = self._rng
        self.scenario = self.family.sample(rng)
        n = self.num_followers
        Q0, W0 = self.scenario.initial_state.sample(rng, n)
        if options:
            unknown = set(options) - {"attitude", "angular_velocity"}
            if unknown:
                # warn, not raise: PettingZoo's api tests call reset(options={"options": 1})
                gymnasium.logger.warn(f"reset options: ignoring unknown key(s) {sorted(unknown)}; "
                                      "valid are ['angular_velocity', 'attitude']")
            if options.get("attitude") is not None:
                Q0 = _check_array(options["attitude"], (n, 4), "options['attitude']")
                norms = np.linalg.norm(Q0, axis=1)
                if np.any(np.abs(norms - 1.0) > 1e-6):
                    raise ValueError(
                        f"options['attitude']: rows must be unit quaternions, norms are {norms}")
            if options.get("angular_velocity") is not None:
                W0 = _check_array(options["angular_velocity"], (n, 3), "options['angular_velocity']")
        self._params = sim.episode_params([self.scenario])
        self._lim_rows = np.ascontiguousarray(np.broadcast_to(self.scenario.torque_limit, (n, 3)))
        self._lim1 = self.scenario.torque_limit[None].copy()
        w = self.scenario.reward_weights
        self._wvec = np.array([w.attitude, w.rate, w.disagreement])
        self._state = sim.initial_state([self.scenario], Q0[None], W0[None])
        self.agents = list(self.possible_agents)
        obs = self._observe()
        self._history = [self._error_deg(self._state)] if self.render_mode else []
        infos = {
            a: {
                "attitude": self._state.Q[0, i].copy(),
                "angular_velocity": self._state.W[0, i].copy(),
                "attitude_error_deg": float(self._history[0][i]) if self._history else
                float(np.rad2deg(quat.error_angle(self._state.Qd[0], self._state.Q[0, i]))),
                "t": 0.0,
            }
            for i, a in enumerate(self.agents)
        }
        return {a: obs[i] for i, a in enumerate(self.agents)}, infos

    def _measured_obs(self, obs: NDArray) -> NDArray:
        """Observations ``(1, N, 21)`` float64 of the measured state (sensor noise, if any)."""
        noise = self.scenario.sensor_noise
        if not noise.active:
            return obs
        p, s = self._params, self._state
        Qm = quat.multiply(s.Q, quat.exp_rotvec(self._rng.normal(0.0, noise.attitude_std, s.W.shape)))
        Wm = s.W + self._rng.normal(0.0, noise.rate_std, s.W.shape)
        return sim.observe(p, s, Qm, Wm)[0]

    def _observe(self) -> NDArray[np.float32]:
        """float32 observations ``(N, 21)`` of the current state, clipped to the space."""
        obs32 = self._measured_obs(sim.observe(self._params, self._state)[0])[0].astype(np.float32)
        np.minimum(obs32, self._obs_high, out=obs32)
        np.maximum(obs32, -self._obs_high, out=obs32)
        return obs32

    def torque_from_actions(self, actions: dict[str, Any]) -> tuple[NDArray, NDArray]:
        """Validate an action dict and return ``(torque (N,3) N·m, saturated (N,) bool)``."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a dict keyed by agent, got {type(actions).__name__}")
        agents = self.agents
        try:  # fast path: one array conversion for all agents
            raw = np.array([actions[a] for a in agents], dtype=np.float64)
            ok = raw.shape == (len(agents), 3) and len(actions) == len(agents)
            ok = ok and _first_nonfinite(raw) < 0
        except (KeyError, ValueError, TypeError):
            ok = False
        if not ok:
            raw = self._diagnose_actions(actions)
        torque = np.empty_like(raw)
        saturated = np.empty(raw.shape[0], dtype=np.bool_)
        _scale_clip_rows(raw, self._lim_rows, self.action_mode == "normalized", torque, saturated)
        return torque, saturated

    def _diagnose_actions(self, actions: dict[str, Any]) -> NDArray:
        """Slow path: find and name the offending agent."""
        for a in actions:
            if a not in self._index:
                raise ValueError(f"actions: unknown agent {a!r}; agents are {self.possible_agents}")
        raw = np.empty((len(self.agents), 3))
        for k, a in enumerate(self.agents):
            if a not in actions:
                raise ValueError(f"actions: missing action for live agent {a!r}")
            try:
                v = np.asarray(actions[a], dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"actions[{a!r}]: not a numeric array ({e})") from None
            if v.shape != (3,):
                raise ValueError(f"actions[{a!r}]: expected shape (3,), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"actions[{a!r}]: contains NaN or inf: {v}")
            raw[k] = v
        return raw

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        torque, saturated = self.torque_from_actions(actions)
        p, s, scen = self._params, self._state, self.scenario
        noise = None
        if p.noise_std[0] > 0:
            noise = self._rng.normal(0.0, p.noise_std[0], (1, self.num_followers, 3))
        self._state, res = sim.step(p, s, torque[None], noise)
        s = self._state
        obs64 = self._measured_obs(res.obs)
        n = self.num_followers
        obs32 = np.empty((1, n, 21), dtype=np.float32)
        reward, effort, err = np.empty((1, n)), np.empty((1, n)), np.empty((1, n))
        team, div = np.empty(1), np.empty(1)
        term, trunc = np.empty(1, dtype=np.bool_), np.empty(1, dtype=np.bool_)
        w = scen.reward_weights
        _shell_rows(obs64, res.cost, res.cost @ self._wvec, torque[None], self._lim1, s.Q, s.W,
                    s.k, w.effort, w.divergence, scen.control_dt, scen.max_rate, scen.num_steps,
                    self._obs_high, obs32, reward, effort, err, team, term, trunc, div)
        obs, c, reward, effort, err_deg = obs32[0], res.cost[0], reward[0], effort[0], err[0]
        diverged, truncated = bool(term[0]), bool(trunc[0])
        if self.render_mode:
            self._history.append(err_deg)
        t = float(s.t[0])
        agents = self.agents
        cl, el, dl, sl = c.tolist(), effort.tolist(), err_deg.tolist(), saturated.tolist()
        dv = float(div[0])
        infos = {}
        for i, a in enumerate(agents):
            ci = cl[i]
            infos[a] = {
                "attitude": s.Q[0, i],
                "angular_velocity": s.W[0, i],
                "torque": torque[i],
                "attitude_error_deg": dl[i],
                "disturbance": res.disturbance[0, i],
                "lumped_disturbance": res.lumped[0, i],
                "saturated": sl[i],
                "reward_terms": {"attitude": ci[0], "rate": ci[1], "effort": el[i],
                                 "disagreement": ci[2], "divergence": dv},
                "t": t,
            }
        observations = {a: obs[i] for i, a in enumerate(agents)}
        rewards = dict(zip(agents, reward.tolist()))
        terminations = {a: diverged for a in agents}
        truncations = {a: truncated for a in agents}
        if diverged or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> NDArray[np.float32]:
        """Global true state ``[Q (N·4), ω (N·3), Q_d (4), ω_d (3), t/horizon]``, float32."""
        s = self._state
        if s is None:
            raise RuntimeError("state() called before reset()")
        wd, _ = sim.leader_rates(self._params, s.t)
        v = np.concatenate([s.Q[0].ravel(), s.W[0].ravel(), s.Qd[0], wd[0],
                            [s.t[0] / self.scenario.horizon]])
        hi = self.state_space.high
        return np.clip(v, -hi, hi).astype(np.float32)

    # ------------------------------------------------------------------ render
    def _error_deg(self, s: sim.SimState) -> NDArray:
        return np.rad2deg(quat.error_angle(s.Qd[0], s.Q[0]))

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode")
            return None
        if self._state is None:
            raise RuntimeError("render() called before reset()")
        from uav_attitude_env.rendering import render_frame

        frame, self._fig = render_frame(
            self._state.Q[0], self._state.Qd[0], np.array(self._history),
            self.scenario.control_dt, self._fig, human=self.render_mode == "human",
        )
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def _check_array(x, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a



