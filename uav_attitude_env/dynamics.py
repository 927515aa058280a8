"""Rigid-body attitude dynamics of the followers and kinematics of the virtual leader.

Truth model (paper eq. (2), docs/spec.md §B.1), per follower, body-frame rates::

    Q̇ = ½ T(Q) ω = ½ Q ⊙ [ω; 0]
    J ω̇ = u − ω × (J ω) + d(t)

The leader follows ``Q̇_d = ½ Q_d ⊙ [ω_d(t); 0]`` with ``ω_d`` in the leader frame.

Integration is classical RK4 with the torque ``u`` held over the control step (zero-order
hold), the disturbance ``d(t)`` evaluated inside the stages, ``n_substeps`` physics steps
per control step and the quaternion renormalised after each (docs/spec.md §B.9).

All functions are pure: arrays in, arrays out. Batch dimensions are arbitrary leading axes
(e.g. ``(B, N, 4)`` for B environments of N followers). Parameters that are the same for
every row may be given without the batch axes; they are broadcast.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from uav_attitude_env.disturbances import sinusoid_axis
from uav_attitude_env.quaternion import qnormalize

__all__ = [
    "SinusoidParams",
    "follower_step",
    "leader_step",
    "leader_rates",
    "disturbance_torque",
    "lumped_disturbance",
    "angular_momentum_inertial",
    "kinetic_energy",
]


@dataclass(frozen=True)
class SinusoidParams:
    """A sum of sinusoids per row and axis: ``y(t) = c + Σ_k a_k sin(ν_k t + φ_k)``.

    Used both for disturbance torques (N·m) and for the leader rate ``ω_d`` (rad/s).

    Attributes:
        amplitude: ``(..., 3, K)`` amplitudes ``a_k``.
        frequency: ``(..., 3, K)`` angular frequencies ``ν_k`` (rad/s).
        phase: ``(..., 3, K)`` phases ``φ_k`` (rad).
        offset: ``(..., 3)`` constant part ``c``.
    """

    amplitude: NDArray[np.float64]
    frequency: NDArray[np.float64]
    phase: NDArray[np.float64]
    offset: NDArray[np.float64]


# --------------------------------------------------------------------------------------
# Compiled kernels. Rows are flattened batch entries.
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True, error_model="numpy")
def _kin_rhs(q, w, dq):
    """Quaternion kinematics of eq. (2): dq = ½ Q ⊙ [ω; 0] (body rates)."""
    dq[0] = 0.5 * (q[3] * w[0] + q[1] * w[2] - q[2] * w[1])
    dq[1] = 0.5 * (q[3] * w[1] + q[2] * w[0] - q[0] * w[2])
    dq[2] = 0.5 * (q[3] * w[2] + q[0] * w[1] - q[1] * w[0])
    dq[3] = -0.5 * (q[0] * w[0] + q[1] * w[1] + q[2] * w[2])


@njit(inline="always", cache=True, error_model="numpy")
def _axpy(x, c, k, out):
    """out = x + c·k (an RK4 stage point)."""
    for i in range(x.shape[0]):
        out[i] = x[i] + c * k[i]


@njit(inline="always", cache=True, error_model="numpy")
def _rk4_update(x, h, k1, k2, k3, k4):
    for i in range(x.shape[0]):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(inline="always", cache=True, error_model="numpy")
def _eval_sinusoids(amp, freq, phase, offset, t, out):
    for a in range(3):
        out[a] = offset[a] + sinusoid_axis(amp[a], freq[a], phase[a], t)


@njit(inline="always", cache=True, error_model="numpy")
def _rhs(q0, q1, q2, q3, w0, w1, w2, u0, u1, u2, d0, d1, d2, J, Ji, m):
    """Eq. (2) for body ``m`` on scalars: ``(Q̇ (4), ω̇ (3))``; the operations and their
    order are part of the env's reproducibility: do not reorder them."""
    dq0 = 0.5 * (q3 * w0 + q1 * w2 - q2 * w1)
    dq1 = 0.5 * (q3 * w1 + q2 * w0 - q0 * w2)
    dq2 = 0.5 * (q3 * w2 + q0 * w1 - q1 * w0)
    dq3 = -0.5 * (q0 * w0 + q1 * w1 + q2 * w2)
    hx = J[m, 0, 0] * w0 + J[m, 0, 1] * w1 + J[m, 0, 2] * w2
    hy = J[m, 1, 0] * w0 + J[m, 1, 1] * w1 + J[m, 1, 2] * w2
    hz = J[m, 2, 0] * w0 + J[m, 2, 1] * w1 + J[m, 2, 2] * w2
    t0 = u0 + d0 - (w1 * hz - w2 * hy)
    t1 = u1 + d1 - (w2 * hx - w0 * hz)
    t2 = u2 + d2 - (w0 * hy - w1 * hx)
    return (dq0, dq1, dq2, dq3,
            Ji[m, 0, 0] * t0 + Ji[m, 0, 1] * t1 + Ji[m, 0, 2] * t2,
            Ji[m, 1, 0] * t0 + Ji[m, 1, 1] * t1 + Ji[m, 1, 2] * t2,
            Ji[m, 2, 0] * t0 + Ji[m, 2, 1] * t1 + Ji[m, 2, 2] * t2)


