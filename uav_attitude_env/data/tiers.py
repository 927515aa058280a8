"""D4RL-style dataset tiers and the normalised score.

=================  ========================================================================
tier               policy that generates the episodes (of the entry's expert, ``fntsmc``;
                   ``fntsmc-quadrotor`` on the ``quadrotor`` entry)
=================  ========================================================================
``random``         the registered ``random`` policy (torques uniform in ±torque limit)
``expert``         the entry's expert
``medium``         the expert, degraded: at every step each follower's torque is replaced,
                   with probability :data:`MEDIUM_EPSILON`, by a uniform random torque
                   (ε-random expert); tuned so that the normalised score is about a third
                   of the expert's (D4RL's medium)
``medium-replay``  what a learner's replay buffer holds on its way to medium: each episode
                   draws its own ε uniformly in [:data:`MEDIUM_EPSILON`, 1] (from random to
                   medium)
``medium-expert``  half medium, half expert episodes (D4RL concatenates the two datasets):
                   even seeds expert, odd seeds medium
=================  ========================================================================

The random draws of a degraded expert come from a generator seeded by the episode's seed,
so datasets are reproducible. The expert is told the torque actually applied
(:meth:`~uav_attitude_env.policy.Policy.correct_applied_torque`), so its disturbance
observer stays a valid estimator and the degradation is only the random replacement.

**Normalised score** (D4RL): ``100 · (R − R_random) / (R_expert − R_random)`` with ``R``
the mean episode return (:func:`uav_attitude_env.metrics` ``episode_return``: the sum of
rewards over steps, averaged over followers), ``R_random`` the ``random`` policy's and
``R_expert`` the expert's mean return on the entry's test seeds: the suite's packaged
reference results (``evaluation/references/v1/<expert>.json`` and
``data/references/random-v1.json``). Dataset episodes use training seeds, so a tier's
score is an estimate on other seeds of the same entry.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import make_policy

__all__ = ["TIERS", "MEDIUM_EPSILON", "TIER_SCORE_RANGES", "TIER_DOC", "EpsilonExpert", "tier_policy",
           "core_entries", "reference_returns", "normalized_score", "episode_return"]

TIERS = ("random", "medium", "expert", "medium-replay", "medium-expert")
#: probability per step and follower that the medium tier's expert torque is replaced
MEDIUM_EPSILON = 0.92
#: the normalised-score range each tier's episodes must fall in on average (tested)
TIER_SCORE_RANGES = {"random": (-15.0, 15.0), "medium": (20.0, 45.0), "expert": (85.0, 115.0),
                     "medium-replay": (0.0, 40.0), "medium-expert": (55.0, 80.0)}
#: one line per tier: how its policy is made (dataset cards)
TIER_DOC = {
    "random": "the registered 'random' policy: torques uniform in ±torque limit",
    "expert": "the entry's expert (FNTSMC+NDO)",
    "medium": f"the expert with each follower's torque replaced, with probability "
              f"{MEDIUM_EPSILON} per step, by a uniform random torque",
    "medium-replay": f"ε-random experts with ε uniform in [{MEDIUM_EPSILON}, 1] per episode "
                     "(random → medium, as a learner's replay buffer)",
    "medium-expert": "even seeds the expert, odd seeds the medium policy (half each)",
}
_RNG_TAG = 0x71E5  # separates the degradation's stream from the env's for the same seed
_RANDOM_REF = Path(__file__).with_name("references") / "random-v1.json"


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
        u = np.array(self.expert.act_batch(obs), dtype=np.float64)
        B, N = u.shape[:2]
        delta = np.zeros_like(u)
        for b in range(B):
            rng, lim = self._rngs[b], self._lims[b]
            replace = rng.random(N) < self._eps[b]
            rand = rng.uniform(-lim, lim, (N, 3))
            if replace.any():
                own = np.clip(u[b], -lim, lim)
                u[b, replace] = rand[replace]
                delta[b] = np.clip(u[b], -lim, lim) - own
        if np.any(delta):
            self.expert.correct_applied_torque(delta)
        return u

    def correct_applied_torque(self, delta: NDArray) -> None:
        """The env's own clipping, forwarded to the expert's observer."""
        self.expert.correct_applied_torque(delta)

    def internals_batch(self) -> dict[str, NDArray]:
        """The expert's internals."""
        return self.expert.internals_batch()


def tier_policy(tier: str, expert: str = "fntsmc") -> str | Policy:
    """The policy of ``tier`` (a registered name, or an :class:`EpsilonExpert`).

    Raises:
        ValueError: unknown tier.
    """
    if tier == "random":
        return "random"
    if tier == "expert":
        return expert
    if tier == "medium":
        return EpsilonExpert(expert, MEDIUM_EPSILON, tier=tier)
    if tier == "medium-replay":
        return EpsilonExpert(expert, None, "replay", MEDIUM_EPSILON, tier=tier)
    if tier == "medium-expert":
        return EpsilonExpert(expert, None, "mixed", MEDIUM_EPSILON, tier=tier)
    raise ValueError(f"unknown tier {tier!r}; tiers are {list(TIERS)}")


def core_entries(suite: str = "v1") -> list[str]:
    """Names of the suite's core entries (those with tiers and scores)."""
    from uav_attitude_env.suites import get_suite

    return [e.name for e in get_suite(suite).entries if e.core]


def reference_returns(entry: str, suite: str = "v1") -> tuple[float, float]:
    """``(R_random, R_expert)``: mean test-seed episode returns of the suite's references.

    Raises:
        ValueError: not a core entry of the suite, or no packaged reference.
    """
    from uav_attitude_env.evaluation.leaderboard import REFERENCES_DIR
    from uav_attitude_env.suites import get_suite

    s = get_suite(suite)
    if entry not in core_entries(suite):
        raise ValueError(f"entry {entry!r}: not a core entry of suite {suite!r}; core entries "
                         f"are {core_entries(suite)}")
    rnd = json.loads(_RANDOM_REF.read_text())
    if rnd["suite"] != s.name or rnd["suite_hash"] != s.hash:
        raise ValueError(f"{_RANDOM_REF}: made for suite {rnd['suite']} {rnd['suite_hash'][:12]}…,"
                         f" not {s.name} {s.hash[:12]}…")
    expert = s.entry(entry).expert
    ref = json.loads((REFERENCES_DIR / s.name / f"{expert}.json").read_text())
    return (float(rnd["episode_return"][entry]),
            float(ref["entries"][entry]["metrics"]["episode_return"]["mean"]))


def normalized_score(ret: float | NDArray, entry: str, suite: str = "v1") -> float | NDArray:
    """D4RL's ``100 · (R − R_random) / (R_expert − R_random)`` on ``entry``."""
    r0, r1 = reference_returns(entry, suite)
    return 100.0 * (np.asarray(ret, dtype=np.float64) - r0) / (r1 - r0)


def episode_return(rewards: NDArray) -> float:
    """The suite's ``episode_return`` of one episode's rewards ``(T, N)``: the sum over
    steps, averaged over followers (computed in float64)."""
    r = np.asarray(rewards, dtype=np.float64)
    return float(r.sum() / max(1, r.shape[1]))
