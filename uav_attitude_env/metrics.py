"""Per-episode metrics computed from a :class:`~uav_attitude_env.rollout.Trajectory`.

Every metric is a pure function on arrays, so it can be checked against closed forms on
synthetic signals; :func:`episode_metrics` applies them all to one trajectory.

Notation (shapes as in :class:`~uav_attitude_env.rollout.Trajectory`): ``T`` control
steps of length ``Δt`` (s), ``N`` followers; ``t_k = k Δt``; ``θ_i(t_k)`` the attitude
error angle of follower ``i`` to the leader (deg, in [0, 180], ``T+1`` samples);
``‖q̃_i‖ = sin(θ_i / 2)`` the norm of the vector part of the error quaternion
``Q̃_i = Q_d* ⊙ Q_i``; ``u_i(t_k)`` the applied torque (N·m, zero-order hold over
``[t_k, t_{k+1})``, ``T`` samples).

**Final window.** Metrics that describe the steady state use the last
``w_eff = min(w, D / 2)`` seconds of the episode, ``D = t_T`` its duration, so that short
episodes (the quadrotor scale, tests) still have a meaningful window.

**Divergence.** If the episode terminated early (a rate exceeded the divergence limit)
the error is charged as 180° (the maximal angle) from the termination time to the
scenario horizon ``H`` in :func:`iae` / :func:`itae`, and the episode is unsuccessful.
Non-finite angles are also counted as 180°.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_PARAMS",
    "window_samples",
    "final_window",
    "settling_time",
    "iae",
    "itae",
    "steady_state_error",
    "peak_torque",
    "control_energy",
    "chatter_index",
    "moving_average",
    "total_variation",
    "saturation_fraction",
    "torque_variation",
    "smoothness",
    "state_cost",
    "effort_cost",
    "relative_angle_deg",
    "consensus_error",
    "observer_error",
    "success",
    "episode_metrics",
    "METRIC_INFO",
    "METRIC_CAP",
    "FRACTION_METRICS",
]

#: Default metric parameters (the suite records the values it uses in its hash).
DEFAULT_PARAMS: dict[str, float] = {
    "settling_threshold_q": 0.01,  # on ‖q̃‖ (docs/spec.md (c) "ts")
    "settling_threshold_deg": 1.0,  # on θ, deg
    "steady_state_window": 10.0,  # s (docs/spec.md (c) "ss": 20-30 s of a 30 s run)
    "chatter_window": 10.0,  # s (docs/spec.md (c) "HF": 20-30 s)
    "chatter_average": 0.1,  # s, moving-average length
    "observer_after": 2.0,  # s (docs/spec.md (c) "obs": t > 2 s)
    "success_window": 5.0,  # s
    "success_tolerance_deg": 1.0,  # deg
}

#: Non-finite metric values (an estimate that blew up) are stored as ±METRIC_CAP.
METRIC_CAP = 1e12

#: name -> (unit, better) for every scalar returned by :func:`episode_metrics`;
#: ``better`` is "lower" or "higher".
METRIC_INFO: dict[str, tuple[str, str]] = {
    "success": ("fraction", "higher"),
    "diverged": ("fraction", "lower"),
    "settled": ("fraction", "higher"),
    "settling_time": ("s", "lower"),
    "settling_time_deg": ("s", "lower"),
    "iae": ("deg·s", "lower"),
    "itae": ("deg·s²", "lower"),
    "steady_state_error_deg": ("deg", "lower"),
    "steady_state_error_q": ("‖q̃‖", "lower"),
    "final_error_deg": ("deg", "lower"),
    "peak_torque": ("N·m", "lower"),
    "control_energy": ("N²·m²·s", "lower"),
    "chatter": ("N·m", "lower"),
    "saturation_fraction": ("fraction", "lower"),
    "consensus_error_deg": ("deg", "lower"),
    "observer_error": ("N·m", "lower"),
    "episode_return": ("-", "higher"),
    "torque_variation": ("N·m", "lower"),
    "smoothness": ("Hz", "lower"),
    "state_cost": ("rad²·s", "lower"),
    "effort_cost": ("s", "lower"),
}

#: metrics that are fractions of episodes or samples (their values must lie in [0, 1])
FRACTION_METRICS = tuple(k for k, (unit, _) in METRIC_INFO.items() if unit == "fraction")


def _clean_angle(theta: ArrayLike) -> NDArray[np.float64]:
    th = np.asarray(theta, dtype=np.float64)
    return np.where(np.isfinite(th), th, 180.0)


def final_window(t: ArrayLike, window: float) -> NDArray[np.bool_]:
    """Mask of the samples ``t_k ≥ t_end − min(window, D/2)``, ``D = t_end − t_0``.

    Args:
        t: ``(K,)`` sample times, s, increasing.
        window: requested window length, s.

    Returns:
        ``(K,)`` boolean mask.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    w = min(float(window), 0.5 * (t[-1] - t[0]))
    # tolerance so that a window boundary that falls on a sample includes it
    return t >= t[-1] - w - 1e-9 * max(1.0, abs(t[-1]))