@njit(inline="always", cache=True, error_model="numpy")
def _dist(amp, freq, phase, bias, m, t):
    """``d(t)`` of row ``m`` (3 scalars), as :func:`_eval_sinusoids` forms it."""
    return (bias[m, 0] + sinusoid_axis(amp[m, 0], freq[m, 0], phase[m, 0], t),
            bias[m, 1] + sinusoid_axis(amp[m, 1], freq[m, 1], phase[m, 1], t),
            bias[m, 2] + sinusoid_axis(amp[m, 2], freq[m, 2], phase[m, 2], t))


@njit(inline="always", cache=True, error_model="numpy")
def _axis_memo(amp, freq, phase, m, a, t, sv):
    """``sinusoid_axis`` of row ``m``, axis ``a`` at ``t``, the same operations, with each
    ``sin`` also stored into the memo ``sv[m, a]``."""
    s = 0.0
    for k in range(amp.shape[2]):
        sn = np.sin(freq[m, a, k] * t + phase[m, a, k])
        sv[m, a, k] = sn
        s += amp[m, a, k] * sn
    return s


@njit(inline="always", cache=True, error_model="numpy")
def _dist_memo(amp, freq, phase, bias, m, t, sv):
    """:func:`_dist`, bit for bit, with its sines stored into ``sv[m]``."""
    return (bias[m, 0] + _axis_memo(amp, freq, phase, m, 0, t, sv),
            bias[m, 1] + _axis_memo(amp, freq, phase, m, 1, t, sv),
            bias[m, 2] + _axis_memo(amp, freq, phase, m, 2, t, sv))


