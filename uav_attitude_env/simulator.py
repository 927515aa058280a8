"""Batched simulation core shared by every environment form.

:class:`EpisodeParams` packs the constants of B episodes of one scenario family (same N,
time step and limits; per-episode inertia, graph, disturbance and leader) into flat
contiguous arrays once per reset. :class:`SimState` is the state value: time, followers'
attitudes and rates, and the leader attitude. :func:`step` advances the state by one
control period and returns what the task needs: observations, reward-term values, the true
disturbance and the exact lumped disturbance ``ΔM`` of docs/spec.md §B.5.

There is no Python loop over environments or agents: every call is a handful of compiled
kernels over all ``B·N`` rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from uav_attitude_env import dynamics as _dyn
from uav_attitude_env.quaternion import conjmul_rows
from uav_attitude_env.scenario import Scenario
from uav_attitude_env.task import DEFAULT_TASK, Task, features, features_rows, term_rows

__all__ = ["EpisodeParams", "SimState", "StepResult", "episode_params", "replace_episodes",
           "initial_state", "step", "step_rows", "step_buffers", "bias_rows", "observe",
           "leader_rates"]


@dataclass(frozen=True, eq=False)
class EpisodeParams:
    """Constants of B episodes; follower arrays are flattened to ``B·N`` rows."""

    B: int
    N: int
    J: NDArray  # (B·N, 3, 3) true inertia
    Jinv: NDArray  # (B·N, 3, 3)
    Js: NDArray  # (B·N, 3, 3) nominal inertia
    amp: NDArray  # (B·N, 3, K) disturbance sinusoids, scale folded in
    freq: NDArray
    phase: NDArray
    bias: NDArray  # (B·N, 3)
    noise_std: NDArray  # (B,)
    leader_amp: NDArray  # (B, 3, Kl) leader rate sinusoids
    leader_freq: NDArray
    leader_phase: NDArray
    leader_offset: NDArray  # (B, 3)
    A: NDArray  # (B, N, N)
    b: NDArray  # (B, N)
    control_dt: float
    substeps: int
    #: the sine memo of the disturbance ``(mt (B·N,), sv (B·N, 3, K))`` and of the leader
    #: rate ``(B,), (B, 3, Kl)``: ``sin(ν t + φ)`` at the time ``mt`` of each row's last
    #: evaluation (NaN: none), a cache of a function of these constants that the next step
    #: reads (``dynamics.follower_step_rows``, ``dynamics.leader_step_rows``); it never
    #: changes a result. Not an init field: every object starts with its own, empty memo
    memo: tuple = field(init=False, repr=False)
    leader_memo: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        M, B = self.amp.shape[0], self.leader_amp.shape[0]
        object.__setattr__(self, "memo", (np.full(M, np.nan), np.zeros(self.amp.shape)))
        object.__setattr__(self, "leader_memo",
                           (np.full(B, np.nan), np.zeros(self.leader_amp.shape)))

    @property
    def kernel_args(self) -> tuple:  # noqa: D401
        """``(J, Jinv, Js, amp, freq, phase, leader_amp, leader_freq, leader_phase,
        leader_offset, A, b, dt, nsub, (memo, leader_memo))``
        in the order :func:`step_rows` takes them (the arrays are updated in place by
        :func:`replace_episodes`, so the tuple stays valid for this object)."""
        args = self.__dict__.get("_args")
        if args is None:
            args = (self.J, self.Jinv, self.Js, self.amp, self.freq, self.phase, self.leader_amp,
                    self.leader_freq, self.leader_phase, self.leader_offset, self.A, self.b, self.control_dt,
                    self.substeps, (self.memo, self.leader_memo))
            object.__setattr__(self, "_args", args)
        return args


@dataclass(eq=False)
class SimState:
    """State value of B episodes: ``t (B,)`` s, ``Q (B,N,4)``, ``W (B,N,3)`` rad/s body,
    ``Qd (B,4)`` leader attitude, ``k (B,)`` control-step counter."""

    t: NDArray
    Q: NDArray
    W: NDArray
    Qd: NDArray
    k: NDArray

    def copy(self) -> SimState:
        return SimState(self.t.copy(), self.Q.copy(), self.W.copy(), self.Qd.copy(), self.k.copy())


@dataclass(eq=False)
class StepResult:
    """Outputs of one control step (arrays over ``(B, N, ...)``).

    ``obs``/``terms`` are at the *new* time; ``disturbance`` and ``lumped`` are the true
    ``d_i(t_k)`` and ``ΔM_i(t_k)`` at the start of the step, with the applied torque.
    """

    obs: NDArray
    terms: NDArray
    disturbance: NDArray
    lumped: NDArray


def _pad_last(a: NDArray, K: int) -> NDArray:
    if a.shape[-1] == K:
        return a
    pad = [(0, 0)] * (a.ndim - 1) + [(0, K - a.shape[-1])]
    return np.pad(a, pad)


def episode_params(scenarios: list[Scenario]) -> EpisodeParams:
    """Pack concrete scenarios (one per episode, same family) into :class:`EpisodeParams`."""
    s0 = scenarios[0]
    for s in scenarios[1:]:
        if (s.num_followers, s.control_dt, s.physics_substeps) != (
            s0.num_followers, s0.control_dt, s0.physics_substeps
        ):
            raise ValueError("episode_params: scenarios differ in num_followers, control_dt or "
                             "physics_substeps and cannot share a batch")
    B, N = len(scenarios), s0.num_followers
    K = max(s.disturbance.amplitude.shape[-1] for s in scenarios)
    Kl = max(s.leader.amplitude.shape[-1] for s in scenarios)
    dist = [s.disturbance.scaled() for s in scenarios]
    J = np.concatenate([s.inertia for s in scenarios])
    c = np.ascontiguousarray
    return EpisodeParams(
        B=B,
        N=N,
        J=c(J),
        Jinv=c(np.linalg.inv(J)),
        Js=c(np.concatenate([s.nominal_inertia for s in scenarios])),
        amp=c(np.concatenate([_pad_last(d[0], K) for d in dist])),
        freq=c(np.concatenate([_pad_last(d[1], K) for d in dist])),
        phase=c(np.concatenate([_pad_last(d[2], K) for d in dist])),
        bias=c(np.concatenate([d[3] for d in dist])),
        noise_std=np.array([s.disturbance.noise_std for s in scenarios]),
        leader_amp=c(np.stack([_pad_last(s.leader.amplitude, Kl) for s in scenarios])),
        leader_freq=c(np.stack([_pad_last(s.leader.frequency, Kl) for s in scenarios])),
        leader_phase=c(np.stack([_pad_last(s.leader.phase, Kl) for s in scenarios])),
        leader_offset=c(np.stack([s.leader.offset for s in scenarios])),
        A=c(np.stack([s.adjacency for s in scenarios])),
        b=c(np.stack([s.pinning for s in scenarios])),
        control_dt=s0.control_dt,
        substeps=s0.physics_substeps,
    )


def replace_episodes(p: EpisodeParams, idx: NDArray, scens: list[Scenario],
                     all_scenarios: list[Scenario]) -> EpisodeParams:
    """Constants with episodes ``idx`` replaced by ``scens`` (in place when they fit).

    ``all_scenarios`` is the full list after the replacement; it is repacked instead when
    a new episode has more sinusoid terms than the packed arrays hold.
    """
    N = p.N
    one = episode_params(scens)
    if one.amp.shape[-1] > p.amp.shape[-1] or one.leader_amp.shape[-1] > p.leader_amp.shape[-1]:
        return episode_params(all_scenarios)
    K, Kl = p.amp.shape[-1], p.leader_amp.shape[-1]
    rows = (np.asarray(idx)[:, None] * N + np.arange(N)).ravel()
    p.J[rows], p.Jinv[rows], p.Js[rows] = one.J, one.Jinv, one.Js
    for name in ("amp", "freq", "phase"):
        getattr(p, name)[rows] = _pad_last(getattr(one, name), K)
    p.bias[rows] = one.bias
    p.noise_std[idx] = one.noise_std
    for name in ("leader_amp", "leader_freq", "leader_phase"):
        getattr(p, name)[idx] = _pad_last(getattr(one, name), Kl)
    p.leader_offset[idx], p.A[idx], p.b[idx] = one.leader_offset, one.A, one.b
    p.memo[0][rows] = p.leader_memo[0][idx] = np.nan  # their memoised sines are stale
    return p


def initial_state(scenarios: list[Scenario], Q0: NDArray, W0: NDArray) -> SimState:
    """State at t = 0 from ``Q0 (B,N,4)``, ``W0 (B,N,3)``.

    Each ``Q_i(0)`` is put in the hemisphere with ``Q̃_i0(0) ≥ 0`` relative to ``Q_d(0)``
    (docs/spec.md §B.2 A4 / erratum E21); the sign is never flipped afterwards.
    """
    B = len(scenarios)
    Qd = np.stack([s.leader.initial_attitude for s in scenarios]).astype(np.float64)
    Q = np.array(Q0, dtype=np.float64)
    Q /= np.linalg.norm(Q, axis=-1, keepdims=True)
    N = Q.shape[1]
    err = np.empty((B * N, 4))
    conjmul_rows(np.repeat(Qd, N, axis=0), Q.reshape(-1, 4), err)
    flip = err[:, 3].reshape(B, N) < 0
    Q[flip] *= -1.0
    return SimState(np.zeros(B), Q, np.array(W0, dtype=np.float64), Qd, np.zeros(B, np.int64))


def leader_rates(p: EpisodeParams, t: NDArray) -> tuple[NDArray, NDArray]:
    """``ω_d(t), ω̇_d(t)`` of each episode, ``(B, 3)`` each, leader frame."""
    out = np.empty((p.B, 6))
    _dyn.sinusoid_rows(p.leader_amp, p.leader_freq, p.leader_phase, p.leader_offset, t, out, True)
    return out[:, :3], out[:, 3:]


def observe(p: EpisodeParams, s: SimState, Q: NDArray | None = None, W: NDArray | None = None,
            task: Task = DEFAULT_TASK):
    """Observations and reward-term values of the state (optionally of measured ``Q``/``W`` instead)."""
    wd, wdd = leader_rates(p, s.t)
    return features(s.Q if Q is None else Q, s.W if W is None else W, s.Qd, wd, wdd, p.A, p.b,
                    task)


@njit(cache=True, error_model="numpy")
def step_rows(s0, U, bias, P, s1, out, lag, lr):
    """Fused physics step over all rows: d(t_k), ΔM(t_k), RK4 of followers and leader,
    then observations/reward-term values of the true state at t_k + dt. Composes the module kernels.

    Arrays travel grouped (tuples):

    * ``s0 = (Q0, W0, Qd0, t, k0)`` the state read, ``s1 = (Q, W, Qd, k, t1)`` the state
      written (``t1 = k·dt``, not accumulated, so long episodes do not drift);
    * ``U (B·N, 3)`` the held (saturated) torque command, ``bias (B·N, 3)`` N·m;
    * ``P`` = :attr:`EpisodeParams.kernel_args`;
    * ``out = (d, lumped, obs, terms)`` written; an ``obs`` of no columns, ``(B, N, 0)``,
      writes the reward terms only (``task.term_rows``: the communication stage forms the
      observations);
    * ``lag = (Ua, tau)``: with ``tau > 0`` the applied torque ``Ua (B·N, 3)`` is a state
      that lags the command (docs/communication.md §4), updated in place; ΔM(t_k) then
      uses the applied ``Ua(t_k)``. With ``tau = 0`` ``Ua`` is not touched;
    * ``lr (B, 6)`` receives ``(ω_d, ω̇_d)`` at ``t1`` (leader frame), for later stages.
    """
    Q0, W0, Qd0, t, k0 = s0
    Q, W, Qd, k, t1 = s1
    d, lumped, obs, terms = out
    (J, Jinv, Js, amp, freq, phase, leader_amp, leader_freq, leader_phase, leader_offset, A, b,
     dt, nsub, memos) = P
    Ua, tau = lag
    B, N = Q0.shape[0], Q0.shape[1]
    M = B * N
    for e in range(B):
        k[e] = k0[e] + 1
        t1[e] = k[e] * dt
        for a in range(4):
            Qd[e, a] = Qd0[e, a]
        for i in range(N):
            for a in range(4):
                Q[e, i, a] = Q0[e, i, a]
            for a in range(3):
                W[e, i, a] = W0[e, i, a]
    Qr = Q.reshape(M, 4)
    Wr = W.reshape(M, 3)
    t_rows = np.empty(M)
    for e in range(B):
        for i in range(N):
            t_rows[e * N + i] = t[e]
    h = dt / nsub
    _dyn.follower_step_rows(Qr, Wr, U, Ua, tau, J, Jinv, Js, t_rows, h, nsub, amp, freq,
                            phase, bias, d.reshape(M, 3), lumped.reshape(M, 3), memos[0])
    _dyn.leader_step_rows(Qd, t, t1, h, nsub, leader_amp, leader_freq, leader_phase,
                          leader_offset, lr, memos[1])
    if obs.shape[2] == 0:  # a later stage forms the observations (communication)
        term_rows(Q, W, Qd, lr[:, :3], A, terms)
    else:
        features_rows(Q, W, Qd, lr[:, :3], lr[:, 3:], A, b, obs, terms)


#: ``lag`` argument of :func:`step_rows` for actuators without lag
NO_LAG = (np.zeros((1, 3)), 0.0)


def step(
    p: EpisodeParams,
    s: SimState,
    torque: NDArray,
    noise: NDArray | None = None,
    task: Task = DEFAULT_TASK,
    lag: tuple[NDArray, float] = NO_LAG,
) -> tuple[SimState, StepResult]:
    """Advance B episodes by one control period with ``torque (B,N,3)`` N·m held.

    Args:
        p: episode constants.
        s: current state (not modified).
        torque: applied (already clipped) torque, body frame, N·m.
        noise: optional held disturbance-noise sample ``(B,N,3)`` N·m, added to ``d``.
        task: sets the observation and reward-term widths; the compiled columns are written here,
            the effort column and extension columns by the env (``task.outputs_rows``,
            ``Task.fill_extensions``).
        lag: ``(Ua (B·N, 3), τ)`` lagged actuators (:func:`step_rows`); ``torque`` is then
            the command and ``Ua`` is advanced in place.

    Returns:
        The new state and a :class:`StepResult`. Observations in the result are of the
        *true* state; environments apply sensor noise themselves.
    """
    U = np.ascontiguousarray(torque, dtype=np.float64).reshape(p.B * p.N, 3)
    new, res = step_buffers(p, task)
    step_rows((s.Q, s.W, s.Qd, s.t, s.k), U, bias_rows(p, noise), p.kernel_args,
              (new.Q, new.W, new.Qd, new.k, new.t),
              (res.disturbance, res.lumped, res.obs, res.terms), lag, np.empty((p.B, 6)))
    return new, res


def bias_rows(p: EpisodeParams, noise: NDArray | None) -> NDArray:
    """Constant disturbance ``(B·N, 3)`` N·m of the step: the bias plus held noise, if any."""
    return p.bias if noise is None else p.bias + noise.reshape(p.B * p.N, 3)


def step_buffers(p: EpisodeParams, task: Task = DEFAULT_TASK, with_obs: bool = True
                 ) -> tuple[SimState, StepResult]:
    """Fresh (uninitialised) arrays for the state and result of one step of ``p``
    (``with_obs=False``: ``obs`` of no columns, the reward terms only, see :func:`step_rows`)."""
    B, N = p.B, p.N
    dl = np.empty((2, B, N, 3))  # d and ΔM
    return (SimState(np.empty(B), np.empty((B, N, 4)), np.empty((B, N, 3)), np.empty((B, 4)),
                     np.empty(B, dtype=np.int64)),
            StepResult(np.empty((B, N, task.obs_dim if with_obs else 0)),
                       np.empty((B, N, len(task.step_terms))),
                       dl[0], dl[1]))