def settling_time(t: ArrayLike, err: ArrayLike, threshold: ArrayLike,
                  censor: bool = True) -> float:
    """Settling time of all followers, s: the last time any error exceeds its threshold.

    ``t_s = max_i sup{t : e_i(t) > threshold_i}``, with ``e_i`` linearly interpolated
    between samples (so ``t_s`` is the last downward crossing of the threshold). It is
    0 if every error is within its threshold throughout. If some error is still above it
    at the episode end, ``t_s`` is censored at ``t_T`` (``censor=True``, what means over
    seeds need) or is ``inf`` ("never", ``censor=False``, the reproduction table).

    Args:
        t: ``(K,)`` times, s.
        err: ``(K, N)`` (or ``(K,)``) non-negative errors, same unit as ``threshold``.
        threshold: the band, one value or one per column ``(N,)``.
        censor: see above.

    Returns:
        Settling time in s.
    """
    t = np.asarray(t, dtype=np.float64)
    e = np.asarray(err, dtype=np.float64)
    if e.ndim == 1:
        e = e[:, None]
    e = np.where(np.isfinite(e), e, np.inf)
    thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (e.shape[1],))
    ts = 0.0
    for i in range(e.shape[1]):
        above = np.flatnonzero(e[:, i] > thr[i])
        if above.size == 0:
            continue
        k = int(above[-1])
        if k == len(t) - 1:
            return float(t[-1]) if censor else float("inf")
        ek, ek1 = e[k, i], e[k + 1, i]
        frac = 1.0 if not np.isfinite(ek) else (ek - thr[i]) / (ek - ek1)
        ts = max(ts, float(t[k] + frac * (t[k + 1] - t[k])))
    return ts


def _diverged_tail(t: NDArray, horizon: float | None, power: int) -> float:
    """``∫_{t_end}^{H} 180·t^power dt`` (deg·s^(power+1)), 0 if no horizon is left."""
    if horizon is None or t[-1] >= horizon:
        return 0.0
    a, b = float(t[-1]), float(horizon)
    return 180.0 * (b ** (power + 1) - a ** (power + 1)) / (power + 1)


def _weighted_error_integral(t: ArrayLike, theta: ArrayLike, horizon: float | None,
                             power: int) -> float:
    """``(1/N) Σ_i ∫ t^power θ_i dt`` (trapezoidal rule) plus the divergence tail.

    Args:
        t: ``(K,)`` times, s.
        theta: ``(K, N)`` error angles, deg.
        horizon: scenario horizon, s (only used when the episode ended early).
        power: 0 for IAE, 1 for ITAE.
    """
    t = np.asarray(t, dtype=np.float64)
    th = _clean_angle(theta).reshape(len(t), -1)
    val = np.trapezoid(th * (t ** power)[:, None], t, axis=0).mean()
    return float(val + _diverged_tail(t, horizon, power))