@njit(inline="always", cache=True, error_model="numpy")
def _follower_row(Q, W, Ua, Uc, r, lag, J, Jinv, m, t, h, nsub, amp, freq, phase, bias,
                  d0, d1, d2, given, de0, de1, de2):
    """RK4 of body ``m`` over ``nsub`` substeps of ``h`` s from ``t``, in place; ``(d0, d1,
    d2) = d(t)`` is given by the caller.

    The one RK4 stage structure of the followers. Without lag (``lag`` False) the torque
    ``Ua[m] = Uc[m]`` is held; with lag the applied torque ``Ua[m]`` is a state,
    ``u̇ = r (u_cmd − u)`` with ``r = 1/τ``, integrated in the same stages (docs/
    communication.md §4). ``d`` at the end of a substep is the next substep's ``d(t)``
    (the same time ``t + h``), so it is evaluated once. With ``given``, ``(de0, de1, de2)``
    is the caller's ``d`` at the end of the last substep (:func:`follower_step_rows`).
    """
    q0, q1, q2, q3 = Q[m, 0], Q[m, 1], Q[m, 2], Q[m, 3]
    w0, w1, w2 = W[m, 0], W[m, 1], W[m, 2]
    u0, u1, u2 = Ua[m, 0], Ua[m, 1], Ua[m, 2]
    c0, c1, c2 = Uc[m, 0], Uc[m, 1], Uc[m, 2]
    c = 0.5 * h
    g = h / 6.0
    for sub in range(nsub):
        a0, a1, a2, a3, a4, a5, a6 = _rhs(q0, q1, q2, q3, w0, w1, w2, u0, u1, u2,
                                          d0, d1, d2, J, Jinv, m)
        s0, s1, s2 = u0, u1, u2
        if lag:
            ka0, ka1, ka2 = r * (c0 - u0), r * (c1 - u1), r * (c2 - u2)
            s0, s1, s2 = u0 + c * ka0, u1 + c * ka1, u2 + c * ka2
        d0, d1, d2 = _dist(amp, freq, phase, bias, m, t + 0.5 * h)
        b0, b1, b2, b3, b4, b5, b6 = _rhs(q0 + c * a0, q1 + c * a1, q2 + c * a2, q3 + c * a3,
                                          w0 + c * a4, w1 + c * a5, w2 + c * a6,
                                          s0, s1, s2, d0, d1, d2, J, Jinv, m)
        if lag:
            kb0, kb1, kb2 = r * (c0 - s0), r * (c1 - s1), r * (c2 - s2)
            s0, s1, s2 = u0 + c * kb0, u1 + c * kb1, u2 + c * kb2
        e0, e1, e2, e3, e4, e5, e6 = _rhs(q0 + c * b0, q1 + c * b1, q2 + c * b2, q3 + c * b3,
                                          w0 + c * b4, w1 + c * b5, w2 + c * b6,
                                          s0, s1, s2, d0, d1, d2, J, Jinv, m)
        if lag:
            kc0, kc1, kc2 = r * (c0 - s0), r * (c1 - s1), r * (c2 - s2)
            s0, s1, s2 = u0 + h * kc0, u1 + h * kc1, u2 + h * kc2
        if given and sub == nsub - 1:
            d0, d1, d2 = de0, de1, de2
        else:
            d0, d1, d2 = _dist(amp, freq, phase, bias, m, t + h)
        f0, f1, f2, f3, f4, f5, f6 = _rhs(q0 + h * e0, q1 + h * e1, q2 + h * e2, q3 + h * e3,
                                          w0 + h * e4, w1 + h * e5, w2 + h * e6,
                                          s0, s1, s2, d0, d1, d2, J, Jinv, m)
        q0 += g * (a0 + 2.0 * b0 + 2.0 * e0 + f0)
        q1 += g * (a1 + 2.0 * b1 + 2.0 * e1 + f1)
        q2 += g * (a2 + 2.0 * b2 + 2.0 * e2 + f2)
        q3 += g * (a3 + 2.0 * b3 + 2.0 * e3 + f3)
        w0 += g * (a4 + 2.0 * b4 + 2.0 * e4 + f4)
        w1 += g * (a5 + 2.0 * b5 + 2.0 * e5 + f5)
        w2 += g * (a6 + 2.0 * b6 + 2.0 * e6 + f6)
        if lag:
            kd0, kd1, kd2 = r * (c0 - s0), r * (c1 - s1), r * (c2 - s2)
            u0 += g * (ka0 + 2.0 * kb0 + 2.0 * kc0 + kd0)
            u1 += g * (ka1 + 2.0 * kb1 + 2.0 * kc1 + kd1)
            u2 += g * (ka2 + 2.0 * kb2 + 2.0 * kc2 + kd2)
        n = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)  # quaternion.qnormalize
        q0 /= n
        q1 /= n
        q2 /= n
        q3 /= n
        t += h
    Q[m, 0], Q[m, 1], Q[m, 2], Q[m, 3] = q0, q1, q2, q3
    W[m, 0], W[m, 1], W[m, 2] = w0, w1, w2
    if lag:
        Ua[m, 0], Ua[m, 1], Ua[m, 2] = u0, u1, u2


