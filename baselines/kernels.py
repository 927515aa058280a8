"""Compiled kernels of the classical controllers (batch-first): the FNTSMC terms of
docs/spec.md §B.3–B.5, the observers of §B.6 and the FNTSMC and PD steps.

Everything here works on arrays shaped ``(B, N, ...)``: ``B`` environments of ``N``
followers. The per-agent terms are rebuilt from the observation and the nominal inertia
only; no truth field is ever read.

Observation entries read (offsets from ``uav_attitude_env.task.OBS_SLICES``): Q̃ᵢ = Q_d*⊙Qᵢ
(``attitude_error``), ω̃ᵢ (``rate_error``, body, rad/s), R(Q̃ᵢ)ω_d (``leader_rate``, body,
rad/s), R(Q̃ᵢ)ω̇_d (``leader_acceleration``, body, rad/s²). The body rate is ωᵢ = ω̃ᵢ + R(Q̃ᵢ)ω_d.

Observers (docs/spec.md §B.6, paper eqs. (14)-(16) as corrected by erratum E22):

* O1 (Chen 2000): ``ΔM̂ = φ + n₁J*ω̃``, ``φ̇ = −n₁(f + u + ΔM̂)``.
* O2 (paper-mapped, default): O1 plus ``ξ``, ``ΔM̂ = φ + n₁J*ω̃ + ξ``,
  ``ξ̇ = n₂ sig^{n_m}(ς) + n₃ sgn(ς)`` with the measurable ``ς = φ/n₁ + J*ω̃``
  (``ς̇ = ΔM − ΔM̂``).
* O3 (super-twisting, not in the paper): ``ς = J*ω̃ − z``,
  ``ΔM̂ = λ₁ sig^{½}(ς) + λ₃ ς + ξ``, ``ż = f + u + ΔM̂``, ``ξ̇ = λ₂ sgn(ς)``.

The observer is stepped with forward Euler after the control is computed, with the
torque actually applied (clipped to the torque limit), so ``ΔM̂(t_k)`` never depends
on ``u(t_k)`` (no algebraic loop, docs/spec.md §B.6).

The controller kernels ``fntsmc_rows`` and ``pd_rows`` live in this file next to every
helper they inline: numba's on-disk cache is only invalidated by edits to the file that
defines the cached function (and ``uav_attitude_env._jit_cache`` keys the cache on all
sources besides).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from uav_attitude_env.quaternion import hamilton, qrot
from uav_attitude_env.task import OBS_DIM, OBS_SLICES

__all__ = ["OBSERVERS", "h_fun", "h_prime", "sliding_terms", "fntsmc_rows", "pd_rows",
           "leader_observer_rows"]

#: observer name -> kernel code (0 = no observer, ΔM̂ ≡ 0)
OBSERVERS: dict[str | None, int] = {None: 0, "none": 0, "O1": 1, "O2": 2, "O3": 3}

# observation offsets (numba freezes these module globals into the kernels)
_QA = OBS_SLICES["attitude_error"].start
_WE = OBS_SLICES["rate_error"].start
_WD = OBS_SLICES["leader_rate"].start
_AD = OBS_SLICES["leader_acceleration"].start
_PIN = OBS_SLICES["pinning"].start
# communication block of a limited-information observation (docs/communication.md §4):
# own measured state (7), leader mask, age and packet (12), then K neighbour slots
_OWN, _LEAD, _SLOT = OBS_DIM, OBS_DIM + 7, OBS_DIM + 19


# --------------------------------------------------------------------------------------
# Scalar kernels
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True, error_model="numpy")
def _sgn(x):
    """sgn with sgn(0) = 0 (docs/spec.md §B.0)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(inline="always", cache=True, error_model="numpy")
def _sig(x, a):
    """sig^a(x) = sgn(x)|x|^a."""
    if x > 0.0:
        return x**a
    if x < 0.0:
        return -((-x) ** a)
    return 0.0


@njit(inline="always", cache=True, error_model="numpy")
def _switch(x, phi, mode):
    """Φ(x): sgn (mode 0) or sat(x/φ) = clip(x/φ, −1, 1) (mode 1)."""
    if mode == 0:
        return _sgn(x)
    y = x / phi
    if y > 1.0:
        return 1.0
    if y < -1.0:
        return -1.0
    return y


