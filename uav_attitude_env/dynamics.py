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
def _rigid_body_rhs(q, w, u, J, Jinv, d, dq, dw, tmp):
    """Right-hand side of eq. (2) for one body (writes dq, dw)."""
    _kin_rhs(q, w, dq)
    wx, wy, wz = w[0], w[1], w[2]
    hx = J[0, 0] * wx + J[0, 1] * wy + J[0, 2] * wz
    hy = J[1, 0] * wx + J[1, 1] * wy + J[1, 2] * wz
    hz = J[2, 0] * wx + J[2, 1] * wy + J[2, 2] * wz
    tmp[0] = u[0] + d[0] - (wy * hz - wz * hy)
    tmp[1] = u[1] + d[1] - (wz * hx - wx * hz)
    tmp[2] = u[2] + d[2] - (wx * hy - wy * hx)
    for a in range(3):
        dw[a] = Jinv[a, 0] * tmp[0] + Jinv[a, 1] * tmp[1] + Jinv[a, 2] * tmp[2]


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


@njit(cache=True, error_model="numpy")
def follower_rk4_rows(Q, W, U, J, Jinv, t0, h, nsub, amp, freq, phase, bias):
    """In-place RK4 of M bodies over ``nsub`` substeps of size ``h`` (s)."""
    M = Q.shape[0]
    k1q = np.empty(4)
    k2q = np.empty(4)
    k3q = np.empty(4)
    k4q = np.empty(4)
    k1w = np.empty(3)
    k2w = np.empty(3)
    k3w = np.empty(3)
    k4w = np.empty(3)
    qs = np.empty(4)
    ws = np.empty(3)
    d = np.empty(3)
    tmp = np.empty(3)
    for m in range(M):
        q = Q[m]
        w = W[m]
        u = U[m]
        Jm = J[m]
        Ji = Jinv[m]
        a_, f_, p_, b_ = amp[m], freq[m], phase[m], bias[m]
        t = t0[m]
        for _ in range(nsub):
            _eval_sinusoids(a_, f_, p_, b_, t, d)
            _rigid_body_rhs(q, w, u, Jm, Ji, d, k1q, k1w, tmp)
            _axpy(q, 0.5 * h, k1q, qs)
            _axpy(w, 0.5 * h, k1w, ws)
            _eval_sinusoids(a_, f_, p_, b_, t + 0.5 * h, d)
            _rigid_body_rhs(qs, ws, u, Jm, Ji, d, k2q, k2w, tmp)
            _axpy(q, 0.5 * h, k2q, qs)
            _axpy(w, 0.5 * h, k2w, ws)
            _rigid_body_rhs(qs, ws, u, Jm, Ji, d, k3q, k3w, tmp)
            _axpy(q, h, k3q, qs)
            _axpy(w, h, k3w, ws)
            _eval_sinusoids(a_, f_, p_, b_, t + h, d)
            _rigid_body_rhs(qs, ws, u, Jm, Ji, d, k4q, k4w, tmp)
            _rk4_update(q, h, k1q, k2q, k3q, k4q)
            _rk4_update(w, h, k1w, k2w, k3w, k4w)
            qnormalize(q)
            t += h


