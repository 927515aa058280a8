"""Versioned evaluation suites: fixed (scenario, overrides, seeds) lists with a hash.

A :class:`Suite` is data. Each :class:`SuiteEntry` names a scenario of the table in
:mod:`uav_attitude_env.scenario`, JSON overrides, and disjoint **train** and **test**
seeds. Results carry :attr:`Suite.hash`, so results computed against different
definitions cannot be mixed silently. What the hash digests is its **hash scheme**
(:attr:`Suite.hash_scheme`, docs/evaluation.md "What the suite hash covers"):

* **scheme 2** (suite v2 and later): exactly what changes a result or a score, and no
  prose: the suite name, the metric parameters, per entry its name, seeds, ``core``,
  ``sweep``, ``expert`` and every field of its resolved scenario (without the scenario's
  name), the default task's observation layout and reward terms, and
  :data:`RESULTS_VERSION` for what is code (simulator, task kernels, metrics);
* **scheme 1** (frozen, suite v1 only): the SHA-256 of the suite definition including its
  descriptions and of every entry's ``Scenario.to_dict()``; it over-covers (prose changes
  it) and under-covers (code and the task layout are not in it), and is kept so that v1's
  hash and results never change.

**Overrides** are JSON: plain keys replace scenario fields (``horizon``,
``torque_limit``, ``num_followers`` …); a dict value for a dataclass field is applied with
``dataclasses.replace`` on that field (``{"disturbance": {"scale": 3.0}}``,
``{"sensor_noise": {"attitude_std": 0.003}}``,
``{"randomization": {"inertia_uncertainty": 0.3}}``).

**Test seeds are guarded.** :meth:`Suite.seeds` requires an explicit ``split``; inside
:func:`training_context` (which also marks child processes through the environment
variable ``UAV_ATTITUDE_TRAINING``) asking for ``split="test"`` raises
:class:`TestSeedAccessError`, and so does :func:`~uav_attitude_env.evaluation.runner.evaluate`.
Training code should wrap itself in ``with training_context(): ...``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from uav_attitude_env.metrics import DEFAULT_PARAMS
from uav_attitude_env.scenario import Scenario, make_scenario

__all__ = [
    "Split",
    "SuiteEntry",
    "Suite",
    "SUITES",
    "SUITE_V1",
    "SUITE_V2",
    "get_suite",
    "training_context",
    "in_training_context",
    "check_split_allowed",
    "check_graph_allowed",
    "suite_test_seeds",
    "check_training_seeds",
    "TestSeedAccessError",
    "TRAINING_ENV_VAR",
    "RESULTS_VERSION",
    "HASH_SCHEMES",
    "task_layout",
]

Split = Literal["train", "test"]
_SPLITS = ("train", "test")

#: Environment variable set by :func:`training_context` (inherited by worker processes).
TRAINING_ENV_VAR = "UAV_ATTITUDE_TRAINING"

#: Version of the code that turns a suite's data into numbers, digested by hash scheme 2.
#: **Bump it in the commit that changes any number a fixed policy gets on a suite**: the
#: dynamics or integrator, the task kernels (observations, reward terms, clipping), the
#: communication stage, actuators and sensors, disturbance and leader models, the
#: initial-state and randomization draws, the metric definitions (metrics.py), the
#: runner's seeding or the zero/expert reference policies' laws. Then regenerate the
#: results of every scheme-2 suite (results/v2/regenerate.sh). A change that alters no
#: number (speed, refactoring, docs) keeps it. tests/test_suites.py re-runs a committed v2
#: episode, so a change of numbers without a bump fails there.
RESULTS_VERSION = 1

#: Hash schemes (:attr:`Suite.hash_scheme`): 1 is frozen for suite v1; 2 is the default.
HASH_SCHEMES = (1, 2)


class TestSeedAccessError(RuntimeError):
    """Test seeds were requested from training code (inside :func:`training_context`)."""

    __test__ = False  # not a pytest test class


def in_training_context() -> bool:
    """True inside :func:`training_context` (in this process or a parent process)."""
    return os.environ.get(TRAINING_ENV_VAR, "") not in ("", "0")


@contextlib.contextmanager
def training_context() -> Iterator[None]:
    """Mark the enclosed code (and processes it starts) as training code.

    Inside it, :meth:`Suite.seeds` with ``split="test"`` and evaluation on the test split
    raise :class:`TestSeedAccessError`. Nesting is allowed.
    """
    old = os.environ.get(TRAINING_ENV_VAR)
    os.environ[TRAINING_ENV_VAR] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(TRAINING_ENV_VAR, None)
        else:
            os.environ[TRAINING_ENV_VAR] = old


def check_split_allowed(split: str, what: str = "evaluation") -> None:
    """Raise if ``split`` is unknown, or is ``"test"`` inside :func:`training_context`."""
    if split not in _SPLITS:
        raise ValueError(f"split: must be one of {_SPLITS} (given explicitly), got {split!r}")
    if split == "test" and in_training_context():
        raise TestSeedAccessError(
            f"{what}: test seeds requested from training code (inside training_context(), "
            f"{TRAINING_ENV_VAR}=1). Training and model selection must use split='train'; "
            "test seeds are for the final evaluation only."
        )


def check_graph_allowed(family: str, what: str = "scenario") -> None:
    """Raise :class:`TestSeedAccessError` if a held-out graph family
    (:data:`uav_attitude_env.graph.TEST_GRAPH_FAMILIES`) is built inside
    :func:`training_context`: graph generalisation is scored on graphs no training saw."""
    from uav_attitude_env.graph import TEST_GRAPH_FAMILIES

    if family in TEST_GRAPH_FAMILIES and in_training_context():
        raise TestSeedAccessError(
            f"{what}: graph family {family!r} is held out for testing and was requested from "
            f"training code (inside training_context(), {TRAINING_ENV_VAR}=1); train on "
            "the families of uav_attitude_env.graph.TRAIN_GRAPH_FAMILIES")


def suite_test_seeds(seeds: Iterable[int]) -> list[int]:
    """The seeds among ``seeds`` (in order) that are test seeds of a registered suite."""
    return [s for s in seeds if any(su.is_test_seed(s) for su in SUITES.values())]


def check_training_seeds(seeds: Iterable[int], what: str = "seeds",
                         hint: str = "training uses train seeds (e.g. 0-99)") -> None:
    """The one guard of training data: ``ValueError`` if a seed is a suite test seed.

    Used by training (env copies and model selection, :mod:`uav_attitude_env.agents`) and
    by dataset generation (:func:`uav_attitude_env.data.generate.generate_native`);
    ``what`` names the argument, ``hint`` says what to do instead.
    """
    bad = suite_test_seeds(seeds)
    if bad:
        more = "…" if len(bad) > 3 else ""
        raise ValueError(f"{what} {bad[:3]}{more} are suite test seeds; {hint}")


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)


def task_layout() -> dict[str, Any]:
    """What hash scheme 2 digests of the task every suite entry runs: the default task's
    observation entries in vector order (name, width, Box bound key, who writes it), the
    communication block's entries (names and widths, for one link slot and no message:
    the block of a scenario follows from its ``communication`` field) and the reward
    terms (name, kind). The terms' default weights are not in it: the compiled terms'
    weights are the scenario's ``reward_weights``, which are. Meanings, frames and units
    are prose."""
    from uav_attitude_env.task import DEFAULT_TASK
    from uav_attitude_env.transmission import comm_entries

    def bound(b: Any) -> Any:
        return b if isinstance(b, (str, int, float)) else "function"

    return {
        "observation": [[e.name, int(e.size), bound(e.bound), e.written_by]
                        for e in DEFAULT_TASK.observation],
        "communication": [[e.name, int(e.size)] for e in comm_entries(1, 0, 1.0)],
        "reward_terms": [[t.name, t.kind] for t in DEFAULT_TASK.reward_terms],
    }


def _scenario_content(scn: Scenario) -> dict[str, Any]:
    """Hash scheme 2's view of a resolved scenario: every field, without the name (a
    label, no number depends on it). ``Scenario.to_dict`` leaves the fields added after
    suite v1 out at their defaults (so v1's scheme-1 hash stays), which would hide a
    change of those defaults; here they are always in."""
    d = scn.to_dict()
    for f in dataclasses.fields(scn):
        if f.name not in d:
            v = getattr(scn, f.name)
            d[f.name] = (v.to_dict() if hasattr(v, "to_dict") else dataclasses.asdict(v)
                         if dataclasses.is_dataclass(v) else v)
    d.pop("name")
    return d


@dataclass(frozen=True)
class SuiteEntry:
    """One evaluation condition.

    Attributes:
        name: unique id within the suite (a leaderboard column).
        scenario: scenario-table name.
        overrides: JSON overrides (see module docstring).
        train_seeds: seeds for training / tuning / model selection.
        test_seeds: seeds for the reported evaluation; disjoint from ``train_seeds``.
        core: counts toward the leaderboard's normalised score.
        sweep: ``(axis, value)`` if the entry is a point of a robustness curve, e.g.
            ``("disturbance_scale", 3.0)``.
        description: one line for the docs.
        expert: policy id whose mean ITAE is the normalised score's 1 on this entry
            (the zero policy is 0).
    """

    name: str
    scenario: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    train_seeds: tuple[int, ...] = ()
    test_seeds: tuple[int, ...] = ()
    core: bool = True
    sweep: tuple[str, float] | None = None
    description: str = ""
    expert: str = "fntsmc"

    def __post_init__(self) -> None:
        object.__setattr__(self, "train_seeds", tuple(int(s) for s in self.train_seeds))
        object.__setattr__(self, "test_seeds", tuple(int(s) for s in self.test_seeds))
        both = set(self.train_seeds) & set(self.test_seeds)
        if both:
            raise ValueError(f"suite entry {self.name!r}: seeds {sorted(both)[:5]} are in both splits")
        if not self.test_seeds:
            raise ValueError(f"suite entry {self.name!r}: no test seeds")
        # canonical JSON form of the overrides (also checks they are JSON)
        object.__setattr__(self, "overrides", json.loads(_canonical(dict(self.overrides))))

    def build(self) -> Scenario:
        """The entry's :class:`Scenario` (a family if it has a randomization)."""
        return make_scenario(self.scenario, **self.overrides)

    def definition(self) -> dict[str, Any]:
        """JSON-serialisable definition (without the resolved scenario)."""
        return {
            "name": self.name,
            "scenario": self.scenario,
            "overrides": self.overrides,
            "train_seeds": list(self.train_seeds),
            "test_seeds": list(self.test_seeds),
            "core": self.core,
            "sweep": list(self.sweep) if self.sweep else None,
            "description": self.description,
            "expert": self.expert,
        }

    def content(self) -> dict[str, Any]:
        """What hash scheme 2 digests of the entry: name (the results' key), seeds,
        ``core``, ``sweep``, ``expert`` and the resolved scenario. The recipe
        (``scenario``, ``overrides``) is not in it, its resolution is; nor is the
        description."""
        return {
            "name": self.name,
            "train_seeds": list(self.train_seeds),
            "test_seeds": list(self.test_seeds),
            "core": self.core,
            "sweep": list(self.sweep) if self.sweep else None,
            "expert": self.expert,
            "scenario": _scenario_content(self.build()),
        }


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of :class:`SuiteEntry` plus the metric parameters.

    ``hash_scheme`` says what :attr:`hash` digests (module docstring): 2 unless the suite
    is frozen on scheme 1 (v1)."""

    name: str
    entries: tuple[SuiteEntry, ...]
    metric_params: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_PARAMS))
    description: str = ""
    hash_scheme: int = 2

    def __post_init__(self) -> None:
        if isinstance(self.hash_scheme, bool) or self.hash_scheme not in HASH_SCHEMES:
            raise ValueError(f"suite {self.name!r}: hash_scheme must be one of {HASH_SCHEMES}, "
                             f"got {self.hash_scheme!r}")
        object.__setattr__(self, "entries", tuple(self.entries))
        names = [e.name for e in self.entries]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"suite {self.name!r}: duplicate entry names {dup}")
        unknown = sorted(set(self.metric_params) - set(DEFAULT_PARAMS))
        if unknown:
            raise ValueError(f"suite {self.name!r}: unknown metric params {unknown}")
        object.__setattr__(self, "metric_params", {**DEFAULT_PARAMS, **self.metric_params})

    # ------------------------------------------------------------------ access
    @property
    def entry_names(self) -> list[str]:
        return [e.name for e in self.entries]

    def entry(self, name: str) -> SuiteEntry:
        """The entry called ``name`` (``ValueError`` listing the valid names)."""
        for e in self.entries:
            if e.name == name:
                return e
        raise ValueError(f"suite {self.name!r}: no entry {name!r}; entries are {self.entry_names}")

    def seeds(self, entry: str, *, split: Split) -> tuple[int, ...]:
        """Seeds of one entry for an explicit split ("train" or "test").

        Raises:
            TestSeedAccessError: ``split="test"`` inside :func:`training_context`.
        """
        check_split_allowed(split, f"suite {self.name!r} seeds({entry!r})")
        e = self.entry(entry)
        return e.test_seeds if split == "test" else e.train_seeds

    def episodes(self, *, split: Split) -> list[tuple[SuiteEntry, int]]:
        """All ``(entry, seed)`` pairs of a split, in suite order."""
        check_split_allowed(split, f"suite {self.name!r} episodes")
        return [(e, s) for e in self.entries
                for s in (e.test_seeds if split == "test" else e.train_seeds)]

    def is_test_seed(self, seed: int, scenario: str | None = None) -> bool:
        """Whether ``seed`` is a test seed of any entry (of ``scenario`` if given)."""
        return any(int(seed) in e.test_seeds for e in self.entries
                   if scenario is None or e.scenario == scenario)

    # ------------------------------------------------------------------ hash
    def definition(self) -> dict[str, Any]:
        """JSON definition: name, metric params and entries (no resolved scenarios)."""
        return {
            "name": self.name,
            "description": self.description,
            "metric_params": dict(sorted(self.metric_params.items())),
            "entries": [e.definition() for e in self.entries],
        }

    def hash_payload(self, scheme: int | None = None) -> dict[str, Any]:
        """What :attr:`hash` digests under ``scheme`` (default: :attr:`hash_scheme`).

        Scheme 1: the definition (descriptions included) and each entry's
        ``Scenario.to_dict()``. Scheme 2: :data:`RESULTS_VERSION`, the name, the metric
        parameters, :func:`task_layout` and each entry's :meth:`SuiteEntry.content`.
        """
        scheme = self.hash_scheme if scheme is None else scheme
        if scheme == 1:
            return {
                "definition": self.definition(),
                "scenarios": {e.name: e.build().to_dict() for e in self.entries},
            }
        if scheme == 2:
            return {
                "hash_scheme": 2,
                "results_version": RESULTS_VERSION,
                "name": self.name,
                "metric_params": dict(sorted(self.metric_params.items())),
                "task": task_layout(),
                "entries": [e.content() for e in self.entries],
            }
        raise ValueError(f"hash scheme: must be one of {HASH_SCHEMES}, got {scheme!r}")

    def digest(self, scheme: int) -> str:
        """``sha256(canonical JSON of hash_payload(scheme))`` as hex."""
        return hashlib.sha256(_canonical(self.hash_payload(scheme)).encode()).hexdigest()

    @property
    def hash(self) -> str:
        """The suite's hash: :meth:`digest` under its own :attr:`hash_scheme`."""
        cached = self.__dict__.get("_hash")
        if cached is None:
            cached = self.digest(self.hash_scheme)
            object.__setattr__(self, "_hash", cached)
        return cached


# ======================================================================================
# Suite v1
# ======================================================================================

#: Seeds of v1. Train seeds start at 0 (what training code reaches for); test seeds are
#: a distinctive block far away from it.
V1_TRAIN_SEEDS = tuple(range(0, 100))
V1_TEST_SEEDS = tuple(range(100_000, 100_020))

_H = 20.0  # s: the expert settles in ~5 s (docs/spec.md (c)); 20 s leaves a 10 s steady window


def _v1_entries() -> list[SuiteEntry]:
    e: list[SuiteEntry] = []

    def add(name, scenario, overrides, *, core=True, sweep=None, description="",
            expert="fntsmc"):
        e.append(SuiteEntry(name, scenario, overrides, V1_TRAIN_SEEDS, V1_TEST_SEEDS,
                            core, sweep, description, expert))

    add("paper2022", "paper2022", {"horizon": _H},
        sweep=("disturbance_scale", 1.0),
        description="paper §4: 4 followers, ring digraph, paper disturbances, ±60° ICs")
    add("paper2022-tv", "paper2022-tv", {"horizon": _H},
        description="paper2022 with the time-varying leader ω_d = 0.1·[sin .2t, cos .2t, sin .1t]")
    add("inertia-30", "randomized", {"horizon": _H, "randomization": {"inertia_uncertainty": 0.3}},
        sweep=("inertia_uncertainty", 0.3),
        description="randomized family (graph, disturbance, ±90° ICs), true inertia ±30 % around J*")
    add("disturbance-x3", "paper2022", {"horizon": _H, "disturbance": {"scale": 3.0}},
        sweep=("disturbance_scale", 3.0), description="paper2022 with disturbances ×3")
    add("saturation-15", "paper2022", {"horizon": _H, "torque_limit": [15.0, 15.0, 15.0]},
        description="paper2022 with a 15 N·m per-axis torque limit (the expert's unconstrained peak is 50-75 N·m)")
    add("sensor-noise", "paper2022",
        {"horizon": _H, "sensor_noise": {"attitude_std": 0.003, "rate_std": 0.003}},
        description="paper2022 with Gaussian measurement noise, 3 mrad attitude, 3 mrad/s rate")
    add("random-digraph-n8", "randomized", {"horizon": _H, "num_followers": 8},
        description="8 followers on a random spanning digraph, inertia ±20 %, random disturbance")
    add("quadrotor", "quadrotor", {},
        description="Crazyflie-class quadrotors: J ≈ 1.7e-5 kg·m², 500 Hz control, 5 s",
        expert="fntsmc-quadrotor")  # the paper gains are too slow at this scale
    # the difficulty ladder for learning from scratch (not in the normalised score): each
    # rung adds one difficulty, ending at the paper2022 entry (scenario docstrings)
    for rung, what in ((1, "one follower, no disturbance, ±30° initial errors, 12 s"),
                       (2, "four followers on the paper's graph, ±60°, no disturbance, 12 s"),
                       (3, "ladder-2 plus the paper's disturbance torques, 12 s")):
        add(f"ladder-{rung}", f"ladder-{rung}", {}, core=False, description=f"ladder rung {rung}: {what}")
    # robustness curves (not in the normalised score)
    for s in (2.0, 5.0, 10.0):
        add(f"sweep-disturbance-x{s:g}", "paper2022", {"horizon": _H, "disturbance": {"scale": s}},
            core=False, sweep=("disturbance_scale", s), description=f"paper2022, disturbances ×{s:g}")
    for u in (0.0, 0.1, 0.2, 0.45):
        add(f"sweep-inertia-{round(100 * u)}", "randomized",
            {"horizon": _H, "randomization": {"inertia_uncertainty": u}},
            core=False, sweep=("inertia_uncertainty", u),
            description=f"randomized family, inertia ±{round(100 * u)} %")
    return e


SUITE_V1 = Suite(
    "v1",
    tuple(_v1_entries()),
    description="uav-attitude-env evaluation suite v1: 8 core conditions, 3 ladder rungs, 7 "
                "robustness-sweep points",
    hash_scheme=1,  # frozen: results/v1 carry this scheme's hash (docs/evaluation.md)
)

# ======================================================================================
# Suite v2: limited information and graph generalisation
# ======================================================================================

V2_TRAIN_SEEDS = tuple(range(0, 100))
V2_TEST_SEEDS = tuple(range(200_000, 200_020))

#: the held-out graphs of v2 (family, N, graph seed); docs/evaluation.md
V2_TEST_GRAPHS = (("cycle", 6, 0), ("weighted-tree", 10, 1), ("dense", 12, 2),
                  ("cycle", 16, 3))


def _v2_entries() -> list[SuiteEntry]:
    e: list[SuiteEntry] = []

    def add(name, scenario, overrides, *, core=True, sweep=None, description="",
            expert="fntsmc-do"):
        e.append(SuiteEntry(name, scenario, overrides, V2_TRAIN_SEEDS, V2_TEST_SEEDS,
                            core, sweep, description, expert))

    # one effect each, at paper scale, then all of them (docs/communication.md §6)
    for name, what in (
            ("pinned", "time-varying leader; only follower 0 hears it, the others through "
                       "the graph"),
            ("comm-delay", "time-varying leader, 50 ms on every link"),
            ("comm-loss", "time-varying leader, 20 % bursty packet loss"),
            ("switching", "pinned (time-varying leader), links alternating chain / star "
                          "every 5 s"),
            ("motor-lag", "first-order actuators, τ = 0.05 s"),
            ("sensor-delay", "own state 20 ms old"),
            ("realistic", "pinned, 30 ms links, 10 % bursty loss, τ = 0.05 s, 10 ms sensors, "
                          "sensor noise")):
        add(name, name, {"horizon": _H}, description=what)
    add("realistic-quadrotor", "realistic-quadrotor", {},
        description="Crazyflie scale: time-varying leader, pinned, 10 ms links, 10 % loss, "
                    "τ = 0.06 s, 4 ms sensors",
        expert="fntsmc-do-quadrotor")
    # graph generalisation on held-out families (broadcast leader, perfect links)
    for fam, n, gs in V2_TEST_GRAPHS:
        add(f"graph-{fam}-n{n}", "graph",
            {"horizon": _H, "family": fam, "num_followers": n, "graph_seed": gs},
            description=f"held-out graph family {fam!r}, N = {n} (graph seed {gs})")
    # robustness curves (not in the score), pinned access so the links matter
    pin = {"leader_access": "pinned", "message_dim": 10}
    for d in (0.02, 0.1, 0.2):
        add(f"sweep-delay-{round(1000 * d)}ms", "pinned",
            {"horizon": _H, "communication": {**pin, "delay": d}}, core=False,
            sweep=("delay", d), description=f"pinned, {round(1000 * d)} ms on every link")
    for p in (0.1, 0.3, 0.5):
        add(f"sweep-loss-{round(100 * p)}", "pinned",
            {"horizon": _H, "communication": {**pin, "loss": p}}, core=False,
            sweep=("loss", p), description=f"pinned, {round(100 * p)} % Bernoulli loss")
    for tau in (0.02, 0.1, 0.2):
        add(f"sweep-motor-{round(1000 * tau)}ms", "motor-lag",
            {"horizon": _H, "actuator": {"time_constant": tau}}, core=False,
            sweep=("time_constant", tau), description=f"motor time constant {tau:g} s")
    for n in (2, 8, 16):
        add(f"sweep-n{n}", "pinned", {"horizon": _H, "num_followers": n}, core=False,
            sweep=("num_followers", float(n)), description=f"pinned on the ring, N = {n}")
    return e


SUITE_V2 = Suite(
    "v2",
    tuple(_v2_entries()),
    description="uav-attitude-env evaluation suite v2: limited information (pinned leader, "
                "link delay and loss, switching, motor lag, sensor delay, realistic at two "
                "scales) and held-out graph families, plus delay/loss/motor/N sweeps",
)

#: Registered suites by name.
SUITES: dict[str, Suite] = {"v1": SUITE_V1, "v2": SUITE_V2}


def get_suite(suite: str | Suite) -> Suite:
    """A registered suite by name (or the suite itself)."""
    if isinstance(suite, Suite):
        return suite
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; registered suites are {sorted(SUITES)}")
    return SUITES[suite]