def iae(t: ArrayLike, theta: ArrayLike, horizon: float | None = None) -> float:
    """Integral of absolute error, mean over followers, deg·s.

    ``IAE = (1/N) Σ_i ∫_0^{t_T} θ_i(t) dt`` (trapezoidal rule on the samples), plus
    ``180·(H − t_T)`` if ``horizon`` ``H`` is given and the episode ended before it
    (divergence). ``t``: ``(K,)`` s; ``theta``: ``(K, N)`` deg.
    """
    return _weighted_error_integral(t, theta, horizon, 0)


def itae(t: ArrayLike, theta: ArrayLike, horizon: float | None = None) -> float:
    """Integral of time-weighted absolute error, mean over followers, deg·s².

    ``ITAE = (1/N) Σ_i ∫_0^{t_T} t·θ_i(t) dt`` (trapezoidal rule), plus
    ``180·(H² − t_T²)/2`` if the episode ended before the horizon ``H``. ``t``: ``(K,)`` s;
    ``theta``: ``(K, N)`` deg.
    """
    return _weighted_error_integral(t, theta, horizon, 1)


def steady_state_error(t: ArrayLike, err: ArrayLike, window: float = 10.0) -> float:
    """Steady-state error: ``max_i max_{t ∈ final window} e_i(t)``, unit of ``err``.

    docs/spec.md (c) "ss" is this with ``e = ‖q̃‖`` over 20–30 s of a 30 s episode.

    Args:
        t: ``(K,)`` times, s.
        err: ``(K, N)`` errors (deg for θ, dimensionless for ‖q̃‖).
        window: final-window length, s (see module docstring).
    """
    e = np.asarray(err, dtype=np.float64).reshape(len(np.asarray(t)), -1)
    e = np.where(np.isfinite(e), e, np.inf)
    return float(np.max(e[final_window(t, window)]))


def peak_torque(torque: ArrayLike, norm: bool = False) -> float:
    """Peak torque, N·m: ``max_{k,i,axis} |u_{i,axis}(t_k)|`` (per axis, like the
    per-axis torque limit and the reproduction's "peak|u|"); ``norm=True`` uses ``‖u_i‖``.

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m.
    """
    u = np.asarray(torque, dtype=np.float64)
    if u.size == 0:
        return 0.0
    return float(np.max(np.linalg.norm(u, axis=-1) if norm else np.abs(u)))


def control_energy(torque: ArrayLike, dt: float) -> float:
    """Control energy, mean over followers, N²·m²·s.

    ``E = (1/N) Σ_i ∫ ‖u_i‖² dt = (1/N) Σ_i Σ_k ‖u_i(t_k)‖² Δt`` (exact for the
    zero-order-hold torque).

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m.
        dt: control period Δt, s.
    """
    u = np.asarray(torque, dtype=np.float64)
    if u.size == 0:
        return 0.0
    return float(np.sum(u**2) * dt / u.shape[1])


def window_samples(average: float, dt: float) -> int:
    """``m = round(average / Δt)`` samples, rounded up to an odd number (a centred average)."""
    m = max(1, int(round(average / dt)))
    return m + 1 if m % 2 == 0 else m


def moving_average(x: ArrayLike, m: int) -> tuple[NDArray[np.float64], slice]:
    """Centred moving average over axis 0 with an odd window of ``m`` samples.

    Returns ``(x̄, valid)``: ``x̄`` has ``K − m + 1`` rows, ``x̄[j]`` the mean of
    ``x[j : j+m]``, centred on sample ``j + m//2``; ``valid`` is the slice of ``x`` those
    centres cover (samples whose average would leave the signal are excluded).
    """
    x = np.asarray(x, dtype=np.float64)
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    h = m // 2
    avg = (c[m:] - c[:-m]) / m
    return avg, slice(h, h + avg.shape[0])


