"""The task: what each follower observes, the named reward terms, termination.

Observation of follower *i* (float32, 21 entries). Everything is what follower *i* may know
in the paper's information structure (SPEC A2: the leader state is broadcast; neighbours
transmit their own attitude and rate):

=======  ===================================================  ============  =========
index    meaning                                              frame         unit
=======  ===================================================  ============  =========
0–3      ``Q̃_i = Q_d* ⊙ Q_i``, attitude error, scalar-last     body / leader  –
4–6      ``ω̃_i = ω_i − R(Q̃_i) ω_d``, rate error                body           rad/s
7–9      ``R(Q̃_i) ω_d``, leader rate                           body           rad/s
10–12    ``R(Q̃_i) ω̇_d``, leader acceleration                   body           rad/s²
13–15    ``Σ_j a_ij vec(Q_j* ⊙ Q_i)`` (q0 ≥ 0), neighbour        body           –
         attitude disagreement
16–18    ``Σ_j a_ij (ω_i − R(Q_j* ⊙ Q_i) ω_j)``, neighbour rate  body           rad/s
         disagreement
19       ``b_i``, leader pinning weight                        –              –
20       ``Σ_j a_ij``, in-degree                               –              –
=======  ===================================================  ============  =========

Reward terms (costs ≥ 0) of follower *i*, weighted by :class:`RewardWeights` and combined
as ``r_i = −control_dt · Σ_k w_k c_k`` so that returns do not depend on the control rate:
``attitude = θ_i²``, ``rate = ‖ω̃_i‖²``, ``effort = ‖u_i / u_max‖²``,
``disagreement = Σ_j a_ij θ_ij²``. On divergence each follower is also charged
``w_divergence · π² · (horizon − t)``, the attitude cost of a 180° error for the rest of the
episode, so that ending an episode early never pays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from uav_attitude_env.quaternion import _qangle, _qconjmul, _qrot

__all__ = ["OBS_DIM", "OBS_SLICES", "REWARD_TERMS", "features"]


OBS_DIM = 21
#: Named slices of the per-follower observation vector.
OBS_SLICES: dict[str, slice] = {
    "attitude_error": slice(0, 4),
    "rate_error": slice(4, 7),
    "leader_rate": slice(7, 10),
    "leader_acceleration": slice(10, 13),
    "neighbour_attitude": slice(13, 16),
    "neighbour_rate": slice(16, 19),
    "pinning": slice(19, 20),
    "in_degree": slice(20, 21),
}
REWARD_TERMS = ("attitude", "rate", "effort", "disagreement", "divergence")


@njit(cache=True)
def _features_rows(Q, W, Qd, wd, wdd, A, b, obs, cost):
    """Observations ``(B, N, 21)`` and costs ``(B, N, 3)`` = (attitude, rate, disagreement).

    Q ``(B,N,4)``, W ``(B,N,3)`` body rates, Qd ``(B,4)``, wd/wdd ``(B,3)`` leader frame,
    A ``(B,N,N)``, b ``(B,N)``.
    """
    B, N = Q.shape[0], Q.shape[1]
    qe = np.empty(4)
    qij = np.empty(4)
    v = np.empty(3)
    for e in range(B):
        for i in range(N):
            o = obs[e, i]
            _qconjmul(Qd[e], Q[e, i], qe)  # eq. (4) corrected (erratum 9)
            for k in range(4):
                o[k] = qe[k]
            _qrot(qe, wd[e], v)
            for k in range(3):
                o[7 + k] = v[k]
                o[4 + k] = W[e, i, k] - v[k]
            _qrot(qe, wdd[e], v)
            for k in range(3):
                o[10 + k] = v[k]
            th = _qangle(qe)
            cost[e, i, 0] = th * th
            cost[e, i, 1] = o[4] * o[4] + o[5] * o[5] + o[6] * o[6]
            for k in range(13, 19):
                o[k] = 0.0
            deg = 0.0
            dis = 0.0
            for j in range(N):
                a = A[e, i, j]
                if a == 0.0:
                    continue
                deg += a
                _qconjmul(Q[e, j], Q[e, i], qij)
                sgn = 1.0 if qij[3] >= 0.0 else -1.0
                _qrot(qij, W[e, j], v)
                for k in range(3):
                    o[13 + k] += a * sgn * qij[k]
                    o[16 + k] += a * (W[e, i, k] - v[k])
                thij = _qangle(qij)
                dis += a * thij * thij
            o[19] = b[e, i]
            o[20] = deg
            cost[e, i, 2] = dis


def features(Q, W, Qd, wd, wdd, A, b):
    """Observation ``(B, N, 21)`` float64 and costs ``(B, N, 3)`` for batched state arrays."""
    B, N = Q.shape[:2]
    obs = np.empty((B, N, OBS_DIM))
    cost = np.empty((B, N, 3))
    _features_rows(Q, W, Qd, wd, wdd, A, b, obs, cost)
    return obs, cost


# Action processing shared by the single and the batched env.


@njit(cache=True)
def _first_nonfinite(x):
    """Flat index of the first NaN/inf entry of ``x``, or -1."""
    flat = x.reshape(-1)
    for k in range(flat.shape[0]):
        if not np.isfinite(flat[k]):
            return k
    return -1


@njit(cache=True)
def _scale_clip_rows(raw, lim, normalized, torque, saturated):
    """torque = clip(raw·lim or raw, ±lim) per row; saturated[m]: an axis was clipped.

    ``raw``/``torque`` ``(M, 3)``, ``lim`` ``(M, 3)`` N·m (the env's per-axis limit).
    """
    for m in range(raw.shape[0]):
        sat = False
        for a in range(3):
            lo = lim[m, a]
            v = raw[m, a] * lo if normalized else raw[m, a]
            if v > lo:
                sat = sat or v > lo * (1 + 1e-9)
                v = lo
            elif v < -lo:
                sat = sat or v < -lo * (1 + 1e-9)
                v = -lo
            torque[m, a] = v
        saturated[m] = sat


@njit(cache=True)
def _shell_rows(obs, cost, cw, torque, lim, Q, W, k, we, wdiv, dt, max_rate, num_steps, hi,
                obs32, reward, effort, err_deg, team, terminated, truncated, divergence):
    """Rewards, effort, error angle, team reward, end flags and float32 observations.

    The one implementation of the task's step outputs, for the single and the batched env.
    Shapes: obs ``(B,N,21)``, cost ``(B,N,3)``, cw = cost @ w ``(B,N)``, torque ``(B,N,3)``,
    lim ``(B,3)``, Q ``(B,N,4)``, W ``(B,N,3)``, k ``(B,)``, hi ``(21,)`` float32.

    Termination: a non-finite state or any |ω| component above ``max_rate``. A diverged
    episode is charged ``divergence = π²·(horizon − t)`` (rad²·s), the attitude cost of a
    180° error for the rest of the horizon, times ``wdiv``; without it, ending an episode
    early would pay under per-step costs.
    """
    B, N = obs.shape[0], obs.shape[1]
    deg = 180.0 / np.pi
    for e in range(B):
        ok = True
        for i in range(N):
            for a in range(3):
                # NaN fails "<=", so this also catches non-finite rates
                if not (abs(W[e, i, a]) <= max_rate):
                    ok = False
            for a in range(4):
                if not np.isfinite(Q[e, i, a]):
                    ok = False
        terminated[e] = not ok
        truncated[e] = ok and k[e] >= num_steps
        divergence[e] = 0.0 if ok else np.pi * np.pi * max(num_steps - k[e], 0) * dt
        s = 0.0
        for i in range(N):
            t0 = torque[e, i, 0] / lim[e, 0]
            t1 = torque[e, i, 1] / lim[e, 1]
            t2 = torque[e, i, 2] / lim[e, 2]
            ef = t0 * t0 + t1 * t1 + t2 * t2
            effort[e, i] = ef
            r = (cw[e, i] + we * ef) * -dt
            if not ok:
                r -= wdiv * divergence[e]
            reward[e, i] = r
            s += r
            err_deg[e, i] = np.sqrt(cost[e, i, 0]) * deg
            for j in range(obs.shape[2]):
                v = np.float32(obs[e, i, j])
                h = hi[j]
                if v > h:
                    v = h
                elif v < -h:
                    v = -h
                obs32[e, i, j] = v
        team[e] = s
