"""Scenarios: frozen, validated data that fully define a run.

A :class:`Scenario` holds the followers' true and nominal inertia, the communication graph,
the disturbance model, the leader reference, the initial-state distribution, the time
discretisation, actuator and divergence limits, sensor noise and reward weights. A scenario
with a :class:`Randomization` is a *family*: :meth:`Scenario.sample` draws a concrete
scenario from the episode's generator (domain randomisation).

Named scenarios live in one table, :data:`uav_attitude_env.catalogue.SCENARIOS`; use
:func:`make_scenario`.
Controllers never see a scenario: they get :meth:`Scenario.nominal`, a
:class:`NominalModel` with no truth fields.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env import graph as _graph
from uav_attitude_env import quaternion as quat
from uav_attitude_env.communication import Actuator, Communication, steps_of
from uav_attitude_env.disturbances import (
    DisturbanceModel,
    random_sinusoid_disturbance,
)
from uav_attitude_env.dynamics import SinusoidParams
from uav_attitude_env.errors import check_int, check_number, frozen_array
from uav_attitude_env.task import RewardWeights

__all__ = [
    "Scenario",
    "register_scenario",
    "NominalModel",
    "LeaderReference",
    "InitialStateSpec",
    "RewardWeights",
    "SensorNoise",
    "Randomization",
    "Communication",
    "Actuator",
    "list_scenarios",
    "make_scenario",
]


#: Bounds on numeric inputs whose arithmetic could otherwise overflow, hang or leave the
#: float32 spaces; each error names the field and its bound.
MAX_FOLLOWERS = 1024
MAX_SUBSTEPS = 1000
MAX_STEPS_PER_EPISODE = 10_000_000
MAX_RATE_LIMIT = 1e4  # rad/s: max_rate (the observation bound is 4·max_rate, float32)
MAX_TORQUE_LIMIT = 1e9  # N·m
INERTIA_RANGE = (1e-9, 1e9)  # kg·m², eigenvalues of J and J*
MAX_NOISE = {"attitude_std": 10.0, "rate_std": 1e4}  # rad, rad/s


def _check_spd(J: NDArray, name: str) -> None:
    for i, Ji in enumerate(J):
        asym = np.max(np.abs(Ji - Ji.T))
        if asym > 1e-9 * max(1.0, np.max(np.abs(Ji))):
            raise ValueError(
                f"{name}: follower {i} inertia is not symmetric (max |J - J^T| = {asym:.3g}); "
                "the paper's (28) must be symmetrised, see erratum E7"
            )
        lam = np.linalg.eigvalsh(Ji)
        if lam[0] <= 0:
            raise ValueError(
                f"{name}: follower {i} inertia is not positive definite (eigenvalues {lam})"
            )


@dataclass(frozen=True, eq=False)
class LeaderReference:
    """Virtual leader: ``Q_d(0)`` and ``ω_d(t) = offset + Σ_k a_k sin(ν_k t + φ_k)``.

    ``ω_d`` and its analytic derivative are in the leader frame, rad/s and rad/s².
    Shapes: ``initial_attitude (4,)``, ``amplitude/frequency/phase (3, K)``, ``offset (3,)``.
    """

    kind: str = "constant"
    initial_attitude: NDArray[np.float64] = field(default_factory=lambda: quat.IDENTITY.copy())
    amplitude: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 1)))
    frequency: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 1)))
    phase: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 1)))
    offset: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        q = frozen_array(self.initial_attitude, "leader.initial_attitude", (4,))
        if abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise ValueError(f"leader.initial_attitude: not a unit quaternion (norm {np.linalg.norm(q)})")
        object.__setattr__(self, "initial_attitude", q)
        amp = frozen_array(self.amplitude, "leader.amplitude")
        if amp.ndim != 2 or amp.shape[0] != 3:
            raise ValueError(f"leader.amplitude: expected shape (3, K), got {amp.shape}")
        object.__setattr__(self, "amplitude", amp)
        for n in ("frequency", "phase"):
            object.__setattr__(self, n, frozen_array(getattr(self, n), f"leader.{n}", amp.shape))
        object.__setattr__(self, "offset", frozen_array(self.offset, "leader.offset", (3,)))

    def params(self) -> SinusoidParams:
        return SinusoidParams(self.amplitude, self.frequency, self.phase, self.offset)

    @classmethod
    def constant(cls, attitude=None) -> LeaderReference:
        """Constant desired attitude (the paper: ``Q_d = [0,0,0,1]``, ``ω_d = 0``)."""
        return cls("constant", quat.IDENTITY.copy() if attitude is None else attitude)

    @classmethod
    def paper_time_varying(cls) -> LeaderReference:
        """``ω_d = 0.1·[sin 0.2t, cos 0.2t, sin 0.1t]`` rad/s (docs/spec.md (c), TV leader)."""
        return cls(
            "sinusoidal",
            quat.IDENTITY.copy(),
            np.full((3, 1), 0.1),
            np.array([[0.2], [0.2], [0.1]]),
            np.array([[0.0], [np.pi / 2], [0.0]]),
            np.zeros(3),
        )

    def to_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class InitialStateSpec:
    """Initial-state distribution (docs/spec.md §B.9).

    Per follower, ZYX Euler angles ``rng.uniform(-max_euler_deg, max_euler_deg, 3)`` as
    (roll, pitch, yaw), ``Q = Q_z ⊙ Q_y ⊙ Q_x`` with ``q0 ≥ 0``; then all rates together,
    ``rng.uniform(-max_rate, max_rate, (N, 3))`` rad/s. The hemisphere of each ``Q_i(0)``
    is then chosen so that ``Q̃_i0(0) ≥ 0`` relative to the leader (docs/spec.md §B.2 A4, erratum E21).
    """

    max_euler_deg: float = 60.0
    max_rate: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_euler_deg", check_number(
            self.max_euler_deg, "initial_state.max_euler_deg", 0.0, 180.0))
        object.__setattr__(self, "max_rate", check_number(
            self.max_rate, "initial_state.max_rate", 0.0, MAX_RATE_LIMIT))

    def sample(self, rng: np.random.Generator, n: int) -> tuple[NDArray, NDArray]:
        """Draw ``(Q (n,4), ω (n,3))`` exactly as docs/spec.md §B.9 (seed 0 reproduces its table)."""
        ang = np.empty((n, 3))
        for i in range(n):
            ang[i] = rng.uniform(-self.max_euler_deg, self.max_euler_deg, 3)
        rad = np.deg2rad(ang)
        Q = quat.from_euler_zyx(rad[:, 0], rad[:, 1], rad[:, 2])
        W = rng.uniform(-self.max_rate, self.max_rate, (n, 3))
        return Q, W


@dataclass(frozen=True)
class SensorNoise:
    """Gaussian measurement noise on what followers observe.

    ``attitude_std`` (rad): std of a random small rotation applied to each measured
    attitude; ``rate_std`` (rad/s): std of additive noise on measured body rates.
    """

    attitude_std: float = 0.0
    rate_std: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, check_number(
                getattr(self, f.name), f"sensor_noise.{f.name}", 0.0, MAX_NOISE[f.name]))

    @property
    def active(self) -> bool:
        return self.attitude_std > 0 or self.rate_std > 0


@dataclass(frozen=True)
class Randomization:
    """Domain randomisation drawn per episode from the reset seed.

    Attributes:
        inertia_uncertainty: relative spread ``u`` of the true inertia around the
            nominal: ``J = J*^½ R diag(λ) Rᵀ J*^½`` with ``λ ~ U(1−u, 1+u)`` and a random
            rotation ``R``. ``u < 0.5`` keeps ``0 < J* < 2J`` (erratum E13).
        edge_prob, pin_prob: extra-edge and extra-pin probabilities of the random
            spanning digraph (:func:`graph.random_spanning_digraph`).
        disturbance_amplitude, disturbance_terms, disturbance_frequency: random
            sum-of-sinusoids torque (N·m, count, rad/s range).
        disturbance_bias: max constant torque, N·m.
    """

    inertia_uncertainty: float = 0.2
    edge_prob: float = 0.3
    pin_prob: float = 0.25
    disturbance_amplitude: float = 0.8
    disturbance_terms: int = 3
    disturbance_frequency: tuple[float, float] = (0.1, 1.0)
    disturbance_bias: float = 0.0

    def __post_init__(self) -> None:
        u = check_number(self.inertia_uncertainty, "randomization.inertia_uncertainty", 0.0)
        if not u < 0.5:
            raise ValueError(
                f"randomization.inertia_uncertainty: must lie in [0, 0.5) so that 0 < J* < 2J, "
                f"got {u}")
        object.__setattr__(self, "inertia_uncertainty", u)
        for n in ("edge_prob", "pin_prob"):
            object.__setattr__(self, n, check_number(getattr(self, n), f"randomization.{n}", 0.0, 1.0))
        for n in ("disturbance_amplitude", "disturbance_bias"):
            object.__setattr__(self, n, check_number(getattr(self, n), f"randomization.{n}", 0.0, 1e9))
        object.__setattr__(self, "disturbance_terms", check_int(
            self.disturbance_terms, "randomization.disturbance_terms", 1, 100))
        f = self.disturbance_frequency
        if not isinstance(f, (tuple, list)) or len(f) != 2:
            raise ValueError(f"randomization.disturbance_frequency: expected (low, high) rad/s, "
                             f"got {f!r}")
        lo = check_number(f[0], "randomization.disturbance_frequency[0]", 0.0, 1e6)
        hi = check_number(f[1], "randomization.disturbance_frequency[1]", lo, 1e6)
        object.__setattr__(self, "disturbance_frequency", (lo, hi))


@dataclass(frozen=True, eq=False)
class NominalModel:
    """What a real controller may know: the graph, J*, the time step and actuator limits.

    Deliberately has no true inertia and no disturbance (the expert must not see them).
    """

    num_followers: int
    nominal_inertia: NDArray[np.float64]
    adjacency: NDArray[np.float64]
    pinning: NDArray[np.float64]
    control_dt: float
    torque_limit: NDArray[np.float64]
    communication: Communication = field(default_factory=Communication)
    actuator: Actuator = field(default_factory=Actuator)
    sensor_delay: float = 0.0

    @property
    def laplacian(self) -> NDArray[np.float64]:
        return _graph.laplacian(self.adjacency)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A fully specified cooperative-attitude task. Validated on construction.

    Attributes:
        name: identifier, e.g. ``"paper2022"``.
        num_followers: N ≥ 1.
        inertia: ``(N, 3, 3)`` true inertia, kg·m², symmetric positive definite.
        nominal_inertia: ``(N, 3, 3)`` nominal J* known to controllers, with ``0 < J* < 2J``.
        adjacency: ``(N, N)`` weights, ``a_ij > 0`` ⇔ i receives from j.
        pinning: ``(N,)`` leader weights b_i.
        disturbance: the torque model ``d_i(t)``.
        leader: the leader reference.
        initial_state: initial-state distribution.
        control_dt: control period, s.
        physics_substeps: RK4 steps per control period.
        horizon: episode length, s (truncation).
        torque_limit: ``(3,)`` per-axis |u| limit, N·m (actions in [−1, 1] are scaled by it).
        max_rate: divergence limit on any |ω| component, rad/s (termination).
        reward_weights: weights of the named reward terms.
        sensor_noise: measurement noise on observations.
        randomization: if set, :meth:`sample` draws graph, inertia and disturbance per episode.
        communication: link delay and loss, leader access, messages, switching
            (:class:`~uav_attitude_env.communication.Communication`; default: perfect links).
        actuator: first-order torque lag (:class:`~uav_attitude_env.communication.Actuator`).
        sensor_delay: age of each follower's own measured state, s (whole control steps).
    """

    name: str
    num_followers: int
    inertia: NDArray[np.float64]
    nominal_inertia: NDArray[np.float64]
    adjacency: NDArray[np.float64]
    pinning: NDArray[np.float64]
    disturbance: DisturbanceModel
    leader: LeaderReference = field(default_factory=LeaderReference.constant)
    initial_state: InitialStateSpec = field(default_factory=InitialStateSpec)
    control_dt: float = 0.01
    physics_substeps: int = 1
    horizon: float = 30.0
    torque_limit: NDArray[np.float64] = field(default_factory=lambda: np.full(3, 100.0))
    max_rate: float = 10.0
    reward_weights: RewardWeights = field(default_factory=RewardWeights)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
    randomization: Randomization | None = None
    communication: Communication = field(default_factory=Communication)
    actuator: Actuator = field(default_factory=Actuator)
    sensor_delay: float = 0.0

    #: fields added after suite v1; :meth:`to_dict` omits them at their defaults so the
    #: hashes of suites built before them do not change
    _LATE_FIELDS = ("communication", "actuator", "sensor_delay")

    def __post_init__(self) -> None:
        n = check_int(self.num_followers, "num_followers", 1, MAX_FOLLOWERS)
        object.__setattr__(self, "num_followers", n)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: must be a non-empty string, got {self.name!r}")
        J = frozen_array(self.inertia, "inertia", (n, 3, 3))
        Js = frozen_array(self.nominal_inertia, "nominal_inertia", (n, 3, 3))
        _check_spd(J, "inertia")
        _check_spd(Js, "nominal_inertia")
        for name, M in (("inertia", J), ("nominal_inertia", Js)):
            lam = np.linalg.eigvalsh(M)
            lo, hi = INERTIA_RANGE
            if lam.min() < lo or lam.max() > hi:
                raise ValueError(f"{name}: eigenvalues must lie in [{lo:g}, {hi:g}] kg·m², got "
                                 f"[{lam.min():.3g}, {lam.max():.3g}]")
        for i in range(n):
            lam = np.linalg.eigvalsh(2.0 * J[i] - Js[i])
            if lam[0] <= 0:
                raise ValueError(
                    f"nominal_inertia: follower {i} violates 0 < J* < 2J (erratum E13); "
                    f"eigenvalues of 2J - J* are {lam}"
                )
        object.__setattr__(self, "inertia", J)
        object.__setattr__(self, "nominal_inertia", Js)
        A = frozen_array(self.adjacency, "adjacency", (n, n))
        b = frozen_array(self.pinning, "pinning", (n,))
        _graph.validate_graph(A, b)
        object.__setattr__(self, "adjacency", A)
        object.__setattr__(self, "pinning", b)
        if not isinstance(self.disturbance, DisturbanceModel):
            raise ValueError(f"disturbance: expected a DisturbanceModel, got {type(self.disturbance).__name__}")
        if self.disturbance.num_followers != n:
            raise ValueError(
                f"disturbance: model is for {self.disturbance.num_followers} followers, scenario has {n}"
            )
        for name, cls in (("leader", LeaderReference), ("initial_state", InitialStateSpec),
                          ("reward_weights", RewardWeights), ("sensor_noise", SensorNoise)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}: expected a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        if self.randomization is not None and not isinstance(self.randomization, Randomization):
            raise ValueError("randomization: expected a Randomization or None")
        for name, hi in (("control_dt", None), ("horizon", None), ("max_rate", MAX_RATE_LIMIT)):
            object.__setattr__(self, name, check_number(getattr(self, name), name, 0.0, hi,
                                                       lo_open=True))
        object.__setattr__(self, "physics_substeps", check_int(
            self.physics_substeps, "physics_substeps", 1, MAX_SUBSTEPS))
        if self.horizon < self.control_dt:
            raise ValueError(f"horizon: {self.horizon} s is shorter than control_dt {self.control_dt} s")
        steps = self.horizon / self.control_dt
        if steps > MAX_STEPS_PER_EPISODE:
            raise ValueError(f"horizon / control_dt: {steps:.3g} steps per episode exceeds the "
                             f"bound {MAX_STEPS_PER_EPISODE} (horizon {self.horizon} s, "
                             f"control_dt {self.control_dt} s)")
        if isinstance(self.torque_limit, bool):
            raise ValueError(f"torque_limit: must be a number or 3 numbers, got {self.torque_limit!r}")
        try:
            raw = np.asarray(self.torque_limit, dtype=np.float64)
            tl = np.broadcast_to(raw, (3,)).copy()
        except (TypeError, ValueError):
            raise ValueError(f"torque_limit: must be a number or 3 numbers (N·m per axis), got "
                             f"{self.torque_limit!r}") from None
        if np.any(np.isnan(tl)) or np.any(~(tl > 0)):
            raise ValueError(f"torque_limit: must be > 0 per axis, got {tl}")
        if np.any(~(tl <= MAX_TORQUE_LIMIT)):
            raise ValueError(f"torque_limit: must be finite and <= {MAX_TORQUE_LIMIT:g} N·m per "
                             f"axis (actions in [-1, 1] are scaled by it), got {tl}")
        tl.setflags(write=False)
        object.__setattr__(self, "torque_limit", tl)
        for name, cls in (("communication", Communication), ("actuator", Actuator)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name}: expected a {cls.__name__}, got "
                                 f"{type(getattr(self, name)).__name__}")
        self.communication.validate_for(n, self.control_dt, self.horizon, A, b)
        if self.communication.schedule is not None and self.randomization is not None:
            raise ValueError("communication.schedule: a switching schedule needs a fixed graph "
                             "(randomization draws a new graph per episode)")
        if isinstance(self.sensor_delay, bool):
            raise ValueError(f"sensor_delay: must be seconds, got {self.sensor_delay!r}")
        try:
            sd = float(self.sensor_delay)
        except (TypeError, ValueError):
            raise ValueError(f"sensor_delay: must be seconds, got {self.sensor_delay!r}") from None
        steps_of(sd, self.control_dt, "sensor_delay")
        object.__setattr__(self, "sensor_delay", sd)

    # ------------------------------------------------------------------ derived
    @property
    def num_steps(self) -> int:
        """Control steps per episode, ``round(horizon / control_dt)``."""
        return int(round(self.horizon / self.control_dt))

    @property
    def laplacian(self) -> NDArray[np.float64]:
        return _graph.laplacian(self.adjacency)

    @property
    def limited_information(self) -> bool:
        """True if links, actuators or sensors depart from perfect information (the env
        then runs its communication stage, docs/communication.md)."""
        return not (self.communication.is_default and self.actuator.is_default
                    and self.sensor_delay == 0.0)

    def nominal(self) -> NominalModel:
        """The controller's view: graph, J*, dt, torque limit and the link design
        (delays, access, message size). No truth fields."""
        return NominalModel(
            self.num_followers, self.nominal_inertia, self.adjacency, self.pinning,
            self.control_dt, self.torque_limit, self.communication, self.actuator,
            self.sensor_delay,
        )

    def replace(self, **changes) -> Scenario:
        """``dataclasses.replace`` that names unknown keys."""
        _check_keys(changes, {f.name for f in dataclasses.fields(self)}, "Scenario")
        return dataclasses.replace(self, **changes)

    def sample(self, rng: np.random.Generator) -> Scenario:
        """Draw a concrete scenario of this family (itself if there is no randomization)."""
        r = self.randomization
        if r is None:
            return self
        n = self.num_followers
        A, b = _graph.random_spanning_digraph(rng, n, r.edge_prob, r.pin_prob)
        J = np.empty((n, 3, 3))
        for i in range(n):
            Js = self.nominal_inertia[i]
            lam_s, V = np.linalg.eigh(Js)
            sq = V @ np.diag(np.sqrt(lam_s)) @ V.T
            Rm = quat.to_rotation_matrix(quat.exp_rotvec(rng.normal(size=3) * np.pi))
            lam = rng.uniform(1 - r.inertia_uncertainty, 1 + r.inertia_uncertainty, 3)
            Ji = sq @ Rm @ np.diag(lam) @ Rm.T @ sq
            J[i] = 0.5 * (Ji + Ji.T)
        dist = random_sinusoid_disturbance(
            rng, n, int(r.disturbance_terms), r.disturbance_amplitude,
            tuple(r.disturbance_frequency), r.disturbance_bias,
            self.disturbance.scale, self.disturbance.noise_std,
        )
        return dataclasses.replace(
            self, inertia=J, adjacency=A, pinning=b, disturbance=dist, randomization=None
        )

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict:
        """JSON-serialisable dict; :meth:`from_dict` inverts it."""
        out: dict = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in self._LATE_FIELDS and (
                    v == 0.0 if f.name == "sensor_delay" else v.is_default):
                continue
            if isinstance(v, np.ndarray):
                out[f.name] = v.tolist()
            elif hasattr(v, "to_dict"):
                out[f.name] = v.to_dict()
            elif dataclasses.is_dataclass(v):
                out[f.name] = dataclasses.asdict(v)
            else:
                out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: dict) -> Scenario:
        _check_keys(d, {f.name for f in dataclasses.fields(cls)}, "Scenario")
        d = dict(d)
        d["disturbance"] = DisturbanceModel.from_dict(d["disturbance"])
        if "leader" in d:
            d["leader"] = LeaderReference(**d["leader"])
        for key, sub in (("initial_state", InitialStateSpec), ("reward_weights", RewardWeights),
                         ("sensor_noise", SensorNoise)):
            if key in d:
                _check_keys(d[key], {f.name for f in dataclasses.fields(sub)}, key)
                d[key] = sub(**d[key])
        if isinstance(d.get("communication"), dict):
            _check_keys(d["communication"], {f.name for f in dataclasses.fields(Communication)},
                        "communication")
            d["communication"] = Communication(**d["communication"])
        if isinstance(d.get("actuator"), dict):
            _check_keys(d["actuator"], {f.name for f in dataclasses.fields(Actuator)},
                        "actuator")
            d["actuator"] = Actuator(**d["actuator"])
        if d.get("randomization") is not None:
            rd = dict(d["randomization"])
            rd["disturbance_frequency"] = tuple(rd.get("disturbance_frequency", (0.1, 1.0)))
            d["randomization"] = Randomization(**rd)
        return cls(**d)


