"""Residual RL on top of the classical expert.

The executed torque of follower *i* is

    uᵢ = u_expert,ᵢ + scale · aᵢ ⊙ u_max,        aᵢ ∈ [−1, 1]³ (the learned residual),

and the environment clips ``uᵢ`` to ``±u_max`` as usual. ``scale`` is the residual
authority as a fraction of the per-axis torque limit (default 0.1, i.e. ±10 N·m on
``paper2022``).

**Observer sync.** The expert's disturbance observer integrates the torque that is
actually applied (``clip(u, ±u_max)``). The expert's own ``act`` integrates
``clip(u_expert)``, so after every step the wrapper passes the difference to the expert's
public ``correct_applied_torque`` (:func:`sync_applied_torque`), which is exact for the
observers (docs/controller.md §3). A residual of exactly zero leaves the expert untouched,
so the wrapper then reproduces the expert bit for bit (tested against
:func:`~uav_attitude_env.rollout.run_episode`).

Two forms share this logic:

* :class:`ResidualParallelEnv` – a PettingZoo ``ParallelEnv`` whose per-follower
  observation is the env's 21 entries plus the expert's normalised torque
  ``clip(u_expert,ᵢ / u_max, −1, 1)`` (24 float32) and whose action is the residual
  ``aᵢ``. It is trained centralised through
  :class:`~uav_attitude_env.gym_env.CentralizedEnv`; parameter sharing uses the batched
  :class:`~uav_attitude_env.agents.methods.residual_vec.ResidualVecEnv`.
* :class:`ResidualPolicy` – the :class:`~uav_attitude_env.policy.Policy` used for
  evaluation: it runs the expert, asks the learned model for the residual and keeps the
  observer in sync the same way.

No torch here: the learned part is any callable ``features -> residual``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray
from pettingzoo import ParallelEnv
from uav_attitude_env.agents.constants import LAYOUTS
from uav_attitude_env.agents.saved.predictor import (
    as_predictor,
    restart_episodes,
    start_episodes,
)

from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.policy import Policy, torques_to_actions
from uav_attitude_env.registry import make_policy
from uav_attitude_env.scenario import NominalModel, Scenario

__all__ = [
    "EXPERT_FEATURES",
    "make_expert",
    "sync_applied_torque",
    "residual_features",
    "error_gate",
    "check_residual_args",
    "apply_residual",
    "ResidualParallelEnv",
    "ResidualPolicy",
]

#: extra per-follower features appended to the 21 env observations (expert torque / u_max)
EXPERT_FEATURES = 3


def make_expert(name: str = "fntsmc", nominal: NominalModel | None = None,
                **kwargs: Any) -> Policy:
    """Build a classical expert from the policy registry (:func:`registry.make_policy`)."""
    return make_policy(name, nominal, **kwargs)


def sync_applied_torque(expert: Policy, applied: NDArray, own: NDArray) -> None:
    """Tell the expert that ``applied`` torque was applied where it commanded ``own``.

    Args:
        expert: a policy after its ``act``/``act_batch`` of this step.
        applied: ``(N, 3)`` or ``(B, N, 3)`` torque actually applied, N·m (already clipped).
        own: same shape, the expert's own torque clipped to the limit, N·m.

    Calls ``expert.correct_applied_torque(applied − own)`` (part of the Policy protocol;
    the classical controllers correct their observer exactly, stateless policies ignore
    it). Where the two agree nothing is touched, so a zero residual is bit-exact.
    """
    delta = np.asarray(applied, dtype=np.float64) - np.asarray(own, dtype=np.float64)
    if np.any(delta):
        expert.correct_applied_torque(delta if delta.ndim == 3 else delta[None])


def residual_features(obs: NDArray, expert_torque: NDArray, torque_limit: NDArray) -> NDArray:
    """Per-follower features ``(..., N, 24)`` float32: obs ``(..., N, 21)`` + clip(u_e/u_max)."""
    ue = np.clip(np.asarray(expert_torque, dtype=np.float64) / torque_limit, -1.0, 1.0)
    return np.concatenate([np.asarray(obs, dtype=np.float32), ue.astype(np.float32)], axis=-1)


def error_gate(obs: NDArray, gate: float | None) -> NDArray[np.float64]:
    """Residual gate ``tanh((‖q̃ᵢ‖ + ‖ω̃ᵢ‖) / ε)`` per follower, shape ``obs.shape[:-1] + (1,)``.

    ``gate=None`` gives ones (no gating). With a gate the residual fades out as the
    follower converges, so a residual network's bias cannot become a steady-state error.
    """
    o = np.asarray(obs, dtype=np.float64)
    if gate is None:
        return np.ones(o.shape[:-1] + (1,))
    e = np.linalg.norm(o[..., 0:3], axis=-1) + np.linalg.norm(o[..., 4:7], axis=-1)
    return np.tanh(e / float(gate))[..., None]


def check_residual_args(scale: float, penalty: float = 0.0, gate: float | None = None) -> None:
    """Validate residual options; errors name the option."""
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"residual scale: must be a finite number > 0, got {scale!r}")
    if not (np.isfinite(penalty) and penalty >= 0):
        raise ValueError(f"residual penalty: must be a finite number >= 0, got {penalty!r}")
    if gate is not None and not (np.isfinite(gate) and gate > 0):
        raise ValueError(f"residual gate: must be None or a finite number > 0, got {gate!r}")


def apply_residual(expert: Policy, u_expert: NDArray, action: NDArray, obs: NDArray,
                   torque_limit: NDArray, scale: float, gate: float | None
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The residual mapping (module docstring), written once for every form.

    Args:
        expert: the expert after its ``act``/``act_batch`` of this step (its observer is
            told of the applied torque, :func:`sync_applied_torque`).
        u_expert: ``(..., N, 3)`` the expert's torque, N·m.
        action: ``(..., N, 3)`` the learned residual, clipped here to [−1, 1].
        obs: ``(..., N, D)`` the observations the expert acted on (for the gate).
        torque_limit: ``u_max`` broadcastable to ``u_expert``, N·m.
        scale: residual authority (fraction of ``u_max``); gate: ε or None.

    Returns:
        ``(u, a)``: the torque ``u_expert + scale · a ⊙ u_max`` (N·m, before the env's
        clipping) and the gated residual ``a`` in [−1, 1].
    """
    res = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    if gate is not None:
        res = res * error_gate(obs, gate)
    u = u_expert + scale * res * torque_limit
    sync_applied_torque(expert, np.clip(u, -torque_limit, torque_limit),
                        np.clip(u_expert, -torque_limit, torque_limit))
    return u, res