@njit(cache=True, error_model="numpy")
def follower_rk4_rows(Q, W, U, J, Jinv, t0, h, nsub, amp, freq, phase, bias):
    """In-place RK4 of M bodies over ``nsub`` substeps of size ``h`` (s)."""
    for m in range(Q.shape[0]):
        d0, d1, d2 = _dist(amp, freq, phase, bias, m, t0[m])
        _follower_row(Q, W, U, U, 0.0, False, J, Jinv, m, t0[m], h, nsub, amp, freq, phase,
                      bias, d0, d1, d2, False, 0.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def follower_lag_rk4_rows(Q, W, Ua, Uc, tau, J, Jinv, t0, h, nsub, amp, freq, phase, bias):
    """In-place RK4 of M bodies with first-order actuators (docs/communication.md §4).

    The applied torque ``Ua (M, 3)`` is a state: ``τ u̇ = u_cmd − u`` with the saturated
    command ``Uc`` held over the step, integrated in the same RK4 stages as the rigid body
    (``J ω̇ = u − ω × Jω + d``), so the lag is part of the continuous dynamics."""
    r = 1.0 / tau
    for m in range(Q.shape[0]):
        d0, d1, d2 = _dist(amp, freq, phase, bias, m, t0[m])
        _follower_row(Q, W, Ua, Uc, r, True, J, Jinv, m, t0[m], h, nsub, amp, freq, phase,
                      bias, d0, d1, d2, False, 0.0, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def follower_step_rows(Q, W, U, Ua, tau, J, Jinv, Js, t0, h, nsub, amp, freq, phase, bias,
                       d, lumped, memo):
    """One control step of M bodies, each row in one pass: the true ``d(t_k)`` into
    ``d (M, 3)``, ``ΔM(t_k)`` into ``lumped (M, 3)`` (:func:`lumped_rows`, with the
    applied torque), then RK4 (:func:`follower_rk4_rows`, or with ``tau > 0``
    :func:`follower_lag_rk4_rows` with ``Ua`` the applied torque and ``U`` the command).

    The sines of ``d(t_k)`` are evaluated once for the output and the first RK4 stage:
    the output sums them onto the offset (:func:`sinusoid_rows`), the stage onto 0.0 then
    adds the offset (:func:`_eval_sinusoids`), so both keep their own bits.

    ``memo = (mt (M,), sv (M, 3, K))``, the sine memo: ``sv[m]`` holds
    ``sin(ν t + φ)`` of row m's disturbance at ``t = mt[m]`` (NaN: none). A step stores
    the sines of its last stage's ``d`` (at the end of the step, evaluated before the
    RK4 stages: no store inside them); the next step takes them for ``d(t_k)`` when
    ``t_k`` is that same float (``k·dt`` against ``(k − 1)·dt + dt``: two steps in three
    at 10 ms), instead of calling ``sin`` again. The sine of the same argument is the
    same number, so the memo never changes a result; :func:`simulator.replace_episodes`
    clears the rows whose constants it replaces.
    """
    mt, sv = memo
    lag = tau > 0.0
    r = 1.0 / tau if lag else 0.0
    Uapp = Ua if lag else U
    K = amp.shape[2]
    for m in range(Q.shape[0]):
        t = t0[m]
        hit = mt[m] == t
        d0 = d1 = d2 = 0.0
        for a in range(3):
            so = bias[m, a]
            sr = 0.0
            for k in range(K):
                sn = sv[m, a, k] if hit else np.sin(freq[m, a, k] * t + phase[m, a, k])
                v = amp[m, a, k] * sn
                so += v
                sr += v
            d[m, a] = so
            if a == 0:
                d0 = bias[m, a] + sr
            elif a == 1:
                d1 = bias[m, a] + sr
            else:
                d2 = bias[m, a] + sr
        te = t
        for _ in range(nsub):  # the end of the last substep, as _follower_row reaches it
            te += h
        de0, de1, de2 = _dist_memo(amp, freq, phase, bias, m, te, sv)
        mt[m] = te
        _lumped_row(W, Uapp, d, J, Jinv, Js, lumped, m)
        _follower_row(Q, W, Uapp, U, r, lag, J, Jinv, m, t, h, nsub, amp, freq, phase, bias,
                      d0, d1, d2, True, de0, de1, de2)


@njit(inline="always", cache=True, error_model="numpy")
def _leader_stages_123(q, w, h, amp, freq, phase, offset, t, k1, k2, k3, qs):
    """The leader's first three RK4 stages from ``w = ω_d(t)``: k1, then ``ω_d(t + h/2)``
    into ``w``, k2 and k3."""
    _kin_rhs(q, w, k1)
    _eval_sinusoids(amp, freq, phase, offset, t + 0.5 * h, w)
    _axpy(q, 0.5 * h, k1, qs)
    _kin_rhs(qs, w, k2)
    _axpy(q, 0.5 * h, k2, qs)
    _kin_rhs(qs, w, k3)


@njit(inline="always", cache=True, error_model="numpy")
def _leader_stage_4(q, w, h, k1, k2, k3, k4, qs):
    """The leader's last RK4 stage from ``w = ω_d(t + h)``, the update of ``q`` and its
    renormalisation."""
    _axpy(q, h, k3, qs)
    _kin_rhs(qs, w, k4)
    _rk4_update(q, h, k1, k2, k3, k4)
    qnormalize(q)


@njit(cache=True, error_model="numpy")
def leader_rk4_rows(Q, t0, h, nsub, amp, freq, phase, offset):
    """In-place RK4 of the leader kinematics with analytic ω_d(t) inside the stages."""
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    qs = np.empty(4)
    w = np.empty(3)
    for m in range(Q.shape[0]):
        q = Q[m]
        t = t0[m]
        for _ in range(nsub):
            _eval_sinusoids(amp[m], freq[m], phase[m], offset[m], t, w)
            _leader_stages_123(q, w, h, amp[m], freq[m], phase[m], offset[m], t, k1, k2, k3,
                               qs)
            _eval_sinusoids(amp[m], freq[m], phase[m], offset[m], t + h, w)
            _leader_stage_4(q, w, h, k1, k2, k3, k4, qs)
            t += h


@njit(cache=True, error_model="numpy")
def leader_step_rows(Q, t0, t1, h, nsub, amp, freq, phase, offset, lr, memo):
    """:func:`leader_rk4_rows` from ``t0`` then ``lr = (ω_d, ω̇_d)`` at ``t1``
    (:func:`sinusoid_rows` with the derivative), bit for bit, with a sine memo
    ``memo = (mt (B,), sv (B, 3, Kl))`` as in :func:`follower_step_rows`: the sines of
    ``ω_d(t1)`` are kept, so the next step's first stage (at that same ``t1``) takes them,
    and ``ω_d(t1)`` takes the last stage's sines (stored into the memo as they are
    computed) when ``t0 + h`` is the same float as ``t1``."""
    mt, sv = memo
    Kl = amp.shape[2]
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    qs = np.empty(4)
    w = np.empty(3)
    for m in range(Q.shape[0]):
        q = Q[m]
        t = t0[m]
        tl = np.nan
        for sub in range(nsub):
            if sub == 0 and mt[m] == t:  # _eval_sinusoids on the memo's sines
                for a in range(3):
                    s = 0.0
                    for k in range(Kl):
                        s += amp[m, a, k] * sv[m, a, k]
                    w[a] = offset[m, a] + s
            else:
                _eval_sinusoids(amp[m], freq[m], phase[m], offset[m], t, w)
            _leader_stages_123(q, w, h, amp[m], freq[m], phase[m], offset[m], t, k1, k2, k3,
                               qs)
            tl = t + h
            for a in range(3):  # _eval_sinusoids at t + h, its sines into the memo
                w[a] = offset[m, a] + _axis_memo(amp, freq, phase, m, a, tl, sv)
            _leader_stage_4(q, w, h, k1, k2, k3, k4, qs)
            t += h
        te = t1[m]
        same = tl == te
        for a in range(3):  # sinusoid_rows(..., deriv=True) at t1
            s = offset[m, a]
            ds = 0.0
            for k in range(Kl):
                arg = freq[m, a, k] * te + phase[m, a, k]
                sn = sv[m, a, k] if same else np.sin(arg)
                sv[m, a, k] = sn
                s += amp[m, a, k] * sn
                ds += amp[m, a, k] * freq[m, a, k] * np.cos(arg)
            lr[m, a] = s
            lr[m, 3 + a] = ds
        mt[m] = te


@njit(cache=True, error_model="numpy")
def sinusoid_rows(amp, freq, phase, offset, t, out, deriv):
    """out = y(t); if deriv, also d/dt into out[:, 3:]."""
    for m in range(amp.shape[0]):
        for a in range(3):
            s = offset[m, a]
            ds = 0.0
            for k in range(amp.shape[2]):
                arg = freq[m, a, k] * t[m] + phase[m, a, k]
                s += amp[m, a, k] * np.sin(arg)
                if deriv:
                    ds += amp[m, a, k] * freq[m, a, k] * np.cos(arg)
            out[m, a] = s
            if deriv:
                out[m, 3 + a] = ds


# --------------------------------------------------------------------------------------
# Public, broadcasting API
# --------------------------------------------------------------------------------------


def _rows(a: ArrayLike, lead: tuple[int, ...], tail: tuple[int, ...]) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    return np.ascontiguousarray(np.broadcast_to(arr, lead + tail)).reshape((-1,) + tail)


def _sin_rows(p: SinusoidParams, lead: tuple[int, ...]):
    K = np.shape(p.amplitude)[-1]
    return (
        _rows(p.amplitude, lead, (3, K)),
        _rows(p.frequency, lead, (3, K)),
        _rows(p.phase, lead, (3, K)),
        _rows(p.offset, lead, (3,)),
    )


def follower_step(
    attitude: ArrayLike,
    angular_velocity: ArrayLike,
    torque: ArrayLike,
    inertia: ArrayLike,
    t: ArrayLike,
    dt: float,
    n_substeps: int,
    disturbance: SinusoidParams,
    inertia_inv: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Advance followers by one control step ``dt`` (s) with ``torque`` held.

    Args:
        attitude: ``(..., 4)`` scalar-last unit quaternions (body w.r.t. inertial).
        angular_velocity: ``(..., 3)`` body rates, rad/s.
        torque: ``(..., 3)`` control torque in body frame, N·m, held over the step.
        inertia: ``(..., 3, 3)`` true inertia, kg·m², symmetric positive definite.
        t: start time of the step, s; scalar or broadcastable to the batch shape.
        dt: control step, s.
        n_substeps: RK4 steps of ``dt / n_substeps`` each.
        disturbance: torque model ``d(t)`` (N·m), broadcastable to the batch shape.
        inertia_inv: optional precomputed ``inv(inertia)``.

    Returns:
        New ``(attitude, angular_velocity)`` arrays; the inputs are not modified.
    """
    q = np.asarray(attitude, dtype=np.float64)
    lead = q.shape[:-1]
    Q = _rows(q, lead, (4,)).copy()
    W = _rows(angular_velocity, lead, (3,)).copy()
    U = _rows(torque, lead, (3,))
    J = _rows(inertia, lead, (3, 3))
    # J is already flattened to rows here, so its inverse is too
    Ji = np.linalg.inv(J) if inertia_inv is None else _rows(inertia_inv, lead, (3, 3))
    T0 = _rows(t, lead, ())
    follower_rk4_rows(Q, W, U, J, Ji, T0, dt / n_substeps, int(n_substeps),
                       *_sin_rows(disturbance, lead))
    return Q.reshape(lead + (4,)), W.reshape(lead + (3,))


def leader_step(
    attitude: ArrayLike, t: ArrayLike, dt: float, n_substeps: int, rate: SinusoidParams
) -> NDArray[np.float64]:
    """Advance the leader attitude ``Q_d`` (``(..., 4)``) by ``dt`` s under ``ω_d(t)``."""
    q = np.asarray(attitude, dtype=np.float64)
    lead = q.shape[:-1]
    Q = _rows(q, lead, (4,)).copy()
    leader_rk4_rows(Q, _rows(t, lead, ()), dt / n_substeps, int(n_substeps),
                     *_sin_rows(rate, lead))
    return Q.reshape(lead + (4,))


def leader_rates(rate: SinusoidParams, t: ArrayLike) -> tuple[NDArray, NDArray]:
    """``(ω_d(t), ω̇_d(t))`` in the leader frame, rad/s and rad/s², analytic."""
    lead = np.broadcast_shapes(np.shape(rate.offset)[:-1], np.shape(t))
    out = np.empty((int(np.prod(lead)), 6))
    sinusoid_rows(*_sin_rows(rate, lead), _rows(t, lead, ()), out, True)
    out = out.reshape(lead + (6,))
    return out[..., :3], out[..., 3:]


def disturbance_torque(disturbance: SinusoidParams, t: ArrayLike) -> NDArray[np.float64]:
    """Evaluate the disturbance torque ``d(t)`` (N·m), shape ``(..., 3)``."""
    lead = np.broadcast_shapes(np.shape(disturbance.offset)[:-1], np.shape(t))
    out = np.empty((int(np.prod(lead)), 6))
    sinusoid_rows(*_sin_rows(disturbance, lead), _rows(t, lead, ()), out, False)
    return out[:, :3].reshape(lead + (3,))


@njit(inline="always", cache=True, error_model="numpy")
def _lumped_row(W, U, D, J, Jinv, Js, out, m):
    """ΔM of row ``m`` into ``out[m]`` (docs/spec.md §B.5); see :func:`lumped_disturbance`."""
    w0, w1, w2 = W[m, 0], W[m, 1], W[m, 2]
    h0 = J[m, 0, 0] * w0 + J[m, 0, 1] * w1 + J[m, 0, 2] * w2
    h1 = J[m, 1, 0] * w0 + J[m, 1, 1] * w1 + J[m, 1, 2] * w2
    h2 = J[m, 2, 0] * w0 + J[m, 2, 1] * w1 + J[m, 2, 2] * w2
    cx = w1 * h2 - w2 * h1
    cy = w2 * h0 - w0 * h2
    cz = w0 * h1 - w1 * h0
    t0 = U[m, 0] + D[m, 0] - cx
    t1 = U[m, 1] + D[m, 1] - cy
    t2 = U[m, 2] + D[m, 2] - cz
    # ω̇ = J⁻¹(u + d − ω×Jω)
    a0 = Jinv[m, 0, 0] * t0 + Jinv[m, 0, 1] * t1 + Jinv[m, 0, 2] * t2
    a1 = Jinv[m, 1, 0] * t0 + Jinv[m, 1, 1] * t1 + Jinv[m, 1, 2] * t2
    a2 = Jinv[m, 2, 0] * t0 + Jinv[m, 2, 1] * t1 + Jinv[m, 2, 2] * t2
    # J*ω̇ + ω × J*ω − u
    s0 = Js[m, 0, 0] * w0 + Js[m, 0, 1] * w1 + Js[m, 0, 2] * w2
    s1 = Js[m, 1, 0] * w0 + Js[m, 1, 1] * w1 + Js[m, 1, 2] * w2
    s2 = Js[m, 2, 0] * w0 + Js[m, 2, 1] * w1 + Js[m, 2, 2] * w2
    out[m, 0] = (Js[m, 0, 0] * a0 + Js[m, 0, 1] * a1 + Js[m, 0, 2] * a2
                 + w1 * s2 - w2 * s1 - U[m, 0])
    out[m, 1] = (Js[m, 1, 0] * a0 + Js[m, 1, 1] * a1 + Js[m, 1, 2] * a2
                 + w2 * s0 - w0 * s2 - U[m, 1])
    out[m, 2] = (Js[m, 2, 0] * a0 + Js[m, 2, 1] * a1 + Js[m, 2, 2] * a2
                 + w0 * s1 - w1 * s0 - U[m, 2])


@njit(cache=True, error_model="numpy")
def lumped_rows(W, U, D, J, Jinv, Js, out):
    """ΔM rows (docs/spec.md §B.5); see :func:`lumped_disturbance`."""
    for m in range(W.shape[0]):
        _lumped_row(W, U, D, J, Jinv, Js, out, m)


def lumped_disturbance(
    angular_velocity: ArrayLike,
    torque: ArrayLike,
    disturbance: ArrayLike,
    inertia: ArrayLike,
    nominal_inertia: ArrayLike,
) -> NDArray[np.float64]:
    """Exact lumped disturbance ``ΔM`` of docs/spec.md §B.5 / erratum E20 (N·m), for logging.

    ``ΔM = (J* J⁻¹ − I) u + J* J⁻¹ (d − ω × Jω) + ω × J* ω``, defined by
    ``J* ω̃̇ = f + u + ΔM`` (the paper's eq. (13) misses the ``−ΔJ ω̃̇`` part). It does
    not depend on the leader. Shapes ``(..., 3)`` and ``(..., 3, 3)``.
    """
    w = np.asarray(angular_velocity, dtype=np.float64)
    lead = np.broadcast_shapes(w.shape[:-1], np.shape(torque)[:-1], np.shape(disturbance)[:-1],
                               np.shape(inertia)[:-2], np.shape(nominal_inertia)[:-2])
    J = _rows(inertia, lead, (3, 3))
    out = np.empty((J.shape[0], 3))
    lumped_rows(_rows(w, lead, (3,)), _rows(torque, lead, (3,)), _rows(disturbance, lead, (3,)),
                 J, np.linalg.inv(J), _rows(nominal_inertia, lead, (3, 3)), out)
    return out.reshape(lead + (3,))


def angular_momentum_inertial(
    attitude: ArrayLike, angular_velocity: ArrayLike, inertia: ArrayLike
) -> NDArray[np.float64]:
    """Inertial-frame angular momentum ``R(Q)ᵀ J ω`` (kg·m²/s), conserved torque-free."""
    from uav_attitude_env.quaternion import to_rotation_matrix

    h_body = np.einsum("...ij,...j->...i", np.asarray(inertia, float), angular_velocity)
    return np.einsum("...ij,...j->...i", to_rotation_matrix(attitude), h_body)


def kinetic_energy(angular_velocity: ArrayLike, inertia: ArrayLike) -> NDArray[np.float64]:
    """Rotational kinetic energy ``½ ωᵀ J ω`` (J), conserved torque-free."""
    w = np.asarray(angular_velocity, dtype=np.float64)
    return 0.5 * np.einsum("...i,...ij,...j->...", w, np.asarray(inertia, float), w)