@njit(inline="always", cache=True, error_model="numpy")
def _h(x, r, g):
    """C¹ FNTSM function of eq. (9) as corrected by erratum E16, one axis.

    ``sig^r(x)`` for ``|x| > g``, else ``δ₁x + δ₂ sgn(x) x²`` with
    ``δ₁ = (2−r)g^{r−1}``, ``δ₂ = (r−1)g^{r−2}``: value ``g^r`` and slope ``r g^{r−1}``
    match at ``|x| = g``, so h is continuous with a continuous derivative.
    """
    ax = abs(x)
    if ax > g:
        return _sig(x, r)
    d1 = (2.0 - r) * g ** (r - 1.0)
    d2 = (r - 1.0) * g ** (r - 2.0)
    return d1 * x + d2 * _sgn(x) * x * x


@njit(inline="always", cache=True, error_model="numpy")
def _hp(x, r, g):
    """h′(x): ``r|x|^{r−1}`` for ``|x| > g``, else ``δ₁ + 2δ₂|x|`` (0 < h′ ≤ δ₁)."""
    ax = abs(x)
    if ax > g:
        return r * ax ** (r - 1.0)
    d1 = (2.0 - r) * g ** (r - 1.0)
    d2 = (r - 1.0) * g ** (r - 2.0)
    return d1 + 2.0 * d2 * ax


@njit(cache=True, error_model="numpy")
def _h_rows(x, r, g, out, deriv):
    flat = x.ravel()
    o = out.ravel()
    for k in range(flat.shape[0]):
        o[k] = _hp(flat[k], r, g) if deriv else _h(flat[k], r, g)


def h_fun(x: NDArray, r: float = 0.6, g: float = 0.01) -> NDArray[np.float64]:
    """Element-wise C¹ switching function h of eq. (9) (erratum E16), dimensionless."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _h_rows(x, float(r), float(g), out, False)
    return out


def h_prime(x: NDArray, r: float = 0.6, g: float = 0.01) -> NDArray[np.float64]:
    """Element-wise derivative h′ of :func:`h_fun`."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _h_rows(x, float(r), float(g), out, True)
    return out


# --------------------------------------------------------------------------------------
# Per-agent terms of docs/spec.md §B.3-B.5 (eqs. (4), (8), (11), (12) corrected)
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True, error_model="numpy")
def _agent_terms(o, Js, k1, k2, r, g, sig_out, f_out, x_out, jwe_out):
    """σᵢ = J*sᵢ*, fᵢ, xᵢ and J*ω̃ᵢ of one agent from its observation row ``o`` (21,).

    sᵢ* = ω̃ + k₁q̃ + k₂h(q̃)                                    (eq. (8), erratum E15/16)
    fᵢ  = −ω×(J*ω) + J*[ω̃×(Rω_d) − Rω̇_d]                       (ω̃ channel of eq. (12))
    xᵢ  = fᵢ + J*[(k₁ + k₂h′(q̃))∘q̃̇],  q̃̇ = ½(q̃₀ω̃ + q̃×ω̃)     (eq. (12), erratum E19)
    """
    qx, qy, qz, q0 = o[_QA], o[_QA + 1], o[_QA + 2], o[_QA + 3]
    ex, ey, ez = o[_WE], o[_WE + 1], o[_WE + 2]
    dx, dy, dz = o[_WD], o[_WD + 1], o[_WD + 2]
    ax, ay, az = o[_AD], o[_AD + 1], o[_AD + 2]
    wx, wy, wz = ex + dx, ey + dy, ez + dz
    # q̃̇ = ½ E(Q̃) ω̃, eq. (5)
    pdx = 0.5 * (q0 * ex + qy * ez - qz * ey)
    pdy = 0.5 * (q0 * ey + qz * ex - qx * ez)
    pdz = 0.5 * (q0 * ez + qx * ey - qy * ex)
    s0 = ex + k1 * qx + k2 * _h(qx, r, g)
    s1 = ey + k1 * qy + k2 * _h(qy, r, g)
    s2 = ez + k1 * qz + k2 * _h(qz, r, g)
    c0 = (k1 + k2 * _hp(qx, r, g)) * pdx
    c1 = (k1 + k2 * _hp(qy, r, g)) * pdy
    c2 = (k1 + k2 * _hp(qz, r, g)) * pdz
    # ω̃ × (Rω_d) − Rω̇_d
    v0 = ey * dz - ez * dy - ax
    v1 = ez * dx - ex * dz - ay
    v2 = ex * dy - ey * dx - az
    jw0 = Js[0, 0] * wx + Js[0, 1] * wy + Js[0, 2] * wz
    jw1 = Js[1, 0] * wx + Js[1, 1] * wy + Js[1, 2] * wz
    jw2 = Js[2, 0] * wx + Js[2, 1] * wy + Js[2, 2] * wz
    for a in range(3):
        J0, J1, J2 = Js[a, 0], Js[a, 1], Js[a, 2]
        sig_out[a] = J0 * s0 + J1 * s1 + J2 * s2
        jwe_out[a] = J0 * ex + J1 * ey + J2 * ez
        f_out[a] = J0 * v0 + J1 * v1 + J2 * v2
        x_out[a] = J0 * c0 + J1 * c1 + J2 * c2
    # − ω × (J*ω)
    f_out[0] -= wy * jw2 - wz * jw1
    f_out[1] -= wz * jw0 - wx * jw2
    f_out[2] -= wx * jw1 - wy * jw0
    for a in range(3):
        x_out[a] += f_out[a]


