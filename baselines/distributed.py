"""The expert under limited information: a distributed leader observer feeding FNTSMC law (D).

Each follower keeps an estimate ``x̂_i = (q̂_i, ω̂_i, â_i)`` of the leader's attitude,
rate and acceleration (leader frame) and sends it to its out-neighbours as the first 10
floats of its message. Every control step (docs/controller.md §9):

1. **Predict** its own estimate one step ahead: ``q̂ ← q̂ ⊙ exp(ω̂ Δt)``, ``ω̂ ← ω̂ + â Δt``.
2. **Delay compensation**: every received estimate (and the leader's own packet) is
   predicted forward by its age, read from the observation (a neighbour's estimate in a
   packet of age a was made a + 1 steps ago).
3. **Consensus**: ``x̂_i ← (b_i x_L + Σ_j a_ij x̂_j) / (b_i + Σ_j a_ij)`` over the
   packets held (quaternions put in ``q̂_i``'s hemisphere, then renormalised). With the
   leader broadcast, a held leader packet is used directly. This is the discrete
   consensus observer of Cai & Huang / the distributed-observer design of arXiv 1707.08076
   in its simplest (linear, first-order, exact-weights) form: on a digraph with a spanning
   tree from the leader and a constant leader rate it converges geometrically with rate
   ``ρ((D + B)⁻¹ A) < 1`` per step, and in at most (depth of the tree) steps on a tree.
4. **Track** the estimate with the paper's FNTSMC+NDO in its decentralised law (D): the
   observation row it sees is the one the env would give with ``x̂_i`` as the leader.

With perfect links (no communication block in the observation) there is nothing to
estimate and the policy is law (D) itself (``fntsmc-d``).

Only the follower's own observation row is read (its measured state, the packets it
holds, their ages); no other follower's row and no truth field.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.baselines.fntsmc import FNTSMC

from uav_attitude_env import quaternion as quat
from uav_attitude_env.policy import Policy
from uav_attitude_env.scenario import NominalModel
from uav_attitude_env.task import OBS_DIM, OBS_SLICES

__all__ = ["DistributedObserverFNTSMC", "ESTIMATE_DIM"]

#: floats of the estimate a follower sends: q̂ (4), ω̂ (3), â (3)
ESTIMATE_DIM = 10
_OWN, _LEAD, _SLOT = OBS_DIM, OBS_DIM + 7, OBS_DIM + 19


def _align(q: NDArray, ref: NDArray) -> NDArray:
    """``q`` with its sign flipped where it lies in the other hemisphere from ``ref``."""
    s = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return q * s


def _predict(q: NDArray, w: NDArray, a: NDArray, steps: NDArray, dt: float):
    """Propagate an estimate ``steps`` control steps ahead with constant acceleration."""
    h = (np.asarray(steps, dtype=np.float64) * dt)[..., None]
    # rotation over the interval with the mean rate ω + ½ a h (exact for the rate part)
    q1 = quat.multiply(q, quat.exp_rotvec((w + 0.5 * a * h) * h))
    return q1, w + a * h


class DistributedObserverFNTSMC(Policy):
    """``fntsmc-do``: distributed leader observer + FNTSMC+NDO law (D) (module docstring).

    Args:
        nominal: the nominal model (B = 1 use).
        observer, faithful, time_scale, **gains: passed to the inner :class:`FNTSMC`.
    """

    policy_id = "fntsmc-do"

    def __init__(self, nominal: NominalModel | None = None, *, observer: str | None = "O2",
                 faithful: bool = False, time_scale: float = 1.0,
                 policy_id: str | None = None, **gains: Any) -> None:
        super().__init__(nominal)
        self.inner = FNTSMC(None, law="D", observer=observer, faithful=faithful,
                            time_scale=time_scale, **gains)
        if policy_id is not None:
            self.policy_id = policy_id
        self._B = 0

    @property
    def time_scale(self) -> float:
        """λ of the inner law (the gain sweep scales it)."""
        return self.inner.time_scale

    def config(self) -> dict[str, Any]:
        return {**self.inner.config(), "policy": self.policy_id,
                "leader_observer": "consensus, delay-compensated (docs/controller.md §9)"}

    def reset_batch(self, nominals: Sequence[NominalModel],
                    seeds: Sequence[int | None] | None = None) -> None:
        noms = list(nominals)
        for m in noms:
            c = m.communication
            if c.leader_access == "pinned" and c.message_dim < ESTIMATE_DIM:
                raise ValueError(f"{self.policy_id}: under pinned access the leader estimate "
                                 f"travels in messages: needs message_dim >= {ESTIMATE_DIM}, "
                                 f"the scenario has {c.message_dim}")
        self.inner.reset_batch([_plain(m) for m in noms], seeds)
        self._noms = noms
        self._B, self._N = len(noms), noms[0].num_followers
        self._dt = float(noms[0].control_dt)
        self._M = noms[0].communication.message_dim
        self._pinned = np.array([m.communication.leader_access == "pinned" for m in noms])
        self._init = np.ones(self._B, dtype=bool)
        self._q = np.tile([0.0, 0.0, 0.0, 1.0], (self._B, self._N, 1))
        self._w = np.zeros((self._B, self._N, 3))
        self._a = np.zeros((self._B, self._N, 3))

    def reset_envs(self, mask: NDArray, nominals: Sequence[NominalModel] | None = None,
                   seeds: Sequence[int | None] | None = None) -> None:
        m = np.asarray(mask, dtype=bool)
        plain = None
        if nominals is not None:
            new = list(nominals)
            for k, b in enumerate(np.flatnonzero(m)):
                self._noms[b] = new[k]
            plain = [_plain(x) for x in new]
        self.inner.reset_envs(m, plain, seeds)
        self._init |= m

    def correct_applied_torque(self, delta: NDArray) -> None:
        self.inner.correct_applied_torque(delta)

    def internals_batch(self) -> dict[str, NDArray[np.float64]]:
        out = self.inner.internals_batch()
        out["leader_estimate"] = np.concatenate([self._q, self._w, self._a], axis=-1)
        return out

    # ------------------------------------------------------------------ step
    def _estimate(self, o: NDArray) -> None:
        B, N, dt = self._B, self._N, self._dt
        Qi = o[..., _OWN:_OWN + 4]
        lmask = o[..., _LEAD] > 0.5
        lage = o[..., _LEAD + 1]
        lp = o[..., _LEAD + 2:_LEAD + 12]
        ql, wl = _predict(lp[..., :4], lp[..., 4:7], lp[..., 7:10], lage, dt)
        al = lp[..., 7:10]
        init = self._init[:, None] & np.ones((B, N), dtype=bool)
        q, w, a = self._q, self._w, self._a
        # step 1: predict one step (not on the first step of an episode)
        qp, wp = _predict(q, w, a, np.ones((B, N)), dt)
        q = np.where(init[..., None], np.where(lmask[..., None], ql, Qi), qp)
        w = np.where(init[..., None], np.where(lmask[..., None], wl, 0.0), wp)
        a = np.where(init[..., None], np.where(lmask[..., None], al, 0.0), a)
        q = quat.normalize(q)
        # step 3: consensus over held packets (weights in force, from the observation)
        M = self._M
        K = (o.shape[-1] - _SLOT) // (9 + M) if M or o.shape[-1] > _SLOT else 0
        pin = o[..., OBS_SLICES["pinning"].start]
        wsum = np.where(lmask, pin, 0.0)
        acc_q = wsum[..., None] * _align(ql, q)
        acc_w = wsum[..., None] * wl
        acc_a = wsum[..., None] * al
        if M >= 10:
            for s in range(K):
                base = _SLOT + s * (9 + M)
                msg = o[..., base + 9:base + 19]
                # a held packet whose message is not an estimate yet (the step-0 packet
                # carries a zero message) does not count
                mk = (o[..., base] > 0.5) & (np.linalg.norm(msg[..., :4], axis=-1) > 0.5)
                wt = np.where(mk, o[..., base + 1], 0.0)
                qj, wj = _predict(msg[..., :4], msg[..., 4:7], msg[..., 7:10],
                                  o[..., base + 2] + 1.0, dt)
                qj = quat.normalize(np.where(mk[..., None], qj, q))
                acc_q += wt[..., None] * _align(qj, q)
                acc_w += wt[..., None] * wj
                acc_a += wt[..., None] * msg[..., 7:10]
                wsum = wsum + wt
        has = wsum > 0
        safe = np.where(has, wsum, 1.0)[..., None]
        mixed_q = quat.normalize(np.where(has[..., None], acc_q / safe, q))
        q = np.where(has[..., None], mixed_q, q)
        w = np.where(has[..., None], acc_w / safe, w)
        a = np.where(has[..., None], acc_a / safe, a)
        # with the leader broadcast, a held packet is the best estimate there is
        direct = (~self._pinned[:, None]) & lmask
        q = np.where(direct[..., None], _align(ql, q), q)
        w = np.where(direct[..., None], wl, w)
        a = np.where(direct[..., None], al, a)
        self._q, self._w, self._a = q, w, a
        self._init[:] = False

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        """Torques and messages ``(B, N, 3 + M)`` for observations ``(B, N, D)``."""
        o = np.asarray(obs, dtype=np.float64)
        if self._B == 0:
            raise RuntimeError("act_batch() before reset_batch()")
        if o.ndim == 3 and o.shape[:2] == (self._B, self._N) and o.shape[2] == OBS_DIM:
            return self.inner.act_batch(o)  # perfect links: the leader is in every row
        if o.ndim != 3 or o.shape[:2] != (self._B, self._N) or o.shape[2] < _SLOT:
            raise ValueError(f"obs: expected shape ({self._B}, {self._N}, {OBS_DIM}) or "
                             f"({self._B}, {self._N}, D >= {_SLOT}) with a communication "
                             f"block, got {o.shape}")
        self._estimate(o)
        Qi, Wi = o[..., _OWN:_OWN + 4], o[..., _OWN + 4:_OWN + 7]
        # the observation row the env would give with x̂_i as the leader (task.features_rows)
        qe = quat.multiply(quat.conjugate(self._q), Qi)
        v = np.empty(o.shape[:2] + (OBS_DIM,))
        v[..., :] = o[..., :OBS_DIM]
        wd = _rot_err(qe, self._w)
        v[..., OBS_SLICES["attitude_error"]] = qe
        v[..., OBS_SLICES["leader_rate"]] = wd
        v[..., OBS_SLICES["rate_error"]] = Wi - wd
        v[..., OBS_SLICES["leader_acceleration"]] = _rot_err(qe, self._a)
        u = self.inner.act_batch(v)
        out = np.zeros(o.shape[:2] + (3 + self._M,))
        out[..., :3] = u
        if self._M >= ESTIMATE_DIM:
            out[..., 3:3 + ESTIMATE_DIM] = np.concatenate([self._q, self._w, self._a], axis=-1)
        return out


def _plain(m: NominalModel) -> NominalModel:
    """The nominal model with perfect links: the inner law (D) reads only the virtual
    observation row built here, so the link design is this class's business."""
    return NominalModel(m.num_followers, m.nominal_inertia, m.adjacency, m.pinning,
                        m.control_dt, m.torque_limit)


def _rot_err(qe: NDArray, v: NDArray) -> NDArray:
    """``R(Q̃) v``: a leader-frame vector in the follower's body frame (task.features_rows
    uses the same ``qrot``)."""
    out = np.empty(np.broadcast_shapes(qe.shape[:-1], v.shape[:-1]) + (3,))
    quat.rot_rows(np.ascontiguousarray(qe.reshape(-1, 4)),
                  np.ascontiguousarray(v.reshape(-1, 3)), out.reshape(-1, 3))
    return out