def chatter_index(torque: ArrayLike, dt: float, window: float = 10.0,
                  average: float = 0.1) -> float:
    """High-frequency torque chatter, N·m (the reproduction's "HF").

    RMS over time samples in the final window, followers and axes of ``u − ū``, where
    ``ū`` is the centred moving average of ``u`` over ``m`` samples, ``m = round(average
    / Δt)`` rounded up to an odd number (0.1 s by default)::

        HF = sqrt( mean_{k ∈ W, i, axis} (u_{i,axis}(t_k) − ū_{i,axis}(t_k))² )

    Samples whose centred average would leave the episode are excluded. A constant or
    linear torque has HF = 0; a sinusoid of amplitude A whose period is exactly ``m Δt``
    has HF = A/√2.

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m, at ``t_k = k Δt``.
        dt: control period Δt, s.
        window: final-window length, s.
        average: moving-average length, s.
    """
    u = np.asarray(torque, dtype=np.float64)
    T = u.shape[0]
    m = window_samples(average, dt)
    if T < m:
        return 0.0
    ma, valid = moving_average(u, m)
    mask = final_window(np.arange(T) * dt, window)[valid]
    if not np.any(mask):
        return 0.0
    d = (u[valid] - ma)[mask]
    return float(np.sqrt(np.mean(d**2)))


def total_variation(torque: ArrayLike, dt: float, window: float = 10.0) -> float:
    """Torque total variation in the final window, N·m/s per channel (the reproduction's
    "TV"): ``Σ_k |u(t_{k+1}) − u(t_k)|`` over the window's samples, divided by the window
    duration and by the number of channels ``N·3``.

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m.
        dt: control period, s.
        window: final-window length, s.
    """
    u = np.asarray(torque, dtype=np.float64)
    T = u.shape[0]
    if T < 2:
        return 0.0
    seg = u[final_window(np.arange(T) * dt, window)].reshape(-1, u[0].size)
    if seg.shape[0] < 2:
        return 0.0
    return float(np.abs(np.diff(seg, axis=0)).sum() / (seg.shape[0] * dt) / seg.shape[1])


def saturation_fraction(saturated: ArrayLike) -> float:
    """Fraction of (step, follower) pairs in which some torque axis was clipped.

    ``(1/(T N)) Σ_k Σ_i 1[|u_cmd,i(t_k)| > u_max on some axis]``, dimensionless.

    Args:
        saturated: ``(T, N)`` booleans from ``infos[agent]["saturated"]``.
    """
    s = np.asarray(saturated, dtype=np.float64)
    return float(s.mean()) if s.size else 0.0


def torque_variation(torque: ArrayLike) -> float:
    """Total variation of the torque over the whole episode, mean over followers, N·m.

    ``TV = (1/N) Σ_i Σ_{k=0}^{T−2} ‖u_i(t_{k+1}) − u_i(t_k)‖`` (Euclidean norm over the
    three axes). A constant torque has TV = 0; a square wave of amplitude A on one axis
    that switches m times has TV = 2·A·m.

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m.
    """
    u = np.asarray(torque, dtype=np.float64)
    if u.shape[0] < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(u, axis=0), axis=-1).sum(axis=0).mean())


def smoothness(torque: ArrayLike, dt: float) -> float:
    """Amplitude-weighted mean frequency of the torque spectrum, Hz (CAPS smoothness).

    Mysore et al. 2021 (CAPS) define ``Sm = (2 / (n f_s)) Σ_i M_i f_i`` on the FFT of an
    action signal. Here it is normalised once, by the total amplitude, so that it reads in
    Hz and does not depend on the torque's size or the episode's length::

        Sm = Σ_{c, j} M_{c,j} f_j / Σ_{c, j} M_{c,j}

    with ``M_{c,j} = |rfft(u_c)_j|`` the one-sided amplitude spectrum of channel ``c``
    (follower × axis, the whole episode, zero-order-hold samples at ``f_s = 1/Δt``) and
    ``f_j = j / (T Δt)``, ``j = 0 … ⌊T/2⌋``. The DC bin counts with ``f_0 = 0``, so a
    constant torque gives 0, a pure sinusoid of frequency f (whole periods) gives f, and
    ``Sm ≤ f_s / 2``. Lower is smoother; all-zero torque gives 0.

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m.
        dt: control period Δt, s.
    """
    u = np.asarray(torque, dtype=np.float64)
    T = u.shape[0]
    if T < 2:
        return 0.0
    M = np.abs(np.fft.rfft(u.reshape(T, -1), axis=0))
    total = M.sum()
    if not np.isfinite(total) or total <= 0.0:
        return 0.0
    f = np.fft.rfftfreq(T, d=dt)
    return float((M * f[:, None]).sum() / total)