@njit(cache=True, error_model="numpy")
def _terms_rows(obs, Js, k1, k2, r, g, sig, f, x, jwe):
    B, N = obs.shape[0], obs.shape[1]
    for e in range(B):
        for i in range(N):
            _agent_terms(obs[e, i], Js[e, i], k1, k2, r, g, sig[e, i], f[e, i], x[e, i], jwe[e, i])


def sliding_terms(obs: NDArray, nominal_inertia: NDArray, k1: float = 1.0, k2: float = 0.3,
                  r: float = 0.6, g: float = 0.01) -> dict[str, NDArray[np.float64]]:
    """σ = J*s*, f, x and J*ω̃ (all ``(B, N, 3)``) from observations ``(B, N, 21)``.

    ``nominal_inertia`` is ``(N, 3, 3)`` or ``(B, N, 3, 3)`` kg·m². Units: σ, J*ω̃ in
    N·m·s; f, x in N·m. With the true lumped disturbance ΔM (docs/spec.md §B.5),
    ``J*ṡ* = x + u + ΔM`` and ``J*ω̃̇ = f + u + ΔM`` (eq. (11), erratum E18/19).
    """
    obs = np.ascontiguousarray(obs, dtype=np.float64)
    B, N = obs.shape[:2]
    Js = np.ascontiguousarray(np.broadcast_to(nominal_inertia, (B, N, 3, 3)), dtype=np.float64)
    out = {k: np.empty((B, N, 3)) for k in ("sigma", "f", "x", "Jwe")}
    _terms_rows(obs, Js, float(k1), float(k2), float(r), float(g),
                out["sigma"], out["f"], out["x"], out["Jwe"])
    return out


# --------------------------------------------------------------------------------------
# Observers (docs/spec.md §B.6)
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True, error_model="numpy")
def _observer_init(kind, jwe, n1, p1, p2):
    """Initial observer state from J*ω̃(0): O1/O2 φ = −n₁J*ω̃, ξ = 0; O3 z = J*ω̃, ξ = 0.

    Both give ΔM̂(0) = 0.
    """
    for a in range(3):
        if kind == 3:
            p1[a] = jwe[a]
        else:
            p1[a] = -n1 * jwe[a]
        p2[a] = 0.0


@njit(inline="always", cache=True, error_model="numpy")
def _observer_output(kind, jwe, og, p1, p2, out):
    """ΔM̂(t_k) from the state before its update. ``og = [n1, n2, n3, nm, l1, l2, l3]``."""
    if kind == 0:
        for a in range(3):
            out[a] = 0.0
    elif kind == 3:
        for a in range(3):
            c = jwe[a] - p1[a]  # ς = J*ω̃ − z
            out[a] = og[4] * _sig(c, 0.5) + og[6] * c + p2[a]
    else:
        for a in range(3):
            out[a] = p1[a] + og[0] * jwe[a] + p2[a]


