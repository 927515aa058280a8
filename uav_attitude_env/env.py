"""PettingZoo ParallelEnv: cooperative attitude control of N follower UAVs.

The env is the B = 1 view of the one environment shell,
:class:`~uav_attitude_env.batched.BatchedCoopAttitude`: validation, noise, rewards and
termination are that class's; this module turns its arrays into PettingZoo's per-agent
dicts. The class docstring is the user manual; its observation and reward tables are
generated from the task definition (:mod:`uav_attitude_env.task`).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from uav_attitude_env import simulator as sim
from uav_attitude_env.batched import ACTION_MODES, BatchedCoopAttitude
from uav_attitude_env.scenario import NominalModel, Scenario
from uav_attitude_env.task import DEFAULT_TASK, Task, markdown_tables

__all__ = ["CoopAttitudeParallelEnv", "ActionMode", "INFO_KEYS"]

ActionMode = str  # "normalized" | "torque"

#: ground-truth keys of every per-agent info dict, at reset and at every step (the
#: ``reward/<term>`` keys of the task follow them)
INFO_KEYS = ("attitude", "angular_velocity", "torque", "attitude_error_deg", "disturbance",
             "lumped_disturbance", "saturated", "t")

_MANUAL = '''Cooperative attitude tracking of a virtual leader by N follower UAVs.

**Description.** One virtual leader broadcasts the desired attitude ``Q_d(t)`` with rate
``ω_d`` and acceleration ``ω̇_d`` (docs/spec.md §B.2). N followers (the agents) are rigid
bodies with quaternion attitude, a true inertia ``J_i`` that differs from the nominal
``J*`` a controller knows, and external disturbance torques ``d_i(t)``. They exchange
attitude and rate over a directed graph (``a_ij > 0``: i receives from j). Physics: RK4
with zero-order-hold torque, ``physics_substeps`` per control step.

**Action space.** Per agent ``Box(-1, 1, (3,), float32)``: body torque as a fraction of the
scenario's per-axis ``torque_limit`` (N·m), clipped. With ``action_mode="torque"`` the Box
is in N·m, ``[-torque_limit, torque_limit]``, clipped. Actions that are NaN/inf, of the
wrong shape, missing or for an unknown agent raise ``ValueError`` naming the agent.

**Observation space.** Per agent ``Box((D,), float32)``, D = 21 for the default task:

{observation}

With ``sensor_noise`` the observation is computed from noisy measurements (a random small
rotation of each attitude, additive rate noise); rewards use the true state. ``state()``
(``state_space``: ``7N + 8`` float32) is the global true state for centralised critics:
all ``Q_i``, all ``ω_i``, ``Q_d``, ``ω_d``, ``t / horizon``.

**Rewards.** ``r_i = −control_dt · Σ_k w_k c_k`` over the per-step terms, weights in
``scenario.reward_weights`` (default in the table); the unweighted terms are in
``infos[agent]["reward/<term>"]``:

{reward}

On the step an episode diverges the per-step terms are dropped and each follower is
charged ``w_divergence · π² · (horizon − t)``, ``t`` the start of that step.

**Starting state.** ``scenario.initial_state`` (docs/spec.md §B.9: ZYX Euler angles uniform
in ±60°, rates uniform in ±0.1 rad/s for ``paper2022``), hemisphere chosen so
``Q̃_i0(0) ≥ 0``. ``reset(options={{"attitude": (N,4), "angular_velocity": (N,3)}})``
overrides it.

**Episode end.** Truncation after ``round(horizon / control_dt)`` steps (``max_cycles``).
Termination (all agents) when the state is non-finite or any rate component exceeds
``scenario.max_rate``.

**Infos** per agent, with the same keys at reset and at every step: ``attitude`` (true
``Q_i``), ``angular_velocity`` (rad/s), ``torque`` (applied, N·m), ``attitude_error_deg``,
``disturbance`` (true ``d_i(t_k)``), ``lumped_disturbance`` (exact ``ΔM_i(t_k)``,
docs/spec.md §B.5), ``saturated`` (a torque axis was clipped), ``t`` (s) and the
``reward/<term>`` values. At reset the per-step values (torque, disturbances, saturated,
reward terms) are 0/False: no step has been taken.

**Arguments.** ``scenario`` (name or :class:`Scenario`), ``render_mode`` (``"rgb_array"``,
``"human"`` or None), ``action_mode`` (``"normalized"`` or ``"torque"``), ``max_cycles``
(episode length in steps; refused together with ``horizon``), ``task`` (a
:class:`~uav_attitude_env.task.Task`), and any scenario override (e.g.
``control_dt=0.001``).

**Version history.** v0: initial release.
'''


class CoopAttitudeParallelEnv(ParallelEnv):
    __doc__ = _MANUAL.format(**markdown_tables(DEFAULT_TASK))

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
        max_cycles: int | None = None,
        task: Task = DEFAULT_TASK,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} not in {self.metadata['render_modes']}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: {action_mode!r} not in {list(ACTION_MODES)}")
        self.core = BatchedCoopAttitude(scenario, 1, action_mode, autoreset=False, task=task,
                                        max_cycles=max_cycles, **overrides)
        self.family: Scenario = self.core.family
        self.task = task
        self.max_cycles = self.core.max_cycles
        self.render_mode = render_mode
        self.action_mode = action_mode
        self.possible_agents = list(self.core.possible_agents)
        self.agents: list[str] = []
        obs_space, act_space = self.core.single_observation_space, self.core.single_action_space
        #: PettingZoo's dict form of the spaces (the same objects as the methods return)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = self.core.state_space
        self.scenario: Scenario | None = None
        self._term_keys = [f"reward/{t.name}" for t in task.step_terms]
        self._div_key = f"reward/{next(t.name for t in task.reward_terms if t.kind == 'terminal')}"
        self._history: list[NDArray] = []
        self._fig = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        try:
            return self.observation_spaces[agent]
        except KeyError:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        try:
            return self.action_spaces[agent]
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

    @property
    def sim_state(self) -> sim.SimState:
        """The true simulation state (B = 1 arrays, a read-only copy)."""
        return self.core.state

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, info = self.core.reset(seed=[seed], options=options)
        self.scenario = self.core.scenarios[0]
        self.agents = list(self.possible_agents)
        err = info["attitude_error_deg"][0]
        self._history = [err] if self.render_mode else []
        Q, W, o = info["attitude"][0], info["angular_velocity"][0], obs[0]
        z3 = np.zeros((self.num_followers, 3))
        zeros = dict.fromkeys(self._term_keys, 0.0)
        zeros[self._div_key] = 0.0
        infos = {}
        for i, a in enumerate(self.agents):
            d = {"attitude": Q[i], "angular_velocity": W[i], "torque": z3[i].copy(),
                 "attitude_error_deg": float(err[i]), "disturbance": z3[i].copy(),
                 "lumped_disturbance": z3[i].copy(), "saturated": False, "t": 0.0}
            d.update(zeros)
            if "link_age" in info:
                d["link_age"] = info["link_age"][0, i].copy()
            infos[a] = d
        return {a: o[i] for i, a in enumerate(self.agents)}, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a dict keyed by agent, got "
                             f"{type(actions).__name__}")
        r = self.core.step([actions])
        agents = self.agents
        obs = r.obs[0]
        Q, W, tq = r.attitude[0], r.angular_velocity[0], r.torque[0]
        dist, lump = r.disturbance[0], r.lumped_disturbance[0]
        terms = r.terms[0].tolist()
        err = r.attitude_error_deg[0].tolist()
        sat = r.saturated[0].tolist()
        t, dv = float(r.t[0]), float(r.divergence[0])
        keys, dkey = self._term_keys, self._div_key
        infos = {}
        for a, q, w, u, d_, m_, e, s_, c in zip(agents, Q, W, tq, dist, lump, err, sat, terms):
            d = {"attitude": q, "angular_velocity": w, "torque": u, "attitude_error_deg": e,
                 "disturbance": d_, "lumped_disturbance": m_, "saturated": s_, "t": t}
            d.update(zip(keys, c))
            d[dkey] = dv
            infos[a] = d
        if r.link_age is not None:  # rows of a fresh array: each agent's own view
            for a, row in zip(agents, r.link_age[0]):
                infos[a]["link_age"] = row
        if self.render_mode:
            self._history.append(r.attitude_error_deg[0])
        diverged, truncated = bool(r.terminated[0]), bool(r.truncated[0])
        observations = dict(zip(agents, obs))
        rewards = dict(zip(agents, r.reward[0].tolist()))
        terminations = dict.fromkeys(agents, diverged)
        truncations = dict.fromkeys(agents, truncated)
        if diverged or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> NDArray[np.float32]:
        """Global true state ``[Q (N·4), ω (N·3), Q_d (4), ω_d (3), t/horizon]``, float32."""
        if self.scenario is None:
            raise RuntimeError("state() called before reset()")
        s = self.core.state
        wd, _ = self.core.leader_rates()
        v = np.concatenate([s.Q[0].ravel(), s.W[0].ravel(), s.Qd[0], wd[0],
                            [s.t[0] / self.scenario.horizon]])
        hi = self.state_space.high
        return np.clip(np.nan_to_num(v), -hi, hi).astype(np.float32)

    # ------------------------------------------------------------------ render
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode")
            return None
        if self.scenario is None:
            raise RuntimeError("render() called before reset()")
        from uav_attitude_env.rendering import render_frame

        s = self.core.state
        frame, self._fig = render_frame(
            s.Q[0], s.Qd[0], np.array(self._history), self.scenario.control_dt, self._fig,
            human=self.render_mode == "human",
        )
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None

