"""D4RL-style dataset tiers and the normalised score, on the core entries of suites v1 and v2.

=================  ========================================================================
tier               policy that generates the episodes (of the entry's expert: ``fntsmc``,
                   ``fntsmc-quadrotor`` on v1's ``quadrotor``; ``fntsmc-do``,
                   ``fntsmc-do-quadrotor`` on v2's ``realistic-quadrotor``)
=================  ========================================================================
``random``         the registered ``random`` policy (torques uniform in ±torque limit)
``expert``         the entry's expert
``medium``         the expert, degraded: at every step each follower's torque is replaced,
                   with probability ε (:data:`TIER_SETTINGS`: 0.92 on v1, 0.93 on v2; 0.8
                   and 0.57 on the quadrotor-scale entries), by a uniform random torque
                   (ε-random expert); ε tuned so that the normalised score is about a third
                   of the expert's (D4RL's medium)
``medium-replay``  what a learner's replay buffer holds on its way to medium: each episode
                   draws its own ε uniformly in [ε_medium, 1] (from random to medium)
``medium-expert``  half medium, half expert episodes (D4RL concatenates the two datasets):
                   even seeds expert, odd seeds medium
=================  ========================================================================

The random draws of a degraded expert come from a generator seeded by the episode's seed,
so datasets are reproducible. The expert is told the torque actually applied
(:meth:`~uav_attitude_env.policy.Policy.correct_applied_torque`), so its disturbance
observer stays a valid estimator and the degradation is only the random replacement. On
suite v2 only the torque is replaced: the follower's messages (its leader estimate, for
its neighbours' observers) are the expert's own.

**Normalised score** (D4RL): ``100 · (R − R_random) / (R_expert − R_random)`` with ``R``
the mean episode return (:func:`uav_attitude_env.metrics` ``episode_return``: the sum of
rewards over steps, averaged over followers), ``R_random`` the ``random`` policy's and
``R_expert`` the expert's mean return on the entry's test seeds. Two sources
(:func:`references`):

* ``"files"`` (default): the suite's packaged reference results,
  ``evaluation/references/<suite>/<expert>.json`` and ``data/references/random-<suite>.json``
  (written from ``results/<suite>/random.json`` by :func:`write_random_reference`). Each
  file records the hash of the suite it was computed on; a file whose hash is not the
  suite's current :attr:`~uav_attitude_env.suites.Suite.hash` is refused
  (:class:`StaleReferenceError`), so a score never uses references of another definition.
* ``"recompute"``: both policies are evaluated now on the entry's test seeds with the
  suite's evaluation runner (:func:`uav_attitude_env.evaluation.runner.evaluate`).

Either way the card records the two returns, their source, the suite hash and (for
files) each file's sha256. Dataset episodes use training seeds, so a tier's score is an
estimate on other seeds of the same entry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import make_policy

__all__ = ["TIERS", "TierSettings", "TIER_SETTINGS", "MEDIUM_EPSILON", "TIER_SCORE_RANGES",
           "TIER_DOC", "EpsilonExpert", "tier_policy", "tier_doc", "core_entries",
           "tier_entries", "suite_of_entry", "StaleReferenceError", "references",
           "reference_returns", "write_random_reference", "normalized_score", "episode_return"]

TIERS = ("random", "medium", "expert", "medium-replay", "medium-expert")


@dataclass(frozen=True)
class TierSettings:
    """How the tiers of one suite are made and what they score.

    Attributes:
        medium_epsilon: probability per step and follower that the medium tier's expert
            torque is replaced by a uniform random one.
        score_ranges: the normalised-score range each tier's episodes fall in on average
            on ``tuned_on`` (tested).
        tuned_on: the entry ε was tuned on.
        entry_epsilon: the entries with their own ε (the quadrotor-scale ones: at a 4×
            faster time scale a random torque undoes more of the expert's work per step).
    """

    medium_epsilon: float
    score_ranges: Mapping[str, tuple[float, float]]
    tuned_on: str
    entry_epsilon: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, v in (("medium_epsilon", self.medium_epsilon), *self.entry_epsilon.items()):
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"TierSettings {name}: ε = {v}, expected a value in [0, 1]")
        if set(self.score_ranges) != set(TIERS):
            raise ValueError(f"score_ranges: keys {sorted(self.score_ranges)}, expected {TIERS}")

    def epsilon(self, entry: str | None = None) -> float:
        """The medium ε on ``entry`` (default: the suite's)."""
        return float(self.entry_epsilon.get(entry, self.medium_epsilon))


#: per suite (docs/datasets.md: how ε was tuned)
TIER_SETTINGS = {
    "v1": TierSettings(0.92, {"random": (-15.0, 15.0), "medium": (20.0, 45.0),
                              "expert": (85.0, 115.0), "medium-replay": (0.0, 40.0),
                              "medium-expert": (55.0, 80.0)}, "paper2022", {"quadrotor": 0.8}),
    "v2": TierSettings(0.93, {"random": (-15.0, 15.0), "medium": (20.0, 45.0),
                              "expert": (85.0, 115.0), "medium-replay": (0.0, 40.0),
                              "medium-expert": (55.0, 80.0)}, "pinned",
                       {"realistic-quadrotor": 0.57}),
}
#: suite v1's medium ε and score ranges (the names of the first tiers release)
MEDIUM_EPSILON = TIER_SETTINGS["v1"].medium_epsilon
TIER_SCORE_RANGES = TIER_SETTINGS["v1"].score_ranges


def tier_doc(tier: str, suite: str = "v1", entry: str | None = None) -> str:
    """One line: how ``tier``'s policy is made on ``suite``'s ``entry`` (dataset cards)."""
    eps = TIER_SETTINGS[suite].epsilon(entry)
    expert = {"v1": "FNTSMC+NDO", "v2": "FNTSMC+NDO behind the distributed leader observer, "
              "fntsmc-do"}[suite]
    keep = "; the messages stay the expert's" if suite != "v1" else ""
    return {
        "random": "the registered 'random' policy: torques uniform in ±torque limit",
        "expert": f"the entry's expert ({expert})",
        "medium": f"the expert with each follower's torque replaced, with probability "
                  f"{eps} per step, by a uniform random torque{keep}",
        "medium-replay": f"ε-random experts with ε uniform in [{eps}, 1] per episode "
                         f"(random → medium, as a learner's replay buffer){keep}",
        "medium-expert": "even seeds the expert, odd seeds the medium policy (half each)",
    }[tier]


#: suite v1's lines (:func:`tier_doc`)
TIER_DOC = {t: tier_doc(t) for t in TIERS}
_RNG_TAG = 0x71E5  # separates the degradation's stream from the env's for the same seed
_REFS = Path(__file__).with_name("references")


class EpsilonExpert(Policy):
    """An expert whose torque, per step and follower, is replaced with probability ε by a
    uniform random torque in ±torque limit (see the module docstring).

    Args:
        expert: registered policy name of the expert.
        epsilon: fixed ε in [0, 1], or ``None`` for a schedule.
        schedule: ``"replay"`` (ε uniform in [``low``, 1] per episode) or ``"mixed"``
            (ε = 0 for even seeds, ``low`` for odd seeds).
        low: the schedule's medium ε.
        tier: the tier name recorded in :meth:`config`.
    """

    def __init__(self, expert: str = "fntsmc", epsilon: float | None = MEDIUM_EPSILON,
                 schedule: str | None = None, low: float = MEDIUM_EPSILON,
                 tier: str = "medium", nominal: Any = None) -> None:
        super().__init__(nominal)
        if (epsilon is None) == (schedule is None):
            raise ValueError("EpsilonExpert: give exactly one of epsilon and schedule")
        if schedule not in (None, "replay", "mixed"):
            raise ValueError(f"EpsilonExpert: schedule {schedule!r}, expected 'replay' or 'mixed'")
        for name, v in (("epsilon", epsilon), ("low", low)):
            if v is not None and not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"EpsilonExpert: {name} = {v}, expected a value in [0, 1]")
        self.expert_name, self.epsilon, self.schedule, self.low = expert, epsilon, schedule, low
        self.tier = tier
        self.expert = make_policy(expert, nominal)
        self.policy_id = f"{self.expert.policy_id}-{tier}"

    def config(self) -> dict[str, Any]:
        """The expert's configuration and the degradation."""
        return {"policy": "epsilon-expert", "tier": self.tier, "expert": self.expert.config(),
                "epsilon": self.epsilon, "schedule": self.schedule, "low": self.low}

    def _episode_eps(self, seed: int | None, rng: np.random.Generator) -> float:
        if self.schedule == "replay":
            return float(rng.uniform(self.low, 1.0))
        if self.schedule == "mixed":
            return 0.0 if seed is not None and seed % 2 == 0 else float(self.low)
        return float(self.epsilon)

    def _episode(self, seed: int | None) -> tuple[np.random.Generator, float]:
        rng = np.random.default_rng([_RNG_TAG, -1 if seed is None else int(seed)])
        return rng, self._episode_eps(seed, rng)

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        seeds = list(seeds) if seeds is not None else [None] * len(nominals)
        self.expert.reset_batch(nominals, seeds)
        self._rngs, self._eps = (list(x) for x in zip(*(self._episode(s) for s in seeds)))
        self._lims = [np.asarray(n.torque_limit, dtype=np.float64) for n in nominals]

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        idx = np.flatnonzero(np.asarray(mask, dtype=bool))
        self.expert.reset_envs(mask, nominals, seeds)
        seeds = list(seeds) if seeds is not None else [None] * len(idx)
        noms = list(nominals) if nominals is not None else [None] * len(idx)
        for k, b in enumerate(idx):
            self._rngs[b], self._eps[b] = self._episode(seeds[k])
            if noms[k] is not None:
                self._lims[b] = np.asarray(noms[k].torque_limit, dtype=np.float64)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        u = np.array(self.expert.act_batch(obs), dtype=np.float64)  # (B, N, 3 + M)
        B, N = u.shape[:2]
        delta = np.zeros((B, N, 3))
        for b in range(B):
            rng, lim = self._rngs[b], self._lims[b]
            replace = rng.random(N) < self._eps[b]
            rand = rng.uniform(-lim, lim, (N, 3))
            if replace.any():  # the torque only: messages (columns 3:) stay the expert's
                own = np.clip(u[b, :, :3], -lim, lim)
                u[b, replace, :3] = rand[replace]
                delta[b] = np.clip(u[b, :, :3], -lim, lim) - own
        if np.any(delta):
            self.expert.correct_applied_torque(delta)
        return u

    def correct_applied_torque(self, delta: NDArray) -> None:
        """The env's own clipping, forwarded to the expert's observer."""
        self.expert.correct_applied_torque(delta)

    def internals_batch(self) -> dict[str, NDArray]:
        """The expert's internals."""
        return self.expert.internals_batch()


def tier_policy(tier: str, expert: str = "fntsmc", suite: str = "v1",
                entry: str | None = None) -> str | Policy:
    """The policy of ``tier`` with ``expert`` and the ε of ``suite``'s ``entry`` (a
    registered name, or an :class:`EpsilonExpert`).

    Raises:
        ValueError: unknown tier or suite.
    """
    if suite not in TIER_SETTINGS:
        raise ValueError(f"suite {suite!r}: tiers exist for suites {list(TIER_SETTINGS)}")
    eps = TIER_SETTINGS[suite].epsilon(entry)
    if tier == "random":
        return "random"
    if tier == "expert":
        return expert
    if tier == "medium":
        return EpsilonExpert(expert, eps, low=eps, tier=tier)
    if tier == "medium-replay":
        return EpsilonExpert(expert, None, "replay", eps, tier=tier)
    if tier == "medium-expert":
        return EpsilonExpert(expert, None, "mixed", eps, tier=tier)
    raise ValueError(f"unknown tier {tier!r}; tiers are {list(TIERS)}")


def core_entries(suite: str = "v1") -> list[str]:
    """Names of the suite's core entries (those with a normalised score)."""
    from uav_attitude_env.suites import get_suite

    return [e.name for e in get_suite(suite).entries if e.core]


def tier_entries(suite: str = "v1") -> list[str]:
    """The core entries that have tiers: all but those on a graph family held out for
    testing (:data:`uav_attitude_env.graph.TEST_GRAPH_FAMILIES`; no training data is made
    on graphs the suite scores generalisation on)."""
    from uav_attitude_env.graph import TEST_GRAPH_FAMILIES
    from uav_attitude_env.suites import get_suite

    return [e.name for e in get_suite(suite).entries
            if e.core and e.overrides.get("family") not in TEST_GRAPH_FAMILIES]


def suite_of_entry(entry: str) -> str:
    """The suite (``v1`` first) whose tier entries include ``entry``.

    Raises:
        ValueError: no suite has tiers on ``entry``.
    """
    for su in TIER_SETTINGS:
        if entry in tier_entries(su):
            return su
    raise ValueError(f"entry {entry!r}: not a tier entry of any suite; "
                     + "; ".join(f"suite {su}: {', '.join(tier_entries(su))}"
                                 for su in TIER_SETTINGS))


class StaleReferenceError(ValueError):
    """A reference result was computed on another definition of the suite (its hash)."""


def _reference_file(path: Path, suite: Any) -> dict[str, Any]:
    """A reference file's JSON, refused unless it was made on ``suite``'s current hash."""
    from uav_attitude_env.io import read_json

    d = read_json(path)
    meta = d.get("suite")
    name, h = (meta.get("name"), meta.get("hash")) if isinstance(meta, dict) else \
        (meta, d.get("suite_hash"))
    if name != suite.name or h != suite.hash:
        raise StaleReferenceError(
            f"{path}: made for suite {name} {str(h)[:12]}…, the suite is now {suite.name} "
            f"{suite.hash[:12]}…: the references are stale. Regenerate them "
            f"(results/{suite.name}/regenerate.sh, then write_random_reference), or use "
            "references='recompute' (generate-data --references recompute)")
    return d


def _shown(p: Path) -> str:
    """A packaged file's path from the package (``uav_attitude_env/...``), else as given."""
    root = Path(__file__).resolve().parents[1]
    try:
        return f"{root.name}/{p.resolve().relative_to(root).as_posix()}"
    except ValueError:
        return str(p)


def references(entry: str, suite: str = "v1", source: str = "files", *,
               progress: bool = False, workers: int = 1) -> dict[str, Any]:
    """The normalised score's 0 and 100 on ``entry``: ``{"random", "expert"}`` mean
    test-seed episode returns, with ``source``, ``suite``, ``suite_hash``, ``expert_policy`` and
    (files) ``files`` ``[{"path", "sha256"}]`` (module docstring).

    Raises:
        ValueError: not a core entry of the suite, or unknown source.
        StaleReferenceError: ``source="files"`` and a file was made on another suite hash.
    """
    from uav_attitude_env.evaluation.leaderboard import REFERENCES_DIR
    from uav_attitude_env.io import file_sha256
    from uav_attitude_env.suites import get_suite

    s = get_suite(suite)
    if entry not in core_entries(suite):
        raise ValueError(f"entry {entry!r}: not a core entry of suite {suite!r}; core entries "
                         f"are {core_entries(suite)}")
    expert = s.entry(entry).expert
    out: dict[str, Any] = {"suite": s.name, "suite_hash": s.hash, "entry": entry,
                           "expert_policy": expert, "source": source}
    if source == "files":
        rnd_p, exp_p = _REFS / f"random-{s.name}.json", REFERENCES_DIR / s.name / f"{expert}.json"
        if not rnd_p.is_file():
            raise StaleReferenceError(f"{rnd_p}: no random reference for suite {s.name}; "
                                      "write it with write_random_reference, or use "
                                      "references='recompute'")
        rnd, ref = _reference_file(rnd_p, s), _reference_file(exp_p, s)
        if entry not in rnd["episode_return"] or entry not in ref["entries"]:
            raise ValueError(f"entry {entry!r}: no reference in {rnd_p.name} or {exp_p.name}")
        out.update(random=float(rnd["episode_return"][entry]),
                   expert=float(ref["entries"][entry]["metrics"]["episode_return"]["mean"]),
                   files=[{"path": _shown(p), "sha256": file_sha256(p)} for p in (rnd_p, exp_p)])
    elif source == "recompute":
        from uav_attitude_env.evaluation.runner import evaluate

        for key, pol in (("random", "random"), ("expert", expert)):
            res = evaluate(pol, s, split="test", entries=[entry], progress=progress,
                           batch=len(s.entry(entry).test_seeds), workers=workers)
            out[key] = float(res["entries"][entry]["metrics"]["episode_return"]["mean"])
        out["seeds"] = "the entry's test seeds"
    else:
        raise ValueError(f"references source {source!r}: expected 'files' or 'recompute'")
    return out


def reference_returns(entry: str, suite: str = "v1") -> tuple[float, float]:
    """``(R_random, R_expert)`` from the suite's packaged reference files (hash-checked)."""
    r = references(entry, suite)
    return r["random"], r["expert"]


def write_random_reference(result: str | Path, out: str | Path | None = None) -> Path:
    """Write ``data/references/random-<suite>.json`` (or ``out``) from a complete
    ``random`` result on the test split (``results/<suite>/random.json``): the mean
    episode return of every core entry evaluated (at least the :func:`tier_entries`),
    with the suite's name and hash.

    Raises:
        ValueError: not the random policy, not the test split, a core entry missing, or
            the result's suite hash is not the suite's current one.
    """
    from uav_attitude_env.io import read_json, write_json
    from uav_attitude_env.suites import get_suite

    d = read_json(result)
    name = d["suite"]["name"]
    s = get_suite(name)
    _reference_file(Path(result), s)
    if d["policy"]["policy_id"] != "random" or d["suite"]["split"] != "test":
        raise ValueError(f"{result}: a result of policy {d['policy']['policy_id']!r} on split "
                         f"{d['suite']['split']!r}; expected 'random' on 'test'")
    missing = [e for e in tier_entries(name) if e not in d["entries"]]
    if missing:
        raise ValueError(f"{result}: tier entries {missing} were not evaluated")
    out = Path(out) if out is not None else _REFS / f"random-{name}.json"
    return write_json(out, {
        "about": f"mean episode_return of the registered 'random' policy on the test seeds "
                 f"of each core entry of suite {name} evaluated (its result on the test "
                 f"split, as results/{name}/random.json holds it; suite hash {s.hash}); the "
                 "0 of the D4RL normalised score (uav_attitude_env.data.tiers)",
        "suite": name, "suite_hash": s.hash, "policy_id": "random",
        "episode_return": {e: d["entries"][e]["metrics"]["episode_return"]["mean"]
                           for e in core_entries(name) if e in d["entries"]},
    })


def normalized_score(ret: float | NDArray, entry: str, suite: str = "v1",
                     refs: Mapping[str, Any] | None = None) -> float | NDArray:
    """D4RL's ``100 · (R − R_random) / (R_expert − R_random)`` on ``entry`` (``refs``:
    a :func:`references` record; default the suite's packaged files)."""
    refs = refs if refs is not None else references(entry, suite)
    r0, r1 = refs["random"], refs["expert"]
    return 100.0 * (np.asarray(ret, dtype=np.float64) - r0) / (r1 - r0)


def episode_return(rewards: NDArray) -> float:
    """The suite's ``episode_return`` of one episode's rewards ``(T, N)``: the sum over
    steps, averaged over followers (computed in float64)."""
    r = np.asarray(rewards, dtype=np.float64)
    return float(r.sum() / max(1, r.shape[1]))