@njit(inline="always", cache=True, error_model="numpy")
def _observer_update(kind, jwe, f, ua, dmh, og, dt, p1, p2):
    """Forward-Euler step of the observer with the applied torque ``ua`` (N·m)."""
    if kind == 0:
        return
    if kind == 3:
        for a in range(3):
            c = jwe[a] - p1[a]
            p1[a] += dt * (f[a] + ua[a] + dmh[a])
            p2[a] += dt * og[5] * _sgn(c)
        return
    n1 = og[0]
    for a in range(3):
        # ς = φ/n₁ + J*ω̃ (dς/dt = ΔM − ΔM̂), written so that ς(0) is exactly 0 and
        # sgn(ς(0)) = 0 instead of the sign of a rounding error
        c = (p1[a] + n1 * jwe[a]) / n1
        p1[a] += dt * (-n1 * (f[a] + ua[a] + dmh[a]))
        if kind == 2:
            p2[a] += dt * (og[1] * _sig(c, og[3]) + og[2] * _sgn(c))


# --------------------------------------------------------------------------------------
# Controller kernels. They live in this file, next to every kernel they inline, because
# numba's on-disk cache is invalidated only by changes to the file defining a function.
# --------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def fntsmc_rows(obs, Js, nptr, nidx, nw, db, Minv, lim, dt, kin, reach, phi, og, law, okind, smode,
                 init, p1, p2, v, U, S, Sig, DMH):
    """One control step of B environments; writes U, S, Σ, ΔM̂ ``(B, N, 3)`` in place.

    obs ``(B,N,21)`` f64; Js ``(B,N,3,3)``; in-neighbours of i in CSR form: ``nidx[e, m]``,
    weights ``nw[e, m]`` for ``nptr[e, i] ≤ m < nptr[e, i+1]`` (O(N + E) per step);
    Minv ``(B,N,N)``; db ``(B,N)``; lim
    ``(B,3)``; kin ``(B,4)`` = k1,k2,r,g; reach ``(B,3,3)`` rows Z, β, α; phi ``(B,)``;
    og ``(B,7)`` = n1,n2,n3,nm,l1,l2,l3; init ``(B,)`` bool (cleared here); p1, p2
    observer states and v (law J memory) ``(B,N,3)``, updated in place.
    """
    B, N = obs.shape[0], obs.shape[1]
    X = np.empty((N, 3))
    F = np.empty((N, 3))
    JWE = np.empty((N, 3))
    Wr = np.empty((N, 3))
    Vn = np.empty((N, 3))
    ua = np.empty(3)
    for e in range(B):
        k1, k2, r, g = kin[e, 0], kin[e, 1], kin[e, 2], kin[e, 3]
        ph = phi[e]
        for i in range(N):
            _agent_terms(obs[e, i], Js[e, i], k1, k2, r, g, Sig[e, i], F[i], X[i], JWE[i])
            if init[e]:
                _observer_init(okind, JWE[i], og[e, 0], p1[e, i], p2[e, i])
                for a in range(3):
                    v[e, i, a] = 0.0
            _observer_output(okind, JWE[i], og[e], p1[e, i], p2[e, i], DMH[e, i])
        init[e] = False
        # S = (L + B) Σ, eq. (10): sᵢ = (dᵢ + bᵢ)σᵢ − Σⱼ a_ij σⱼ
        for i in range(N):
            for a in range(3):
                acc = db[e, i] * Sig[e, i, a]
                for m in range(nptr[e, i], nptr[e, i + 1]):
                    acc -= nw[e, m] * Sig[e, nidx[e, m], a]
                S[e, i, a] = acc
        # reaching law on S (C, J) or on σ (D)
        for i in range(N):
            for a in range(3):
                y = Sig[e, i, a] if law == 1 else S[e, i, a]
                Wr[i, a] = (-reach[e, 0, a] * y - reach[e, 1, a] * _switch(y, ph, smode)
                            - reach[e, 2, a] * _sig(y, r))
        if law == 0:  # (C): (L+B)⁻¹ w, eq. (20)
            for i in range(N):
                for a in range(3):
                    acc = 0.0
                    for j in range(N):
                        acc += Minv[e, i, j] * Wr[j, a]
                    Vn[i, a] = acc
        elif law == 1:  # (D)
            for i in range(N):
                for a in range(3):
                    Vn[i, a] = Wr[i, a]
        else:  # (J): one Jacobi sweep with the neighbours' previous v
            for i in range(N):
                for a in range(3):
                    acc = Wr[i, a]
                    for m in range(nptr[e, i], nptr[e, i + 1]):
                        acc += nw[e, m] * v[e, nidx[e, m], a]
                    Vn[i, a] = acc / db[e, i]
            for i in range(N):
                for a in range(3):
                    v[e, i, a] = Vn[i, a]
        for i in range(N):
            for a in range(3):
                u = -X[i, a] - DMH[e, i, a] + Vn[i, a]
                U[e, i, a] = u
                lo = lim[e, a]
                ua[a] = lo if u > lo else (-lo if u < -lo else u)
            _observer_update(okind, JWE[i], F[i], ua, DMH[e, i], og[e], dt, p1[e, i], p2[e, i])



