"""The communication stage of the step pipeline (docs/communication.md).

    physics → measurement (sensor delay, noise) → transmission (delay, loss, switching)
            → observation → extensions → outputs

:class:`LinkStage` holds, for B envs of one scenario family, the ring buffers of sent
packets, the packet each receiver holds on each in-link, the Gilbert–Elliott states and
the links in force; its compiled kernels advance them. The env shell
(:mod:`uav_attitude_env.batched`) runs it only for scenarios with limited information
(:attr:`Scenario.limited_information`); otherwise the original fused step runs, bit for bit.

**Packets.** At control step k follower j sends ``(Q̂_j, ω̂_j, m_j)``: its measured
attitude and body rate at t_k and the message part of the action it was given at step
k − 1 (zeros at reset); the leader sends ``(Q_d, ω_d, ω̇_d)`` at t_k. On a link with delay
d the receiver's candidate at step k is the packet sent at ``max(k − d, 0)`` (constant
initial history); it is dropped with the link's loss probability, and the receiver keeps
the last packet it received. At reset every link in force holds the step-0 packet.

**Randomness.** Loss draws come from a counter-based generator (SplitMix64 of the env's
key, the step and the link): the key is drawn from the env's seeded generator at reset, so
draws are reproducible per seed, independent per packet, and the same whether an env runs
alone or in a batch.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from uav_attitude_env.link_buffers import LEADER_PACKET, alloc_stage
from uav_attitude_env.quaternion import hamilton, rotate3
from uav_attitude_env.task import (
    _O_ATT,
    _O_DEG,
    _O_LACC,
    _O_LRATE,
    _O_NATT,
    _O_NRATE,
    _O_PIN,
    _O_RATE,
    OBS_DIM,
    ObsEntry,
    clip32_row,
)

__all__ = ["LinkStage", "comm_entries", "LEADER_PACKET", "SLOT_FIELDS"]

#: per-link slot layout: mask, weight, age, relative attitude (3), relative rate (3),
#: then the neighbour's message (M)
SLOT_FIELDS = 9

# the communication block starts right after the compiled entries (their column offsets,
# _O_ATT … _O_DEG, are task.py's)
_O_OWN = OBS_DIM
_O_LEAD = _O_OWN + 7
_O_SLOT = _O_LEAD + 12


def comm_entries(num_slots: int, message_dim: int, max_age: float) -> tuple[ObsEntry, ...]:
    """The observation entries of the communication block (after the compiled ones)."""
    M = message_dim
    out = [
        ObsEntry("own_attitude", 4, "own measured attitude `Q̂_i` (inertial), scalar-last",
                 "inertial", "–", "unit", written_by="communication"),
        ObsEntry("own_rate", 3, "own measured body rate `ω̂_i`", "body", "rad/s", "rate",
                 written_by="communication"),
        ObsEntry("leader_mask", 1, "1 if a leader packet is held, else 0", "–", "–", "unit",
                 written_by="communication"),
        ObsEntry("leader_age", 1, "steps since the held leader packet was sent", "–",
                 "steps", max_age, written_by="communication"),
        ObsEntry("leader_packet", 10, "held leader packet `[Q_d (4), ω_d (3), ω̇_d (3)]` "
                 "(leader frame; zeros without one)", "leader", "–, rad/s, rad/s²", "rate",
                 written_by="communication"),
    ]
    for s in range(num_slots):
        out.append(ObsEntry(
            f"slot_{s}", SLOT_FIELDS + M,
            f"in-link slot {s}: `[mask, a_ij, age, vec(Q̂_j*⊙Q̂_i) (3, scalar ≥ 0), "
            f"ω̂_i − R(Q̂_j*⊙Q̂_i)ω̂_j (3), m_j ({M})]` of the s-th in-neighbour j of the "
            "union graph (zeros where no packet is held)", "body", "mixed",
            lambda deg, rate, _a=max_age: max(_a, rate, 1e6), written_by="communication"))
    return tuple(out)


# --------------------------------------------------------------------------------------
# Counter-based uniforms (SplitMix64)
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True)
def _mix64(z):
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(inline="always", cache=True)
def _uniform(key, k, link):
    """U[0, 1) from (env key, step, link), 53 random bits."""
    z = key + np.uint64(k) * np.uint64(0x9E3779B97F4A7C15)
    z = _mix64(z ^ (np.uint64(link) * np.uint64(0xD1B54A32D192ED03)))
    return np.float64(_mix64(z) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


# --------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def measure_rows(hist, Q, W, k, ds, active, Qm, Wm):
    """Sensor stage: push the true state of step ``k[e]`` into ``hist = (HQ, HW)``
    (``(ds+1, B, N, 4/3)`` rings, slot-major as the packet rings) and read the state
    ``ds`` steps old into ``Qm, Wm``."""
    HQ, HW = hist
    H, B, N = HQ.shape[0], HQ.shape[1], HQ.shape[2]
    for e in range(B):
        if not active[e]:
            continue
        w = k[e] % H
        r = max(k[e] - ds, 0) % H
        for i in range(N):
            for a in range(4):
                HQ[w, e, i, a] = Q[e, i, a]
            for a in range(3):
                HW[w, e, i, a] = W[e, i, a]
        for i in range(N):
            for a in range(4):
                Qm[e, i, a] = HQ[r, e, i, a]
            for a in range(3):
                Wm[e, i, a] = HW[r, e, i, a]


@njit(inline="always", cache=True, error_model="numpy")
def _gilbert_elliott(u, pgb, pbg, gb):
    """The link's Gilbert–Elliott state after draw ``u`` (0 good, 1 bad: the packet is
    dropped), from ``gb``. Scalars only: a helper that takes arrays costs a reference
    count per call."""
    if gb == 0:
        if u < pgb:
            gb = 1
    elif u < pbg:
        gb = 0
    return gb


@njit(cache=True, error_model="numpy")
def transmit_rows(k, active, first, Qm, Wm, msg, Qd, lr, rings, held, buf, lk, key, graph,
                  pinned, slot_src):
    """Transmission stage of step ``k[e]`` for the envs where ``active``.

    rings ``= (RF (H,B,N,7+M), RL (H,B,10))`` sent packets, slot-major (the packets of
    one step lie together: a block of envs writes and reads two contiguous runs); held
    ``= (HF (B,N,N,7+M), HL (B,N,10))`` the packet each receiver holds; buf ``= (S (B,N,N+1) sent step held,
    −1 none; GB (B,N,N+1) Gilbert–Elliott state)``; lk ``= (D, P, PGB, PBG, ge)`` per-link
    delays (steps), loss, G→B and B→G probabilities, bursty flag; graph ``= (AF (B,N,N),
    BF (B,N))`` the links in force; ``first[e]``: a reset (every link in force takes the
    step-0 packet, no loss); ``slot_src (B,N,K)`` the in-neighbours of the union graph
    (links outside it never carry a packet, their ``S`` stays −1 from the reset).

    On each in-link in force of receiver i (the leader link 0, then ``1 + j`` for the
    slot sources j) the candidate is the packet sent at ``c = max(k − d, 0)``; it is
    taken at a reset, else if it is newer than the one held and not dropped.
    """
    RF, RL = rings
    HF, HL = held
    S, GB = buf
    D, P, PGB, PBG, ge = lk
    AF, BF = graph
    H, B, N = RF.shape[0], RF.shape[1], RF.shape[2]
    M = RF.shape[3] - 7
    K = slot_src.shape[2]
    L1 = D.shape[1]
    for e in range(B):
        if not active[e]:
            continue
        kk = k[e]
        w = kk % H
        for j in range(N):
            for a in range(4):
                RF[w, e, j, a] = Qm[e, j, a]
            for a in range(3):
                RF[w, e, j, 4 + a] = Wm[e, j, a]
            for a in range(M):
                RF[w, e, j, 7 + a] = msg[e, j, a]
        for a in range(4):
            RL[w, e, a] = Qd[e, a]
        for a in range(6):
            RL[w, e, 4 + a] = lr[e, a]
        for i in range(N):
            for s in range(-1, K):  # s = −1: the leader link
                if s < 0:
                    j = -1
                    inforce = (not pinned) or BF[e, i] > 0.0
                else:
                    j = slot_src[e, i, s]
                    if j < 0:
                        break
                    inforce = AF[e, i, j] > 0.0
                link = 1 + j
                if not inforce:
                    S[e, i, link] = -1
                    continue
                c = max(kk - D[i, link], 0)
                if first[e]:
                    GB[e, i, link] = 0
                else:
                    if c <= S[e, i, link]:
                        continue  # nothing newer: keep the packet held
                    p = P[i, link]
                    if p > 0.0:
                        u = _uniform(key[e], kk, i * L1 + link)
                        if ge:  # only the bursty model reads and writes GB
                            gb = _gilbert_elliott(u, PGB[i, link], PBG[i, link],
                                                  GB[e, i, link])
                            GB[e, i, link] = gb
                            lost = gb == 1
                        else:  # independent, probability p
                            lost = u < p
                        if lost:
                            continue  # hold the last packet received
                S[e, i, link] = c
                r = c % H
                if j < 0:
                    for a in range(LEADER_PACKET):
                        HL[e, i, a] = RL[r, e, a]
                else:
                    for a in range(7 + M):
                        HF[e, i, j, a] = RF[r, e, j, a]


@njit(cache=True, error_model="numpy")
def observe_rows(k, active, Qm, Wm, held, S, graph, slot_src, obs):
    """Observation stage: what each follower can know, into ``obs (B, N, D)`` float64.

    The compiled entries (docs/environment.md) are formed as in ``task.features_rows``,
    but from the follower's own measured state, the leader packet it holds (identity and
    zeros without one) and the neighbour packets it holds on the links in force; then the
    communication block (:func:`comm_entries`).
    """
    _observe(k, active, Qm, Wm, held, S, graph, slot_src, obs, np.empty(0, np.float32),
             np.empty((0, 0, 0), np.float32), False)


@njit(cache=True, error_model="numpy")
def observe32_rows(k, active, Qm, Wm, held, S, graph, slot_src, hi, obs32):
    """:func:`observe_rows` written straight into ``obs32 (B, N, D)`` float32, clipped to
    ``±hi`` as ``task.outputs_rows`` does (the fused step's path: no float64 copy)."""
    _observe(k, active, Qm, Wm, held, S, graph, slot_src,
             np.empty((0, 0, obs32.shape[2])), hi, obs32, True)


@njit(inline="always", cache=True, error_model="numpy")
def _observe(k, active, Qm, Wm, held, S, graph, slot_src, obs, hi, obs32, f32):
    """The observation stage into ``obs`` float64, or (``f32``) through one float64 row
    into ``obs32`` (``task.clip32_row``). Quaternions and vectors are scalars here
    (``hamilton``, ``rotate3``), the same arithmetic as ``qconjmul`` and ``qrot``."""
    HF, HL = held
    AF, BF = graph
    B, N = Qm.shape[0], Qm.shape[1]
    M = HF.shape[3] - 7
    K = slot_src.shape[2]
    row = np.empty(obs.shape[2])  # the float64 row of the f32 path
    for e in range(B):
        if not active[e]:
            continue
        kk = k[e]
        for i in range(N):
            o = row if f32 else obs[e, i]
            have = S[e, i, 0] >= 0
            if have:
                dx, dy, dz, dw = HL[e, i, 0], HL[e, i, 1], HL[e, i, 2], HL[e, i, 3]
                w0, w1, w2 = HL[e, i, 4], HL[e, i, 5], HL[e, i, 6]
                a0, a1, a2 = HL[e, i, 7], HL[e, i, 8], HL[e, i, 9]
            else:  # identity and zeros without a leader packet
                dx, dy, dz, dw = 0.0, 0.0, 0.0, 1.0
                w0 = w1 = w2 = a0 = a1 = a2 = 0.0
            ix, iy, iz, iw = Qm[e, i, 0], Qm[e, i, 1], Qm[e, i, 2], Qm[e, i, 3]
            # Q_d* ⊙ Q̂_i, eq. (4) corrected (erratum E9)
            ex, ey, ez, ew = hamilton(-dx, -dy, -dz, dw, ix, iy, iz, iw)
            o[_O_ATT] = ex
            o[_O_ATT + 1] = ey
            o[_O_ATT + 2] = ez
            o[_O_ATT + 3] = ew
            v0, v1, v2 = rotate3(ex, ey, ez, ew, w0, w1, w2)
            o[_O_LRATE] = v0
            o[_O_LRATE + 1] = v1
            o[_O_LRATE + 2] = v2
            r0, r1, r2 = Wm[e, i, 0], Wm[e, i, 1], Wm[e, i, 2]
            o[_O_RATE] = r0 - v0
            o[_O_RATE + 1] = r1 - v1
            o[_O_RATE + 2] = r2 - v2
            v0, v1, v2 = rotate3(ex, ey, ez, ew, a0, a1, a2)
            o[_O_LACC] = v0
            o[_O_LACC + 1] = v1
            o[_O_LACC + 2] = v2
            n0 = n1 = n2 = m0 = m1 = m2 = 0.0  # the aggregated neighbour terms
            deg = 0.0
            # one pass over the in-neighbours of the union graph (ascending j, the order
            # of task.features_rows): the aggregated terms and the per-link slots
            for s in range(K):
                base = _O_SLOT + s * (9 + M)
                j = slot_src[e, i, s]
                aij = AF[e, i, j] if j >= 0 else 0.0
                if aij != 0.0:
                    deg += aij
                if aij == 0.0 or S[e, i, 1 + j] < 0:
                    for a in range(9 + M):
                        o[base + a] = 0.0
                    continue
                # Q̂_j* ⊙ Q̂_i, and ω̂_j in i's body frame
                qx, qy, qz, qw = hamilton(-HF[e, i, j, 0], -HF[e, i, j, 1], -HF[e, i, j, 2],
                                          HF[e, i, j, 3], ix, iy, iz, iw)
                sgn = 1.0 if qw >= 0.0 else -1.0
                v0, v1, v2 = rotate3(qx, qy, qz, qw, HF[e, i, j, 4], HF[e, i, j, 5],
                                     HF[e, i, j, 6])
                o[base] = 1.0
                o[base + 1] = aij
                o[base + 2] = float(kk - S[e, i, 1 + j])
                n0 += aij * sgn * qx
                n1 += aij * sgn * qy
                n2 += aij * sgn * qz
                m0 += aij * (r0 - v0)
                m1 += aij * (r1 - v1)
                m2 += aij * (r2 - v2)
                o[base + 3] = sgn * qx
                o[base + 4] = sgn * qy
                o[base + 5] = sgn * qz
                o[base + 6] = r0 - v0
                o[base + 7] = r1 - v1
                o[base + 8] = r2 - v2
                for a in range(M):
                    o[base + 9 + a] = HF[e, i, j, 7 + a]
            o[_O_NATT] = n0
            o[_O_NATT + 1] = n1
            o[_O_NATT + 2] = n2
            o[_O_NRATE] = m0
            o[_O_NRATE + 1] = m1
            o[_O_NRATE + 2] = m2
            o[_O_PIN] = BF[e, i]
            o[_O_DEG] = deg
            # communication block
            for a in range(4):
                o[_O_OWN + a] = Qm[e, i, a]
            for a in range(3):
                o[_O_OWN + 4 + a] = Wm[e, i, a]
            o[_O_LEAD] = 1.0 if have else 0.0
            o[_O_LEAD + 1] = float(kk - S[e, i, 0]) if have else 0.0
            if have:
                o[_O_LEAD + 2] = dx
                o[_O_LEAD + 3] = dy
                o[_O_LEAD + 4] = dz
                o[_O_LEAD + 5] = dw
            else:
                for a in range(4):
                    o[_O_LEAD + 2 + a] = 0.0
            o[_O_LEAD + 6] = w0
            o[_O_LEAD + 7] = w1
            o[_O_LEAD + 8] = w2
            o[_O_LEAD + 9] = a0
            o[_O_LEAD + 10] = a1
            o[_O_LEAD + 11] = a2
            if f32:
                clip32_row(o, hi, obs32[e, i])


@njit(cache=True, error_model="numpy")
def link_age_rows(k, S, age):
    """``age[e, i, l] = k[e] − S[e, i, l]`` where a packet is held, else −1."""
    for e in range(S.shape[0]):
        for i in range(S.shape[1]):
            for m in range(S.shape[2]):
                age[e, i, m] = k[e] - S[e, i, m] if S[e, i, m] >= 0 else -1


# --------------------------------------------------------------------------------------
# The stage
# --------------------------------------------------------------------------------------


class LinkStage:
    """Buffers and constants of the communication stage for B envs (see module docstring).

    Args:
        family: the scenario family (its ``communication``, ``sensor_delay``, graph).
        num_envs: B.
    """

    def __init__(self, family, num_envs: int) -> None:
        comm = family.communication
        B, N = int(num_envs), family.num_followers
        dt = family.control_dt
        self.B, self.N, self.M = B, N, comm.message_dim
        self.D = np.ascontiguousarray(comm.delay_steps(N, dt))
        self.P = np.ascontiguousarray(comm.loss_matrix(N))
        self.ge = comm.loss_model == "gilbert-elliott"
        pbg = np.full((N, N + 1), 1.0 / comm.burst_length)
        with np.errstate(divide="ignore", invalid="ignore"):
            pgb = np.where(self.P >= 1.0, 1.0, self.P / (1.0 - self.P) * pbg)
        self.PBG = np.ascontiguousarray(np.where(self.P >= 1.0, 0.0, pbg))
        self.PGB = np.ascontiguousarray(np.clip(pgb, 0.0, 1.0))
        self.pinned = comm.leader_access == "pinned"
        self.ds = int(round(family.sensor_delay / dt))
        self.H = int(self.D.max()) + 1
        self.lossy = bool(np.any(self.P > 0))
        sched = comm.schedule or ()
        self.seg_steps = np.array([int(round(s.t_start / dt)) for s in sched], dtype=np.int64)
        self.period = (0 if comm.schedule_period is None
                       else int(round(comm.schedule_period / dt)))
        self.seg_A = np.array([s.adjacency for s in sched]).reshape(len(sched), N, N)
        self.seg_b = np.array([s.pinning for s in sched]).reshape(len(sched), N)
        if family.randomization is not None:
            self.K = max(N - 1, 0)
        else:
            union = family.adjacency + self.seg_A.sum(axis=0)
            self.K = int((union > 0).sum(axis=1).max()) if N else 0
        self.max_age = float(family.num_steps)
        # every buffer of the stage is a view into one float64 and one int64 array
        # (:func:`link_buffers.alloc_stage`), so the fused step takes two arrays, not ~24
        self.fbuf, self.ibuf, v = alloc_stage(B, N, self.H, self.M, self.K, self.ds,
                                               self.ge, self.pinned)
        self.rings, self.held = (v["RF"], v["RL"]), (v["HF"], v["HL"])
        v["S"][:] = v["slot_src"][:] = -1
        self.S = v["S"]
        #: Gilbert–Elliott state of each link (0 good, 1 bad)
        self.GB = v["GB"]
        self.key = v["key"]
        self.hist = (v["HQ"], v["HW"])
        self.graph = (v["AF"], v["BF"])
        self.slot_src = v["slot_src"]
        v["D"][:] = self.D
        v["P"][:], v["PGB"][:], v["PBG"][:] = self.P, self.PGB, self.PBG
        self.D, self.P, self.PGB, self.PBG = v["D"], v["P"], v["PGB"], v["PBG"]
        self.base_A = np.zeros((B, N, N))
        self.base_b = np.zeros((B, N))
        self.msg = np.zeros((B, N, self.M))
        self._lk = (self.D, self.P, self.PGB, self.PBG, self.ge)
        self._QW = (v["Qm"], v["Wm"])

    @property
    def entries(self) -> tuple[ObsEntry, ...]:
        """The communication block's observation entries."""
        return comm_entries(self.K, self.M, self.max_age)

    # ------------------------------------------------------------------ graph
    def set_episodes(self, idx: NDArray, A: NDArray, b: NDArray) -> None:
        """New episodes in envs ``idx`` with base graphs ``A (n,N,N)``, ``b (n,N)``."""
        self.base_A[idx] = A
        self.base_b[idx] = b
        union = A + self.seg_A.sum(axis=0)[None]
        for r, e in enumerate(idx):
            for i in range(self.N):
                src = np.flatnonzero(union[r, i] > 0)[: self.K]
                self.slot_src[e, i] = -1
                self.slot_src[e, i, :len(src)] = src

    def graph_in_force(self, k: NDArray, idx: NDArray | None = None) -> None:
        """Set the links in force at steps ``k (B,)`` (rows ``idx``, default all)."""
        AF, BF = self.graph
        rows = np.arange(self.B) if idx is None else np.asarray(idx)
        if len(self.seg_steps) == 0:
            AF[rows] = self.base_A[rows]
            BF[rows] = self.base_b[rows]
            return
        kk = np.asarray(k)[rows]
        if self.period:  # a periodic schedule
            kk = kk % self.period
        seg = np.searchsorted(self.seg_steps, kk, side="right") - 1
        for r, e in enumerate(rows):
            s = seg[r]
            AF[e] = self.base_A[e] if s < 0 else self.seg_A[s]
            BF[e] = self.base_b[e] if s < 0 else self.seg_b[s]

    # ------------------------------------------------------------------ stage
    def reset_rows(self, idx: NDArray, rngs: list, Q: NDArray, W: NDArray, Qm: NDArray,
                   Wm: NDArray, Qd: NDArray, lr: NDArray) -> None:
        """Start the buffers of envs ``idx`` from their step-0 state (constant history):
        true ``Q, W`` for the sensor ring, measured ``Qm, Wm`` for the packets."""
        active = np.zeros(self.B, dtype=np.bool_)
        active[idx] = True
        if self.lossy:  # the last draw of a reset, so other draws keep their order
            for e in idx:
                self.key[e] = np.uint64(rngs[e].integers(0, 2**63, dtype=np.int64))
        HQ, HW = self.hist
        HQ[:, idx] = Q[idx][None]
        HW[:, idx] = W[idx][None]
        self.msg[idx] = 0.0
        self.S[idx] = -1
        k0 = np.zeros(self.B, dtype=np.int64)
        self.graph_in_force(k0, idx)
        self._fill_rings(idx, Qm, Wm, Qd, lr)
        transmit_rows(k0, active, active, Qm, Wm, self.msg, Qd, lr, self.rings, self.held,
                      (self.S, self.GB), self._lk, self.key, self.graph, self.pinned,
                      self.slot_src)

    def _fill_rings(self, idx, Q, W, Qd, lr) -> None:
        RF, RL = self.rings
        RF[:, idx, :, :4] = Q[idx][None]
        RF[:, idx, :, 4:7] = W[idx][None]
        RF[:, idx, :, 7:] = 0.0
        RL[:, idx, :4] = Qd[idx][None]
        RL[:, idx, 4:] = lr[idx][None]

    def measure(self, k: NDArray, active: NDArray, Q: NDArray, W: NDArray
                ) -> tuple[NDArray, NDArray]:
        """Measured ``(Q̂, ω̂)`` at step ``k``: the true state ``sensor_delay`` old."""
        if self.ds == 0:
            return Q, W
        Qm, Wm = np.array(Q), np.array(W)
        measure_rows(self.hist, Q, W, k, self.ds, active, Qm, Wm)
        return Qm, Wm

    def transmit(self, k: NDArray, active: NDArray, Qm: NDArray, Wm: NDArray, msg: NDArray,
                 Qd: NDArray, lr: NDArray) -> None:
        """Send the step-k packets and deliver them over the links in force."""
        if len(self.seg_steps):
            self.graph_in_force(k)
        self.msg[active] = msg[active]
        transmit_rows(k, active, np.zeros(self.B, dtype=np.bool_), Qm, Wm, self.msg, Qd, lr,
                      self.rings, self.held, (self.S, self.GB), self._lk, self.key,
                      self.graph, self.pinned, self.slot_src)

    def observe(self, k: NDArray, active: NDArray, Qm: NDArray, Wm: NDArray,
                obs: NDArray) -> None:
        """Write the observations of envs ``active`` into ``obs (B, N, D)`` float64."""
        observe_rows(k, active, np.ascontiguousarray(Qm), np.ascontiguousarray(Wm),
                     self.held, self.S, self.graph, self.slot_src, obs)

    def link_age(self, k: NDArray) -> NDArray[np.int64]:
        """``(B, N, N+1)`` steps since the packet in use on each in-link was sent, −1
        where there is no link in force or no packet held."""
        age = np.empty(self.S.shape, dtype=np.int64)
        link_age_rows(np.asarray(k, dtype=np.int64), self.S, age)
        return age
