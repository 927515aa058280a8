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
from uav_attitude_env.baselines.kernels import leader_observer_rows

from uav_attitude_env.policy import Policy
from uav_attitude_env.scenario import NominalModel
from uav_attitude_env.task import OBS_DIM

__all__ = ["DistributedObserverFNTSMC", "ESTIMATE_DIM"]

#: floats of the estimate a follower sends: q̂ (4), ω̂ (3), â (3)
ESTIMATE_DIM = 10
_SLOT = OBS_DIM + 19  # first neighbour slot (the kernel reads the block's layout)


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
        # the estimate [q̂, ω̂, â] of every follower, also the message sent: one array
        # (the kernel updates it in place), q̂, ω̂, â are views of it
        self._est = np.zeros((self._B, self._N, ESTIMATE_DIM))
        self._est[..., 3] = 1.0
        self._q, self._w, self._a = (self._est[..., 0:4], self._est[..., 4:7],
                                     self._est[..., 7:10])
        self._v = np.empty((self._B, self._N, OBS_DIM))  # virtual observation rows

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
        out["leader_estimate"] = self._est.copy()
        return out

    # ------------------------------------------------------------------ step
    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        """Torques and messages ``(B, N, 3 + M)`` for observations ``(B, N, D)``."""
        o = np.ascontiguousarray(obs, dtype=np.float64)
        if self._B == 0:
            raise RuntimeError("act_batch() before reset_batch()")
        if o.ndim == 3 and o.shape[:2] == (self._B, self._N) and o.shape[2] == OBS_DIM:
            return self.inner.act_batch(o)  # perfect links: the leader is in every row
        if o.ndim != 3 or o.shape[:2] != (self._B, self._N) or o.shape[2] < _SLOT:
            raise ValueError(f"obs: expected shape ({self._B}, {self._N}, {OBS_DIM}) or "
                             f"({self._B}, {self._N}, D >= {_SLOT}) with a communication "
                             f"block, got {o.shape}")
        M = self._M
        K = (o.shape[-1] - _SLOT) // (9 + M) if M or o.shape[-1] > _SLOT else 0
        # steps 1-3 and the virtual observation row, compiled (baselines/kernels.py)
        leader_observer_rows(o, self._init, self._pinned, self._dt, M, K, self._est, self._v)
        u = self.inner.act_batch(self._v)
        out = np.zeros(o.shape[:2] + (3 + M,))
        out[..., :3] = u
        if M >= ESTIMATE_DIM:
            out[..., 3:3 + ESTIMATE_DIM] = self._est
        return out


def _plain(m: NominalModel) -> NominalModel:
    """The nominal model with perfect links: the inner law (D) reads only the virtual
    observation row built here, so the link design is this class's business."""
    return NominalModel(m.num_followers, m.nominal_inertia, m.adjacency, m.pinning,
                        m.control_dt, m.torque_limit)