@njit(cache=True, error_model="numpy")
def pd_rows(obs, Js, lim, dt, kp, kd, og, okind, init, p1, p2, U, DMH):
    """One PD step of B environments; kp, kd ``(B,)``; arrays as in ``fntsmc_rows``."""
    B, N = obs.shape[0], obs.shape[1]
    sig = np.empty(3)
    f = np.empty(3)
    x = np.empty(3)
    jwe = np.empty(3)
    ua = np.empty(3)
    for e in range(B):
        for i in range(N):
            o = obs[e, i]
            _agent_terms(o, Js[e, i], 1.0, 0.0, 0.5, 0.01, sig, f, x, jwe)
            if init[e]:
                _observer_init(okind, jwe, og[e, 0], p1[e, i], p2[e, i])
            _observer_output(okind, jwe, og[e], p1[e, i], p2[e, i], DMH[e, i])
            for a in range(3):
                u = -kp[e] * o[_QA + a] - kd[e] * o[_WE + a] - DMH[e, i, a]
                U[e, i, a] = u
                lo = lim[e, a]
                ua[a] = lo if u > lo else (-lo if u < -lo else u)
            _observer_update(okind, jwe, f, ua, DMH[e, i], og[e], dt, p1[e, i], p2[e, i])
        init[e] = False


# --------------------------------------------------------------------------------------
# The distributed leader observer of ``fntsmc-do`` (baselines/distributed.py,
# docs/controller.md §9), one control step over a batch.
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True, error_model="numpy")
def _predict_est(q, w, a, steps, dt, qo, wo):
    """Propagate an estimate ``steps`` control steps ahead with constant acceleration:
    ``q ⊙ exp((ω + ½ a h) h)``, ``ω + a h``, ``h = steps·dt`` (exact for the rate part)."""
    h = steps * dt
    r0 = (w[0] + 0.5 * a[0] * h) * h
    r1 = (w[1] + 0.5 * a[1] * h) * h
    r2 = (w[2] + 0.5 * a[2] * h) * h
    th = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    # exp of a rotation vector, sin(θ/2)/θ with its limit ½ at θ = 0
    k = np.sin(0.5 * th) / th if th > 1e-12 else 0.5
    qo[0], qo[1], qo[2], qo[3] = hamilton(q[0], q[1], q[2], q[3], k * r0, k * r1, k * r2,
                                          np.cos(0.5 * th))
    for c in range(3):
        wo[c] = w[c] + a[c] * h


@njit(inline="always", cache=True, error_model="numpy")
def _aligned_sign(q, ref):
    """−1 where ``q`` lies in the other hemisphere from ``ref``, else 1."""
    d = q[0] * ref[0] + q[1] * ref[1] + q[2] * ref[2] + q[3] * ref[3]
    return -1.0 if d < 0.0 else 1.0


@njit(inline="always", cache=True, error_model="numpy")
def _unit(q):
    """``q / ‖q‖`` in place."""
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for c in range(4):
        q[c] = q[c] / n


