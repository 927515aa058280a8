"""Limited information as scenario data: links that delay and drop, pinned leader access,
messages, switching topologies, actuator lag and sensor latency (docs/communication.md).

Everything here is frozen, validated data; the compiled stage that applies it is
:mod:`uav_attitude_env.transmission`. A :class:`Communication` or :class:`Actuator` at
its defaults is today's perfect-information env, bit for bit: the env then takes its
original path, and :meth:`Scenario.to_dict` omits the fields so suite hashes do not move.

Link indexing: a per-link array has shape ``(N, N+1)``; entry ``[i, 0]`` is the
leader → i link and ``[i, 1 + j]`` the j → i link (i receives from j).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

# the largest adjacency or pinning weight of a schedule segment is the graph's own bound
from uav_attitude_env.graph import MAX_WEIGHT

__all__ = ["Communication", "Actuator", "Segment", "LEADER_ACCESS", "LOSS_MODELS",
           "MAX_MESSAGE_DIM", "MAX_DELAY_STEPS", "steps_of"]

LEADER_ACCESS = ("broadcast", "pinned")
LOSS_MODELS = ("bernoulli", "gilbert-elliott")
#: largest message a follower may send per step (floats)
MAX_MESSAGE_DIM = 64
#: largest link or sensor delay, in control steps (the ring buffers hold this many packets)
MAX_DELAY_STEPS = 10_000
#: tolerance (in steps) for "a whole number of control steps"
_WHOLE = 1e-6


def steps_of(seconds: NDArray | float, control_dt: float, field: str,
             shown: Any = None) -> NDArray[np.int64]:
    """Delays in seconds → whole control steps; ``ValueError`` naming ``field`` otherwise
    (``shown``: the value to quote in the message, default ``seconds``)."""
    x = np.asarray(seconds, dtype=np.float64)
    seconds = seconds if shown is None else shown
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{field}: must be finite seconds, got {seconds!r}")
    if np.any(x < 0):
        raise ValueError(f"{field}: must be >= 0 s, got {seconds!r}")
    k = x / control_dt
    r = np.round(k)
    if np.any(np.abs(k - r) > _WHOLE * np.maximum(1.0, r)):
        raise ValueError(f"{field}: must be a whole number of control steps (control_dt = "
                         f"{control_dt} s), got {seconds!r} s")
    if np.any(r > MAX_DELAY_STEPS):
        raise ValueError(f"{field}: at most {MAX_DELAY_STEPS} control steps, got "
                         f"{int(r.max())}")
    return r.astype(np.int64)


def _real(v: Any, field: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"{field}: must be a number, got {v!r}")
    v = float(v)
    if not (np.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{field}: must lie in [{lo:g}, {hi:g}], got {v!r}")
    return v


def _per_link(x: Any, field: str) -> float | NDArray[np.float64]:
    """A scalar or an ``(N, N+1)``-shaped float array (shape checked against N later)."""
    if isinstance(x, bool):
        raise ValueError(f"{field}: must be a number or an (N, N+1) array, got {x!r}")
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{field}: must be a number or an (N, N+1) array, got {x!r}") from None
    if np.iscomplexobj(np.asarray(x)):
        raise ValueError(f"{field}: must be real, got {x!r}")
    if a.ndim == 0:
        return float(a)
    if a.ndim != 2 or a.shape[1] != a.shape[0] + 1:
        raise ValueError(f"{field}: expected a scalar or shape (N, N+1), got shape {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Segment:
    """One piece of a switching topology: ``adjacency`` ``(N, N)`` and ``pinning`` ``(N,)``
    are the links in force from ``t_start`` (s) until the next segment starts."""

    t_start: float
    adjacency: NDArray[np.float64]
    pinning: NDArray[np.float64]

    def to_dict(self) -> dict:
        return {"t_start": self.t_start, "adjacency": self.adjacency.tolist(),
                "pinning": self.pinning.tolist()}


def _segment(seg: Any, k: int) -> Segment:
    f = f"communication.schedule[{k}]"
    if isinstance(seg, Segment):
        t, A, b = seg.t_start, seg.adjacency, seg.pinning
    elif isinstance(seg, dict):
        unknown = sorted(set(seg) - {"t_start", "adjacency", "pinning"})
        if unknown:
            raise ValueError(f"{f}: unknown key(s) {unknown}; valid are "
                             "['adjacency', 'pinning', 't_start']")
        try:
            t, A, b = seg["t_start"], seg["adjacency"], seg["pinning"]
        except KeyError as e:
            raise ValueError(f"{f}: missing key {e.args[0]!r}") from None
    elif isinstance(seg, (tuple, list)) and len(seg) == 3:
        t, A, b = seg
    else:
        raise ValueError(f"{f}: expected (t_start, adjacency, pinning), got {seg!r}")
    t = _real(t, f"{f}.t_start", 0.0, 1e9)
    arrays = []
    for name, v in (("adjacency", A), ("pinning", b)):
        try:
            a = np.array(v, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{f}.{name}: not a numeric array") from None
        if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > MAX_WEIGHT):
            raise ValueError(f"{f}.{name}: weights must be finite and in [0, {MAX_WEIGHT:g}]")
        a.setflags(write=False)
        arrays.append(a)
    A, b = arrays
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{f}.adjacency: expected shape (N, N), got {A.shape}")
    if b.shape != (A.shape[0],):
        raise ValueError(f"{f}.pinning: expected shape ({A.shape[0]},), got {b.shape}")
    if np.any(np.diag(A) != 0):
        raise ValueError(f"{f}.adjacency: the diagonal must be 0 (no self-loops)")
    return Segment(t, A, b)


@dataclass(frozen=True, eq=False)
class Communication:
    """How followers hear the leader and each other (docs/communication.md).

    Attributes:
        delay: seconds, a scalar or ``(N, N+1)`` per link (``[i, 0]`` leader → i,
            ``[i, 1 + j]`` j → i); whole control steps. A packet sent at step k is what the
            receiver uses from step k + d on.
        loss: probability that a packet is dropped, a scalar or ``(N, N+1)``; the receiver
            holds the last packet it received.
        loss_model: ``"bernoulli"`` (independent per packet) or ``"gilbert-elliott"``
            (bursty: a two-state chain per link, every packet lost in the bad state, with
            stationary loss rate ``loss`` and mean burst length ``burst_length`` steps).
        burst_length: mean number of consecutive lost packets (Gilbert–Elliott), ≥ 1.
        leader_access: ``"broadcast"`` (every follower receives the leader) or
            ``"pinned"`` (only followers with ``b_i > 0``).
        message_dim: M ≥ 0 floats each follower sends to its out-neighbours every step,
            chosen by the policy: the action is ``(3 + M,)``, torque then message.
        message_bound: messages are clipped to ``±message_bound`` when sent.
        schedule: ``None`` or a sequence of ``(t_start, adjacency, pinning)`` segments
            (increasing ``t_start``): the links in force from each ``t_start`` on; before
            the first one the scenario's own graph is in force.
        schedule_period: ``None`` or seconds (whole steps, after the last ``t_start``):
            the schedule repeats with this period, so a switching topology needs a bounded
            list of segments whatever the horizon.
    """

    delay: Any = 0.0
    loss: Any = 0.0
    loss_model: Literal["bernoulli", "gilbert-elliott"] = "bernoulli"
    burst_length: float = 4.0
    leader_access: Literal["broadcast", "pinned"] = "broadcast"
    message_dim: int = 0
    message_bound: float = 100.0
    schedule: tuple[Segment, ...] | None = None
    schedule_period: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "delay", _per_link(self.delay, "communication.delay"))
        loss = _per_link(self.loss, "communication.loss")
        la = np.asarray(loss)
        if not np.all(np.isfinite(la)) or np.any(la < 0) or np.any(la > 1):
            raise ValueError(f"communication.loss: must lie in [0, 1], got {self.loss!r}")
        object.__setattr__(self, "loss", loss)
        if self.loss_model not in LOSS_MODELS:
            raise ValueError(f"communication.loss_model: {self.loss_model!r} not in "
                             f"{list(LOSS_MODELS)}")
        object.__setattr__(self, "burst_length", _real(
            self.burst_length, "communication.burst_length", 1.0, 1e6))
        if self.loss_model == "gilbert-elliott":
            # p_gb = loss / (1 − loss) / burst_length must be a probability
            cap = self.burst_length / (1.0 + self.burst_length)
            if np.any(la > cap) and np.any(la < 1):
                raise ValueError(f"communication.loss: with gilbert-elliott and burst_length "
                                 f"{self.burst_length:g} the loss rate must be <= {cap:.4g} "
                                 "(or exactly 1)")
        if self.leader_access not in LEADER_ACCESS:
            raise ValueError(f"communication.leader_access: {self.leader_access!r} not in "
                             f"{list(LEADER_ACCESS)}")
        m = self.message_dim
        if (isinstance(m, bool) or not isinstance(m, (int, np.integer))
                or not 0 <= m <= MAX_MESSAGE_DIM):
            raise ValueError(f"communication.message_dim: must be an integer in "
                             f"[0, {MAX_MESSAGE_DIM}], got {m!r}")
        object.__setattr__(self, "message_dim", int(m))
        object.__setattr__(self, "message_bound", _real(
            self.message_bound, "communication.message_bound", 1e-6, 1e6))
        if self.schedule is not None:
            if isinstance(self.schedule, (str, bytes, dict)) or not hasattr(self.schedule,
                                                                            "__len__"):
                raise ValueError("communication.schedule: expected a sequence of (t_start, "
                                 f"adjacency, pinning) segments, got {self.schedule!r}")
            segs = tuple(_segment(s, k) for k, s in enumerate(self.schedule))
            if not segs:
                raise ValueError("communication.schedule: empty; use None for a fixed graph")
            for k in range(1, len(segs)):
                if not segs[k].t_start > segs[k - 1].t_start:
                    raise ValueError(f"communication.schedule[{k}].t_start: times must be "
                                     f"strictly increasing, got {segs[k - 1].t_start} then "
                                     f"{segs[k].t_start}")
            object.__setattr__(self, "schedule", segs)
        if self.schedule_period is not None:
            if self.schedule is None:
                raise ValueError("communication.schedule_period: needs a schedule")
            per = _real(self.schedule_period, "communication.schedule_period", 1e-9, 1e9)
            if not per > self.schedule[-1].t_start:
                raise ValueError(f"communication.schedule_period: {per} s must exceed the last "
                                 f"t_start {self.schedule[-1].t_start} s")
            object.__setattr__(self, "schedule_period", per)

    # ------------------------------------------------------------------ derived
    @property
    def is_default(self) -> bool:
        """True for today's perfect links (the env's original path)."""
        return self == Communication()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Communication):
            return NotImplemented
        return _canon(self) == _canon(other)

    __hash__ = None  # type: ignore[assignment]

    def delay_steps(self, n: int, control_dt: float) -> NDArray[np.int64]:
        """``(N, N+1)`` whole-step delays (validated against N and ``control_dt``)."""
        return steps_of(self._full(self.delay, n, "communication.delay"), control_dt,
                        "communication.delay", shown=self.delay)

    def loss_matrix(self, n: int) -> NDArray[np.float64]:
        """``(N, N+1)`` drop probabilities."""
        return self._full(self.loss, n, "communication.loss")

    @staticmethod
    def _full(x: float | NDArray, n: int, field: str) -> NDArray[np.float64]:
        a = np.asarray(x, dtype=np.float64)
        if a.ndim == 0:
            return np.full((n, n + 1), float(a))
        if a.shape != (n, n + 1):
            raise ValueError(f"{field}: expected shape ({n}, {n + 1}) for {n} followers, "
                             f"got {a.shape}")
        return a.copy()

    def validate_for(self, n: int, control_dt: float, horizon: float,
                     adjacency: NDArray, pinning: NDArray) -> None:
        """Checks that need the scenario: shapes against N, whole-step delays, the
        schedule's shapes and times, and that the union of the graphs in force has a
        spanning tree from the leader (so information can reach every follower)."""
        from uav_attitude_env import graph as _graph

        self.delay_steps(n, control_dt)
        self.loss_matrix(n)
        if self.schedule is None:
            return
        for k, seg in enumerate(self.schedule):
            steps_of(seg.t_start, control_dt, f"communication.schedule[{k}].t_start")
        if self.schedule_period is not None:
            steps_of(self.schedule_period, control_dt, "communication.schedule_period")
        union_A, union_b = np.array(adjacency, float), np.array(pinning, float)
        for k, s in enumerate(self.schedule):
            if s.adjacency.shape != (n, n):
                raise ValueError(f"communication.schedule[{k}].adjacency: expected shape "
                                 f"({n}, {n}), got {s.adjacency.shape}")
            union_A += s.adjacency
            union_b += s.pinning
        bad = _graph.unreachable_followers(union_A, union_b)
        if bad:
            raise ValueError(f"communication.schedule: followers {bad} are never reachable "
                             "from the leader in the union of the graphs in force")

    def to_dict(self) -> dict:
        d = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            elif f.name == "schedule" and v is not None:
                v = [s.to_dict() for s in v]
            d[f.name] = v
        return d


def _canon(c: Communication) -> tuple:
    out = []
    for f in dataclasses.fields(c):
        v = getattr(c, f.name)
        if isinstance(v, np.ndarray):
            v = ("array", v.shape, v.tobytes())
        elif f.name == "schedule" and v is not None:
            v = tuple((s.t_start, s.adjacency.tobytes(), s.pinning.tobytes()) for s in v)
        out.append(v)
    return tuple(out)


@dataclass(frozen=True)
class Actuator:
    """First-order actuator lag ``τ u̇ = sat(u_cmd) − u`` of the applied torque ``u``.

    Part of the continuous dynamics (integrated by RK4 with the rigid body, not a per-step
    filter); ``time_constant = 0`` applies the saturated command directly (today's env).
    Crazyflie-class motors: about 0.05–0.07 s (docs/communication.md).

    Attributes:
        time_constant: τ, s, in ``[0, 1e3]``.
    """

    time_constant: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_constant", _real(
            self.time_constant, "actuator.time_constant", 0.0, 1e3))

    @property
    def is_default(self) -> bool:
        return self.time_constant == 0.0