class ResidualParallelEnv(ParallelEnv):
    """Residual-action form of :class:`~uav_attitude_env.env.CoopAttitudeParallelEnv`.

    **Action space.** Per follower ``Box(-1, 1, (3,), float32)``: the residual ``aᵢ``;
    the executed torque is ``u_expert,ᵢ + scale · aᵢ ⊙ u_max`` (clipped by the env).

    **Observation space.** Per follower ``Box((24,), float32)``: the env's 21 entries
    (see the base env's manual) followed by ``clip(u_expert,ᵢ / u_max, −1, 1)``.

    **Rewards, episode end, state.** Those of the base env, minus
    ``penalty · control_dt · ‖aᵢ‖²`` per follower (default 0: the env reward). The
    penalty pulls the residual to zero where it does not pay, e.g. at the target, where
    any constant residual would become a steady-state error (the observer, kept in sync,
    does not compensate it). ``infos[agent]`` adds ``expert_torque`` and
    ``residual_torque`` (N·m, before clipping).

    Args:
        scenario: scenario name or :class:`Scenario`.
        scale: residual authority as a fraction of the torque limit, > 0.
        expert: registered policy name, default ``"fntsmc"``.
        expert_kwargs: options of the expert.
        penalty: weight of the residual-magnitude cost, >= 0.
        gate: ε of :func:`error_gate` (None: no gate); the residual torque becomes
            ``scale · tanh((‖q̃ᵢ‖ + ‖ω̃ᵢ‖)/ε) · aᵢ ⊙ u_max``.
        **overrides: scenario overrides.
    """

    metadata = {"name": "coop_attitude_residual_v0", "render_modes": ["rgb_array"],
                "is_parallelizable": True}

    def __init__(self, scenario: str | Scenario = "paper2022", scale: float = 0.1,
                 expert: str = "fntsmc", expert_kwargs: dict[str, Any] | None = None,
                 render_mode: str | None = None, penalty: float = 0.0, gate: float | None = None,
                 **overrides: Any) -> None:
        check_residual_args(scale, penalty, gate)
        self.penalty = float(penalty)
        self.gate = None if gate is None else float(gate)
        self._obs_raw: NDArray | None = None
        self.base = CoopAttitudeParallelEnv(scenario, render_mode=render_mode, **overrides)
        self.scale = float(scale)
        self.expert_name = expert
        self.expert_kwargs = dict(expert_kwargs or {})
        self.expert = make_expert(expert, self.base.nominal_model, **self.expert_kwargs)
        self.render_mode = render_mode
        self.possible_agents = list(self.base.possible_agents)
        self.agents: list[str] = []
        base_box = self.base.observation_space(self.possible_agents[0])
        hi = np.concatenate([base_box.high, np.ones(EXPERT_FEATURES, np.float32)])
        box = gymnasium.spaces.Box(-hi, hi, dtype=np.float32)
        act = gymnasium.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_spaces = {a: box for a in self.possible_agents}
        self.action_spaces = {a: act for a in self.possible_agents}
        self.state_space = self.base.state_space
        self._u_exp: NDArray | None = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        self.base.observation_space(agent)  # raises naming an unknown agent
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        self.base.action_space(agent)
        return self.action_spaces[agent]

    @property
    def nominal_model(self) -> NominalModel:
        return self.base.nominal_model

    @property
    def scenario(self) -> Scenario:
        return self.base.scenario or self.base.family

    def _expert_step(self, obs: dict[str, NDArray]) -> dict[str, NDArray]:
        u = self.expert.act(obs)
        self._u_exp = np.stack([u[a] for a in self.possible_agents])
        lim = self.scenario.torque_limit
        self._obs_raw = np.stack([obs[a] for a in self.possible_agents])
        feats = residual_features(self._obs_raw, self._u_exp, lim)
        return {a: feats[i] for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.base.reset(seed=seed, options=options)
        self.expert.reset(seed=seed, nominal=self.base.nominal_model)
        self.agents = list(self.base.agents)
        for i in infos.values():
            i["expert_torque"] = np.zeros(3)
            i["residual_torque"] = np.zeros(3)
        return self._expert_step(obs), infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        lim = self.scenario.torque_limit
        res = np.empty((len(self.agents), 3))
        for k, a in enumerate(self.agents):
            if a not in actions:
                raise ValueError(f"actions: missing action for live agent {a!r}")
            v = np.asarray(actions[a], dtype=np.float64)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"actions[{a!r}]: expected 3 finite numbers, got {v!r}")
            res[k] = v
        u_exp = self._u_exp
        u, res = apply_residual(self.expert, u_exp, res, self._obs_raw, lim, self.scale,
                                self.gate)
        r_torque = self.scale * res * lim
        env_act = torques_to_actions(u, lim, self.base.action_mode)
        obs, rew, term, trunc, infos = self.base.step(
            {a: env_act[k] for k, a in enumerate(self.agents)})
        if self.penalty > 0:
            cost = self.penalty * self.scenario.control_dt * np.sum(res * res, axis=1)
            rew = {a: rew[a] - float(cost[k]) for k, a in enumerate(self.possible_agents)}
        for k, a in enumerate(self.possible_agents):
            infos[a]["expert_torque"] = u_exp[k].copy()
            infos[a]["residual_torque"] = r_torque[k]
        self.agents = list(self.base.agents)
        feats = self._expert_step(obs) if self.agents else {}
        return feats, rew, term, trunc, infos

    def state(self) -> NDArray[np.float32]:
        return self.base.state()

    def render(self):
        return self.base.render()

    def close(self) -> None:
        self.base.close()