def state_cost(t: ArrayLike, theta: ArrayLike, horizon: float | None = None) -> float:
    """State part of the LQR-style cost, mean over followers, rad²·s.

    ``J_θ = (1/N) Σ_i ∫_0^{t_T} θ_i(t)² dt`` with θ in **radians** (trapezoidal rule),
    plus ``π²·(H − t_T)`` if the episode diverged before the horizon ``H`` (the error is
    charged as 180°, as in :func:`itae`). The cost itself,
    ``J = J_θ + ρ·J_u``, is formed by :mod:`uav_attitude_env.evaluation.scoring`.

    Args:
        t: ``(K,)`` times, s.
        theta: ``(K, N)`` error angles, deg.
        horizon: scenario horizon, s (only used when the episode ended early).
    """
    t = np.asarray(t, dtype=np.float64)
    th = np.deg2rad(_clean_angle(theta).reshape(len(t), -1))
    val = float(np.trapezoid(th**2, t, axis=0).mean()) if len(t) > 1 else 0.0
    if horizon is not None and len(t) and t[-1] < horizon:
        val += np.pi**2 * (float(horizon) - float(t[-1]))
    return float(val)


def effort_cost(torque: ArrayLike, dt: float, torque_limit: ArrayLike) -> float:
    """Effort part of the LQR-style cost, mean over followers, s.

    ``J_u = (1/N) Σ_i Σ_k ‖u_i(t_k) ⊘ u_max‖² Δt`` (exact for the zero-order-hold torque;
    ``⊘`` divides each axis by its limit), so holding the full limit on one axis for 1 s
    costs 1 and on all three axes 3.

    Args:
        torque: ``(T, N, 3)`` applied torques, N·m.
        dt: control period Δt, s.
        torque_limit: ``(3,)`` per-axis limit u_max, N·m.
    """
    u = np.asarray(torque, dtype=np.float64)
    if u.size == 0:
        return 0.0
    v = u / np.asarray(torque_limit, dtype=np.float64)
    return float(np.sum(v**2) * dt / u.shape[1])


def relative_angle_deg(q_a: ArrayLike, q_b: ArrayLike) -> NDArray[np.float64]:
    """Angle of the rotation between unit quaternions, deg in [0, 180].

    ``θ_ab = 4·atan2(‖q_a − s q_b‖, ‖q_a + s q_b‖)`` with ``s = sign(q_a·q_b)``: twice
    the angle between the (hemisphere-aligned) 4-vectors; well conditioned near 0.

    Args:
        q_a, q_b: ``(..., 4)`` unit quaternions (scalar-last; the order does not matter).
    """
    a = np.asarray(q_a, dtype=np.float64)
    b = np.asarray(q_b, dtype=np.float64)
    s = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    bb = s * b
    return _angle_from_norms(np.linalg.norm(a - bb, axis=-1), np.linalg.norm(a + bb, axis=-1))


def _angle_from_norms(minus: NDArray, plus: NDArray) -> NDArray[np.float64]:
    """``4·atan2(‖q_a − s q_b‖, ‖q_a + s q_b‖)`` in deg (:func:`relative_angle_deg`)."""
    return np.rad2deg(4.0 * np.arctan2(minus, plus))


