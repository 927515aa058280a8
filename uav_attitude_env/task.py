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
``disagreement = Σ_j a_ij θ_ij²``.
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
REWARD_TERMS = ("attitude", "rate", "effort", "disagreement")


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