class ResidualPolicy(Policy):
    """Expert + learned residual as a :class:`Policy` (torques in N·m), batch-first.

    Args:
        expert: the classical expert (built with ``make_expert``).
        predictor: maps features to residuals in [−1, 1]: for ``layout="shared"`` a
            ``(M, 24)`` array of follower rows to ``(M, 3)``; for ``"centralized"``
            ``(B, 24N)`` to ``(B, 3N)``.
        scale: residual authority (fraction of the torque limit).
        layout: ``"shared"`` or ``"centralized"``.
        gate: ε of :func:`error_gate`, or None.
        policy_id: leaderboard name.
        config: extra configuration recorded by :meth:`config`.
    """

    def __init__(self, expert: Policy, predictor: Callable[[NDArray], NDArray], scale: float,
                 layout: str = "shared", policy_id: str = "residual",
                 config: dict[str, Any] | None = None, gate: float | None = None) -> None:
        super().__init__(expert.nominal)
        check_residual_args(scale, 0.0, gate)
        self.gate = None if gate is None else float(gate)
        if layout not in LAYOUTS:
            raise ValueError(f"layout: {layout!r} not in {list(LAYOUTS)}")
        self.expert = expert
        self.predictor = as_predictor(predictor)
        self.scale = float(scale)
        self.layout = layout
        self.policy_id = policy_id
        self._config = dict(config or {})

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        self.expert.reset_batch(nominals, seeds)
        self._N = nominals[0].num_followers
        # new episodes start with no frame history, as ActorPolicy's
        self._lim = start_episodes(self.predictor, nominals, self.layout)

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        self.expert.reset_envs(mask, nominals, seeds)
        restart_episodes(self.predictor, self._lim, mask, nominals, self._N, self.layout)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        obs = np.asarray(obs)
        B, N = obs.shape[:2]
        u_exp = np.asarray(self.expert.act_batch(obs), dtype=np.float64)
        lim = self._lim
        feats = residual_features(obs, u_exp, lim)
        if self.layout == "shared":
            res = self.predictor(feats.reshape(B * N, -1))
        else:
            res = self.predictor(feats.reshape(B, -1))
        out, _ = apply_residual(self.expert, u_exp, np.asarray(res).reshape(B, N, 3), obs, lim,
                                self.scale, self.gate)
        return out

    def internals_batch(self) -> dict[str, NDArray]:
        return self.expert.internals_batch()

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "residual_scale": self.scale, "layout": self.layout,
                "residual_gate": self.gate,
                "expert": self.expert.config(), **self._config}