@njit(cache=True, error_model="numpy")
def _pair_norms(Q, ii, jj, minus, plus):
    """``‖q_i − s q_j‖``, ``‖q_i + s q_j‖`` (``s = sign(q_i·q_j)``) of pairs ``(ii[p], jj[p])``
    of ``Q (K, N, 4)`` into ``(P, K)``: :func:`relative_angle_deg`'s operations in its order
    (component sums left to right, as numpy reduces them), so the two agree bit for bit."""
    P, K = minus.shape
    for p in range(P):
        for k in range(K):
            a = Q[k, ii[p]]
            b = Q[k, jj[p]]
            d = ((a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]) + a[3] * b[3]
            s = -1.0 if d < 0.0 else 1.0
            x, y = a[0] - s * b[0], a[0] + s * b[0]
            m2, p2 = x * x, y * y
            for c in range(1, 4):
                x, y = a[c] - s * b[c], a[c] + s * b[c]
                m2 += x * x
                p2 += y * y
            minus[p, k] = np.sqrt(m2)
            plus[p, k] = np.sqrt(p2)


def consensus_error(t: ArrayLike, attitude: ArrayLike) -> float:
    """Consensus error, deg: time average of the mean pairwise relative attitude angle.

    ``C = (1/t_T) ∫_0^{t_T} (2/(N(N−1))) Σ_{i<j} θ_ij(t) dt`` (trapezoidal rule), with
    ``θ_ij`` the angle of ``Q_i* ⊙ Q_j`` (:func:`relative_angle_deg`). 0 for N = 1.
    The pairs are formed in one compiled pass (no ``(K, P, 4)`` temporaries), laid out
    pair-major as numpy lays out ``Q[:, i]``, so the mean over pairs sums in the order of
    the plain numpy form (results/ agree bit for bit).

    Args:
        t: ``(K,)`` times, s.
        attitude: ``(K, N, 4)`` true follower attitudes.
    """
    t = np.asarray(t, dtype=np.float64)
    Q = np.ascontiguousarray(attitude, dtype=np.float64)
    n = Q.shape[1]
    if n < 2 or len(t) < 2:
        return 0.0
    i, j = np.triu_indices(n, k=1)
    minus = np.empty((i.size, Q.shape[0]))
    plus = np.empty_like(minus)
    _pair_norms(Q, i, j, minus, plus)
    pair = _clean_angle(_angle_from_norms(minus.T, plus.T)).mean(axis=1)
    return float(np.trapezoid(pair, t) / (t[-1] - t[0]))


def observer_error(t_steps: ArrayLike, true: ArrayLike, estimate: ArrayLike,
                   after: float = 2.0, average: float | None = None) -> float:
    """Disturbance-observer error, N·m (the reproduction's "obs RMS raw" / "avg").

    ``RMS = sqrt( mean_{k: t_k > after, i, axis} (ΔM_i(t_k) − ΔM̂_i(t_k))² )``, ``ΔM``
    the exact lumped disturbance at the start of step k and ``ΔM̂`` the policy's
    estimate used for that step. With ``average`` (s) the error is first passed through
    the centred moving average of :func:`chatter_index` (the low-frequency part).

    Args:
        t_steps: ``(T,)`` step start times, s.
        true: ``(T, N, 3)`` exact lumped disturbance, N·m.
        estimate: ``(T, N, 3)`` estimate, N·m.
        after: transient excluded, s.
        average: moving-average length, s, or None for the raw error.
    """
    t = np.asarray(t_steps, dtype=np.float64)
    d = np.asarray(true, dtype=np.float64) - np.asarray(estimate, dtype=np.float64)
    if average is not None and len(t) > 1:
        m = window_samples(average, float(t[1] - t[0]))
        if len(t) >= m:
            d, valid = moving_average(d, m)
            t = t[valid]
    m = t > after
    if not np.any(m):
        m = np.ones_like(t, dtype=bool)
    return float(np.sqrt(np.mean(d[m] ** 2)))