@njit(cache=True, error_model="numpy")
def leader_observer_rows(obs, init, pinned, dt, M, K, est, v):
    """One step of the distributed leader observer for B environments of N followers.

    obs ``(B, N, D)`` with the communication block; init ``(B,)`` bool (first step of
    an episode, cleared here); pinned ``(B,)`` bool (leader access); M message floats,
    K neighbour slots. The estimate ``est (B, N, 10)`` = ``[q̂, ω̂, â]`` (leader frame),
    also the message sent, is updated in place; writes the virtual observation rows
    ``v (B, N, OBS_DIM)`` (the row the env would give with the estimate as the leader).
    Steps 1–3 of baselines/distributed.py.
    """
    B, N = obs.shape[0], obs.shape[1]
    ql = np.empty(4)
    wl = np.empty(3)
    qp = np.empty(4)
    wp = np.empty(3)
    qj = np.empty(4)
    wj = np.empty(3)
    aq = np.empty(4)
    aw = np.empty(3)
    aa = np.empty(3)
    qe = np.empty(4)
    r = np.empty(3)
    for e in range(B):
        for i in range(N):
            o = obs[e, i]
            qi, wi, ai = est[e, i, 0:4], est[e, i, 4:7], est[e, i, 7:10]
            lmask = o[_LEAD] > 0.5
            lp = o[_LEAD + 2:_LEAD + 12]
            # the leader packet predicted over its age
            _predict_est(lp[0:4], lp[4:7], lp[7:10], o[_LEAD + 1], dt, ql, wl)
            # step 1: predict one step (on the first step: start from the packet or Qᵢ)
            if init[e]:
                for c in range(4):
                    qi[c] = ql[c] if lmask else o[_OWN + c]
                for c in range(3):
                    wi[c] = wl[c] if lmask else 0.0
                    ai[c] = lp[7 + c] if lmask else 0.0
            else:
                _predict_est(qi, wi, ai, 1.0, dt, qp, wp)
                for c in range(4):
                    qi[c] = qp[c]
                for c in range(3):
                    wi[c] = wp[c]
            _unit(qi)
            # step 3: consensus over the packets held (weights in force, from obs)
            wsum = o[_PIN] if lmask else 0.0
            sg = _aligned_sign(ql, qi)
            for c in range(4):
                aq[c] = wsum * (ql[c] * sg)
            for c in range(3):
                aw[c] = wsum * wl[c]
                aa[c] = wsum * lp[7 + c]
            if M >= 10:
                for s in range(K):
                    base = _SLOT + s * (9 + M)
                    msg = o[base + 9:base + 19]
                    nm = np.sqrt(msg[0] * msg[0] + msg[1] * msg[1] + msg[2] * msg[2]
                                 + msg[3] * msg[3])
                    # a held packet whose message is not an estimate yet (the step-0
                    # packet carries a zero message) does not count
                    mk = (o[base] > 0.5) and (nm > 0.5)
                    wt = o[base + 1] if mk else 0.0
                    _predict_est(msg[0:4], msg[4:7], msg[7:10], o[base + 2] + 1.0, dt, qj, wj)
                    if not mk:
                        for c in range(4):
                            qj[c] = qi[c]
                    _unit(qj)
                    sg = _aligned_sign(qj, qi)
                    for c in range(4):
                        aq[c] += wt * (qj[c] * sg)
                    for c in range(3):
                        aw[c] += wt * wj[c]
                        aa[c] += wt * msg[7 + c]
                    wsum = wsum + wt
            if wsum > 0.0:
                for c in range(4):
                    qi[c] = aq[c] / wsum
                _unit(qi)
                for c in range(3):
                    wi[c] = aw[c] / wsum
                    ai[c] = aa[c] / wsum
            # with the leader broadcast, a held packet is the best estimate there is
            if (not pinned[e]) and lmask:
                sg = _aligned_sign(ql, qi)
                for c in range(4):
                    qi[c] = ql[c] * sg
                for c in range(3):
                    wi[c] = wl[c]
                    ai[c] = lp[7 + c]
            # the observation row with the estimate as the leader (task.features_rows)
            vi = v[e, i]
            for c in range(OBS_DIM):
                vi[c] = o[c]
            qe[0], qe[1], qe[2], qe[3] = hamilton(-qi[0], -qi[1], -qi[2], qi[3], o[_OWN],
                                                  o[_OWN + 1], o[_OWN + 2], o[_OWN + 3])
            for c in range(4):
                vi[_QA + c] = qe[c]
            qrot(qe, wi, r)
            for c in range(3):
                vi[_WD + c] = r[c]
                vi[_WE + c] = o[_OWN + 4 + c] - r[c]
            qrot(qe, ai, r)
            for c in range(3):
                vi[_AD + c] = r[c]
        init[e] = False