def _check_keys(given, valid: set[str], what: str) -> None:
    unknown = sorted(set(given) - valid)
    if unknown:
        raise ValueError(f"{what}: unknown key(s) {unknown}; valid keys are {sorted(valid)}")




#: ``{name: builder}`` of the named scenarios: the catalogue's
#: (:data:`uav_attitude_env.catalogue.SCENARIOS`, registered when the package is imported)
#: and any added with :func:`register_scenario`. The schema imports no catalogue.
_REGISTRY: dict[str, Callable[..., Scenario]] = {}


def register_scenario(name: str, builder: Callable[..., Scenario], *,
                      replace: bool = False) -> None:
    """Add a named scenario: ``builder(num_followers=..., **fields) -> Scenario``, its
    keyword arguments becoming the overrides :func:`make_scenario` accepts.

    Raises:
        ValueError: an empty name, a builder that is not callable, or a name already
            taken (unless ``replace``).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"scenario name: must be a non-empty string, got {name!r}")
    if not callable(builder):
        raise ValueError(f"scenario {name!r}: builder must be callable, got {builder!r}")
    if name in _REGISTRY and not replace and _REGISTRY[name] is not builder:
        raise ValueError(f"scenario {name!r} is already registered (pass replace=True)")
    _REGISTRY[name] = builder


def _table() -> dict[str, Callable[..., Scenario]]:
    return _REGISTRY


def list_scenarios() -> list[str]:
    """Names accepted by :func:`make_scenario` (the catalogue's and registered ones)."""
    return sorted(_table())


def make_scenario(scenario: str | Scenario, /, **overrides: Any) -> Scenario:
    """Build a named scenario (or adapt a :class:`Scenario`) with field overrides.

    Plain values replace fields (``control_dt=0.001``, ``torque_limit=[15, 15, 15]``);
    ``num_followers`` rebuilds the N-dependent fields of a named scenario; a dict for a
    dataclass field replaces fields of that dataclass (``disturbance={"scale": 3.0}``,
    ``sensor_noise={"attitude_std": 0.003}``, ``randomization={"inertia_uncertainty":
    0.3}``), which is how suites store overrides as JSON.

    Raises:
        ValueError: unknown scenario, field or nested key, or an invalid value, each named.
    """
    nested = {k: v for k, v in overrides.items() if isinstance(v, Mapping)}
    plain = {k: v for k, v in overrides.items() if k not in nested}
    if isinstance(scenario, Scenario):
        if "num_followers" in plain and plain["num_followers"] != scenario.num_followers:
            raise ValueError("num_followers: cannot change the number of followers of a "
                             "Scenario object; build it by name")
        plain.pop("num_followers", None)
        _check_keys(overrides, {f.name for f in dataclasses.fields(Scenario)},
                    "make_scenario(Scenario)")
        scen = scenario.replace(**plain) if plain else scenario
    else:
        SCENARIOS = _table()
        if not isinstance(scenario, str) or scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r}; valid names are {list_scenarios()}")
        valid = ({f.name for f in dataclasses.fields(Scenario)}
                 | set(inspect.signature(SCENARIOS[scenario]).parameters)) - {"fields"}
        _check_keys(overrides, valid, f"make_scenario({scenario!r})")
        if "num_followers" in plain:
            plain["num_followers"] = check_int(plain["num_followers"], "num_followers", 1,
                                                MAX_FOLLOWERS)
        try:
            scen = SCENARIOS[scenario](**plain)
        except (TypeError, IndexError) as e:  # a builder choking on a bad value
            raise ValueError(f"make_scenario({scenario!r}): invalid override ({e})") from None
    changes = {}
    for key, sub in nested.items():
        cur = getattr(scen, key, None)
        if cur is None or not dataclasses.is_dataclass(cur):
            raise ValueError(f"override {key!r}: not a dataclass field of scenario "
                             f"{scen.name!r}; pass a value, not a dict")
        valid = {f.name for f in dataclasses.fields(cur)}
        unknown = sorted(set(sub) - valid)
        if unknown:
            raise ValueError(f"override {key!r}: unknown key(s) {unknown}; valid are {sorted(valid)}")
        vals = {k: (tuple(v) if isinstance(v, list) else v) for k, v in sub.items()}
        try:
            changes[key] = dataclasses.replace(cur, **vals)
        except TypeError as e:
            raise ValueError(f"override {key!r}: {e}") from None
    return scen.replace(**changes) if changes else scen