def success(t: ArrayLike, theta: ArrayLike, diverged: bool, window: float = 5.0,
            tolerance_deg: float = 1.0) -> float:
    """1.0 if the episode did not diverge and ``θ_i(t) ≤ tolerance`` for every follower
    and every sample in the final window (the last 5 s by default), else 0.0.

    Args:
        t: ``(K,)`` times, s.
        theta: ``(K, N)`` error angles, deg.
        diverged: the episode terminated early or its state became non-finite.
        window: final-window length, s.
        tolerance_deg: band, deg.
    """
    if diverged:
        return 0.0
    th = np.asarray(theta, dtype=np.float64).reshape(len(np.asarray(t)), -1)
    if not np.all(np.isfinite(th)):
        return 0.0
    return float(np.all(th[final_window(t, window)] <= tolerance_deg))


def episode_metrics(traj: Any, params: dict[str, float] | None = None) -> dict[str, float]:
    """All metrics of one episode (see :data:`METRIC_INFO` for names and units).

    Args:
        traj: a :class:`~uav_attitude_env.rollout.Trajectory`.
        params: overrides of :data:`DEFAULT_PARAMS`.

    Returns:
        ``{name: float}``; ``observer_error`` only if the policy recorded
        ``internals["dM_hat"]``.
    """
    p = dict(DEFAULT_PARAMS)
    if params:
        unknown = sorted(set(params) - set(DEFAULT_PARAMS))
        if unknown:
            raise ValueError(f"metric params: unknown key(s) {unknown}; valid are {sorted(DEFAULT_PARAMS)}")
        p.update(params)
    t = np.asarray(traj.t, dtype=np.float64)
    theta = _clean_angle(traj.attitude_error_deg)
    qn = np.sin(np.deg2rad(theta) / 2.0)
    diverged = bool(traj.terminated) or not (
        np.all(np.isfinite(traj.attitude)) and np.all(np.isfinite(traj.angular_velocity)))
    horizon = float(traj.scenario.horizon) if diverged else None
    dt = float(traj.scenario.control_dt)
    out: dict[str, float] = {
        "success": success(t, theta, diverged, p["success_window"], p["success_tolerance_deg"]),
        "diverged": float(diverged),
        "settled": float(not diverged and qn[-1].max() <= p["settling_threshold_q"]),
        "settling_time": settling_time(t, qn, p["settling_threshold_q"]),
        "settling_time_deg": settling_time(t, theta, p["settling_threshold_deg"]),
        "iae": iae(t, theta, horizon),
        "itae": itae(t, theta, horizon),
        "steady_state_error_deg": steady_state_error(t, theta, p["steady_state_window"]),
        "steady_state_error_q": steady_state_error(t, qn, p["steady_state_window"]),
        "final_error_deg": float(theta[-1].max()),
        "peak_torque": peak_torque(traj.torque),
        "control_energy": control_energy(traj.torque, dt),
        "chatter": chatter_index(traj.torque, dt, p["chatter_window"], p["chatter_average"]),
        "saturation_fraction": saturation_fraction(traj.saturated),
        "torque_variation": torque_variation(traj.torque),
        "smoothness": smoothness(traj.torque, dt),
        "state_cost": state_cost(t, theta, horizon),
        "effort_cost": effort_cost(traj.torque, dt, traj.scenario.torque_limit),
        "consensus_error_deg": consensus_error(t, traj.attitude),
        "episode_return": float(np.sum(traj.rewards) / max(1, traj.rewards.shape[1])),
    }
    if diverged:
        out["settling_time"] = out["settling_time_deg"] = float(traj.scenario.horizon)
    dm = traj.internals.get("dM_hat") if traj.internals else None
    if dm is not None and np.asarray(dm).shape == np.asarray(traj.lumped_disturbance).shape:
        out["observer_error"] = observer_error(t[:-1], traj.lumped_disturbance, dm,
                                               p["observer_after"])
    for k, v in out.items():
        if not np.isfinite(v):  # e.g. an estimate that blew up: keep the JSON finite
            out[k] = METRIC_CAP if v > 0 else -METRIC_CAP
    return out