@njit(cache=True, error_model="numpy")
def follower_lag_rk4_rows(Q, W, Ua, Uc, tau, J, Jinv, t0, h, nsub, amp, freq, phase, bias):
    """In-place RK4 of M bodies with first-order actuators (docs/communication.md §4).

    The applied torque ``Ua (M, 3)`` is a state: ``τ u̇ = u_cmd − u`` with the saturated
    command ``Uc`` held over the step, integrated in the same RK4 stages as the rigid body
    (``J ω̇ = u − ω × Jω + d``), so the lag is part of the continuous dynamics."""
    M = Q.shape[0]
    k1q = np.empty(4)
    k2q = np.empty(4)
    k3q = np.empty(4)
    k4q = np.empty(4)
    k1w = np.empty(3)
    k2w = np.empty(3)
    k3w = np.empty(3)
    k4w = np.empty(3)
    k1u = np.empty(3)
    k2u = np.empty(3)
    k3u = np.empty(3)
    k4u = np.empty(3)
    qs = np.empty(4)
    ws = np.empty(3)
    us = np.empty(3)
    d = np.empty(3)
    tmp = np.empty(3)
    r = 1.0 / tau
    for m in range(M):
        q = Q[m]
        w = W[m]
        u = Ua[m]
        uc = Uc[m]
        Jm = J[m]
        Ji = Jinv[m]
        a_, f_, p_, b_ = amp[m], freq[m], phase[m], bias[m]
        t = t0[m]
        for _ in range(nsub):
            _eval_sinusoids(a_, f_, p_, b_, t, d)
            _rigid_body_rhs(q, w, u, Jm, Ji, d, k1q, k1w, tmp)
            for a in range(3):
                k1u[a] = r * (uc[a] - u[a])
            _axpy(q, 0.5 * h, k1q, qs)
            _axpy(w, 0.5 * h, k1w, ws)
            _axpy(u, 0.5 * h, k1u, us)
            _eval_sinusoids(a_, f_, p_, b_, t + 0.5 * h, d)
            _rigid_body_rhs(qs, ws, us, Jm, Ji, d, k2q, k2w, tmp)
            for a in range(3):
                k2u[a] = r * (uc[a] - us[a])
            _axpy(q, 0.5 * h, k2q, qs)
            _axpy(w, 0.5 * h, k2w, ws)
            _axpy(u, 0.5 * h, k2u, us)
            _rigid_body_rhs(qs, ws, us, Jm, Ji, d, k3q, k3w, tmp)
            for a in range(3):
                k3u[a] = r * (uc[a] - us[a])
            _axpy(q, h, k3q, qs)
            _axpy(w, h, k3w, ws)
            _axpy(u, h, k3u, us)
            _eval_sinusoids(a_, f_, p_, b_, t + h, d)
            _rigid_body_rhs(qs, ws, us, Jm, Ji, d, k4q, k4w, tmp)
            for a in range(3):
                k4u[a] = r * (uc[a] - us[a])
            _rk4_update(q, h, k1q, k2q, k3q, k4q)
            _rk4_update(w, h, k1w, k2w, k3w, k4w)
            _rk4_update(u, h, k1u, k2u, k3u, k4u)
            qnormalize(q)
            t += h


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
            _kin_rhs(q, w, k1)
            _eval_sinusoids(amp[m], freq[m], phase[m], offset[m], t + 0.5 * h, w)
            _axpy(q, 0.5 * h, k1, qs)
            _kin_rhs(qs, w, k2)
            _axpy(q, 0.5 * h, k2, qs)
            _kin_rhs(qs, w, k3)
            _eval_sinusoids(amp[m], freq[m], phase[m], offset[m], t + h, w)
            _axpy(q, h, k3, qs)
            _kin_rhs(qs, w, k4)
            _rk4_update(q, h, k1, k2, k3, k4)
            qnormalize(q)
            t += h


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


@njit(cache=True, error_model="numpy")
def lumped_rows(W, U, D, J, Jinv, Js, out):
    """ΔM rows (docs/spec.md §B.5); see :func:`lumped_disturbance`."""
    tmp = np.empty(3)
    acc = np.empty(3)
    for m in range(W.shape[0]):
        w = W[m]
        for a in range(3):
            tmp[a] = J[m, a, 0] * w[0] + J[m, a, 1] * w[1] + J[m, a, 2] * w[2]
        cx = w[1] * tmp[2] - w[2] * tmp[1]
        cy = w[2] * tmp[0] - w[0] * tmp[2]
        cz = w[0] * tmp[1] - w[1] * tmp[0]
        tmp[0] = U[m, 0] + D[m, 0] - cx
        tmp[1] = U[m, 1] + D[m, 1] - cy
        tmp[2] = U[m, 2] + D[m, 2] - cz
        for a in range(3):  # ω̇ = J⁻¹(u + d − ω×Jω)
            acc[a] = Jinv[m, a, 0] * tmp[0] + Jinv[m, a, 1] * tmp[1] + Jinv[m, a, 2] * tmp[2]
        for a in range(3):  # J*ω̇ and J*ω
            tmp[a] = Js[m, a, 0] * w[0] + Js[m, a, 1] * w[1] + Js[m, a, 2] * w[2]
        out[m, 0] = (Js[m, 0, 0] * acc[0] + Js[m, 0, 1] * acc[1] + Js[m, 0, 2] * acc[2]
                     + w[1] * tmp[2] - w[2] * tmp[1] - U[m, 0])
        out[m, 1] = (Js[m, 1, 0] * acc[0] + Js[m, 1, 1] * acc[1] + Js[m, 1, 2] * acc[2]
                     + w[2] * tmp[0] - w[0] * tmp[2] - U[m, 1])
        out[m, 2] = (Js[m, 2, 0] * acc[0] + Js[m, 2, 1] * acc[1] + Js[m, 2, 2] * acc[2]
                     + w[0] * tmp[1] - w[1] * tmp[0] - U[m, 2])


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
