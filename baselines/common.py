"""The classical controllers' base: nominal models packed for a batch, gain checks and
:class:`ClassicalController` with its explicit :class:`ObserverState`.

The compiled kernels (FNTSMC terms, observers, the FNTSMC and PD steps) are in
:mod:`uav_attitude_env.baselines.kernels`; this module is the policy plumbing around them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.baselines.kernels import OBSERVERS, h_fun, h_prime, sliding_terms

from uav_attitude_env.policy import Policy
from uav_attitude_env.scenario import NominalModel
from uav_attitude_env.task import OBS_DIM

__all__ = [
    "OBSERVERS",
    "ObserverState",
    "NominalBatch",
    "pack_nominals",
    "inertia_scale",
    "h_fun",
    "h_prime",
    "sliding_terms",
    "check_gain",
    "ClassicalController",
]

#: inertia at which the paper's gains are specified (J* = 20 I kg·m², docs/spec.md §B.9)
REFERENCE_INERTIA = 20.0


# --------------------------------------------------------------------------------------
# Nominal models packed for a batch
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class NominalBatch:
    """Nominal knowledge of B environments as contiguous arrays.

    Attributes:
        B, N: batch size and followers per environment.
        Js: ``(B, N, 3, 3)`` nominal inertia J*, kg·m².
        A: ``(B, N, N)`` adjacency (``a_ij > 0``: i receives from j).
        db: ``(B, N)`` in-degree plus pinning, ``dᵢ + bᵢ`` = diag(L + B).
        Minv: ``(B, N, N)`` ``(L + B)⁻¹``, computed once per nominal model (law C).
        nptr, nidx, nw: in-neighbour lists (CSR, padded to the largest edge count).
        lim: ``(B, 3)`` per-axis torque limit, N·m.
        dt: control period, s (common to the batch).
        scale: ``(B,)`` inertia scale c = mean eigenvalue of J* / 20 kg·m².
    """

    B: int
    N: int
    Js: NDArray
    A: NDArray
    db: NDArray
    Minv: NDArray
    lim: NDArray
    dt: float
    scale: NDArray
    nptr: NDArray
    nidx: NDArray
    nw: NDArray


def inertia_scale(nominal: NominalModel, reference: float | None = REFERENCE_INERTIA) -> float:
    """c = mean eigenvalue of J* over agents / ``reference`` (1 for the paper; None → 1)."""
    if reference is None:
        return 1.0
    J = np.asarray(nominal.nominal_inertia, dtype=np.float64)
    return float(np.trace(J, axis1=-2, axis2=-1).mean() / 3.0 / reference)


def pack_nominals(nominals: NominalModel | Sequence[NominalModel], B: int | None = None,
                  reference: float | None = REFERENCE_INERTIA) -> NominalBatch:
    """Stack one nominal model per environment (or broadcast one model to ``B``).

    Raises:
        ValueError: if the models disagree on N or control_dt, or ``L + B`` is singular.
    """
    if isinstance(nominals, NominalModel):
        nominals = [nominals] * (1 if B is None else int(B))
    nominals = list(nominals)
    if not nominals:
        raise ValueError("nominals: need at least one NominalModel")
    for m in nominals:
        if not isinstance(m, NominalModel):
            raise ValueError(f"nominals: expected NominalModel, got {type(m).__name__}")
    if B is not None and len(nominals) != B:
        raise ValueError(f"nominals: got {len(nominals)} models for B = {B}")
    N, dt = nominals[0].num_followers, float(nominals[0].control_dt)
    if any(m.num_followers != N or float(m.control_dt) != dt for m in nominals):
        raise ValueError("nominals: all models of a batch need the same num_followers and control_dt")
    c = np.ascontiguousarray
    A = np.stack([np.asarray(m.adjacency, float) for m in nominals])
    E = max(int(np.count_nonzero(a)) for a in A)
    nptr = np.zeros((len(A), N + 1), np.int64)
    nidx = np.zeros((len(A), max(E, 1)), np.int64)
    nw = np.zeros((len(A), max(E, 1)))
    for e, a in enumerate(A):
        rows, cols = np.nonzero(a)  # row-major order: grouped by receiving agent i
        nptr[e, 1:] = np.cumsum(np.bincount(rows, minlength=N))
        nidx[e, :len(cols)] = cols
        nw[e, :len(cols)] = a[rows, cols]
    b = np.stack([np.asarray(m.pinning, float) for m in nominals])
    db = A.sum(axis=2) + b
    M = -A.copy()
    idx = np.arange(N)
    M[:, idx, idx] += db
    try:
        Minv = np.linalg.inv(M)  # once per nominal model (docs/spec.md §B.7 law C)
    except np.linalg.LinAlgError:
        raise ValueError("nominals: L + B is singular (no spanning tree from the leader)") from None
    return NominalBatch(
        B=len(nominals), N=N,
        Js=c(np.stack([np.asarray(m.nominal_inertia, float) for m in nominals])),
        A=c(A), db=c(db), Minv=c(Minv),
        lim=c(np.stack([np.asarray(m.torque_limit, float) for m in nominals])),
        dt=dt,
        scale=np.array([inertia_scale(m, reference) for m in nominals]),
        nptr=nptr, nidx=nidx, nw=nw,
    )


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


def check_gain(name: str, value, *, positive: bool = True, vector: bool = False,
               upper: float | None = None) -> NDArray[np.float64] | float:
    """Validate a gain; errors name it.

    Args:
        name: gain name used in the message.
        value: a number, or for ``vector=True`` a number or a ``(3,)`` per-axis diagonal.
        positive: require ``> 0`` (else ``≥ 0``).
        upper: exclusive upper bound, if any.
    """
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"gain {name!r}: not a number ({value!r})") from None
    if vector:
        if a.shape not in ((), (3,)):
            raise ValueError(f"gain {name!r}: expected a scalar or shape (3,), got shape {a.shape}")
        a = np.broadcast_to(a, (3,)).astype(np.float64)
    elif a.shape != ():
        raise ValueError(f"gain {name!r}: expected a scalar, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"gain {name!r}: must be finite, got {value!r}")
    if positive and np.any(a <= 0):
        raise ValueError(f"gain {name!r}: must be > 0, got {value!r}")
    if not positive and np.any(a < 0):
        raise ValueError(f"gain {name!r}: must be >= 0, got {value!r}")
    if upper is not None and np.any(a >= upper):
        raise ValueError(f"gain {name!r}: must be < {upper}, got {value!r}")
    return a.copy() if vector else float(a)


@dataclass(eq=False)
class ObserverState:
    """The per-episode state of a classical controller of B envs of N followers.

    Attributes:
        kind: observer kernel code (:data:`OBSERVERS`; 0 = none).
        gains: ``(B, 7)`` observer gains ``n1, n2, n3, nm, l1, l2, l3``.
        p1, p2: ``(B, N, 3)`` observer integrators (φ or z, and ξ).
        v: ``(B, N, 3)`` law (J) memory.
        init: ``(B,)`` the next step initialises env b's observer.
        U: ``(B, N, 3)`` last command, N·m; DMH: ``(B, N, 3)`` last ΔM̂, N·m.
    """

    kind: int
    gains: NDArray[np.float64]
    p1: NDArray[np.float64]
    p2: NDArray[np.float64]
    v: NDArray[np.float64]
    init: NDArray[np.bool_]
    U: NDArray[np.float64]
    DMH: NDArray[np.float64]

    @classmethod
    def zeros(cls, kind: int, gains: NDArray, B: int, N: int) -> ObserverState:
        z = lambda: np.zeros((B, N, 3))  # noqa: E731
        return cls(kind, gains, z(), z(), z(), np.ones(B, dtype=np.bool_), z(), z())

    def restart(self, m: NDArray[np.bool_]) -> None:
        """Make envs ``m`` start afresh (observer re-initialised at their next step)."""
        self.init |= m
        self.p1[m] = 0.0
        self.p2[m] = 0.0
        self.v[m] = 0.0


class ClassicalController(Policy):
    """Base of the batch-first classical controllers (FNTSMC, PD): nominal packing, the
    observation check and the disturbance-observer state shared by both.

    A subclass sets :attr:`observer_kind` and implements :meth:`configure` (its gain arrays
    for a packed nominal batch, returning the observer gains ``(B, 7)``) and ``act_batch``,
    which reads and updates :attr:`state` (an :class:`ObserverState`) and :attr:`batch`.
    """

    observer: str | None = None
    #: observer kernel code (:data:`OBSERVERS`), set by the subclass
    observer_kind: int = 0

    def __init__(self, nominal: NominalModel | None = None) -> None:
        super().__init__(nominal)
        #: the packed nominal models of the current episodes (None before reset_batch)
        self.batch: NominalBatch | None = None
        #: the controller state of the current episodes (None before reset_batch)
        self.state: ObserverState | None = None
        self._nominals: list[NominalModel] = []

    # ------------------------------------------------------------------ batch API
    def configure(self, nb: NominalBatch) -> NDArray[np.float64]:
        """Set the subclass's gain arrays for ``nb``; return the observer gains ``(B, 7)``."""
        raise NotImplementedError

    def reset_batch(self, nominals: Sequence[NominalModel],
                    seeds: Sequence[int | None] | None = None) -> None:
        """Start B episodes, one nominal model per environment (the controllers are
        deterministic: ``seeds`` are accepted and unused). Precomputes (L+B)⁻¹ and the
        scaled gains; observer states start from the first observation (ΔM̂(0) = 0)."""
        noms = list(nominals)
        nb = pack_nominals(noms, reference=self.reference_inertia)
        og = self.configure(nb)
        self.batch = nb
        self._nominals = noms
        self.state = ObserverState.zeros(self.observer_kind, og, nb.B, nb.N)

    def reset_envs(self, mask: NDArray, nominals: Sequence[NominalModel] | None = None,
                   seeds: Sequence[int | None] | None = None) -> None:
        """Restart the episodes where ``mask (B,)`` is True; ``nominals`` (one per restarted
        env) replace their models (a new graph or J*), the other envs keep their state."""
        m = np.asarray(mask, dtype=bool)
        idx = np.flatnonzero(m)
        if nominals is not None:
            noms = list(nominals)
            if len(noms) != len(idx):
                raise ValueError(f"nominals: got {len(noms)} models for {len(idx)} restarted envs")
            old = self.state
            new = list(self._nominals)
            for k, b in enumerate(idx):
                new[b] = noms[k]
            self.reset_batch(new)
            for k in ("p1", "p2", "v", "init"):
                getattr(self.state, k)[~m] = getattr(old, k)[~m]
        self.state.restart(m)

    def correct_applied_torque(self, delta: NDArray) -> None:
        """Correct the observer for a step where the applied torque differed from this
        controller's own clipped command by ``delta (B, N, 3)`` (or ``(N, 3)``) N·m.

        The observers step their integrator ``p₁`` by ``dt·(−n₁)(f + u + ΔM̂)`` (O1/O2) or
        ``dt·(f + u + ΔM̂)`` (O3), and nothing else in the update depends on ``u``
        (docs/controller.md §3): adding the same term with ``delta`` is exactly the update
        the observer would have made with the applied torque. A zero ``delta`` changes
        nothing, bit for bit.
        """
        if self.batch is None:
            raise RuntimeError("correct_applied_torque() before reset_batch()")
        st = self.state
        d = np.asarray(delta, dtype=np.float64)
        if d.ndim == 2:
            d = d[None]
        if d.shape != st.p1.shape:
            raise ValueError(f"delta: expected shape {st.p1.shape[1:]} or {st.p1.shape}, "
                             f"got {np.shape(delta)}")
        if st.kind == 0 or not np.any(d):
            return
        dt = float(self.batch.dt)
        if st.kind == 3:
            st.p1 += dt * d
        else:
            st.p1 += dt * (-st.gains[:, 0][:, None, None] * d)

    def checked_obs(self, obs: NDArray) -> tuple[NominalBatch, NDArray[np.float64]]:
        """The packed nominal batch and ``obs`` as contiguous float64 ``(B, N, D ≥ 21)``."""
        nb = self.batch
        if nb is None:
            raise RuntimeError("act_batch() before reset_batch()/reset() with a nominal model")
        o = np.ascontiguousarray(obs, dtype=np.float64)
        # the compiled entries come first; a communication block may follow (unread here)
        if o.ndim != 3 or o.shape[:2] != (nb.B, nb.N) or o.shape[2] < OBS_DIM:
            raise ValueError(f"obs: expected shape {(nb.B, nb.N, OBS_DIM)} (or wider, with a "
                             f"communication block), got {o.shape}")
        return nb, o
