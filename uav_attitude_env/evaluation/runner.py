"""Evaluate any policy on a suite: parallel episodes, metrics, bootstrap CIs, JSON result.

POLICY specs (:func:`resolve_policy`):

* a registered policy name (``fntsmc``, ``rfc-a``, ``pd``, ``zero``, ``random`` …, see
  :mod:`uav_attitude_env.registry`);
* an import path ``package.module:attr`` where ``attr`` is a :class:`Policy` subclass, a
  :class:`Policy` instance or a factory returning one (called with no arguments);
* a saved agent, loaded by an installed agent loader (:func:`registry.load_agent`).

Every episode gets a fresh policy from the factory, reset with the episode seed, so the
numbers do not depend on how episodes are scheduled across worker processes.
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.io import to_jsonable, write_json
from uav_attitude_env.metrics import episode_metrics
from uav_attitude_env.parallel import run_jobs
from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import PolicySpec, resolve_policy
from uav_attitude_env.suites import Suite, check_split_allowed, get_suite

__all__ = [
    "RESULT_FORMAT",
    "bootstrap_ci",
    "evaluate",
    "write_result",
]

#: ``format`` field of result files.
RESULT_FORMAT = "uav-attitude-eval-result/1"

# ======================================================================================
# Statistics
# ======================================================================================


def bootstrap_ci(values: Sequence[float], n_resamples: int = 2000, level: float = 0.95,
                 seed: int = 0) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap CI over seeds, deterministic for a given ``seed``.

    Args:
        values: per-seed values.
        n_resamples: bootstrap resamples B.
        level: confidence level.
        seed: seed of the resampling generator.

    Returns:
        ``(mean, low, high)``; ``low = high = mean`` for a single value.
    """
    v = np.asarray(values, dtype=np.float64)
    mean = float(v.mean())
    if v.size < 2:
        return mean, mean, mean
    means = v[_resample_index(v.size, int(n_resamples), seed)].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return mean, float(lo), float(hi)


@functools.lru_cache(maxsize=8)
def _resample_index(size: int, n_resamples: int, seed: int) -> NDArray[np.int64]:
    """The ``(n_resamples, size)`` resample indices of :func:`bootstrap_ci`: one draw of
    its generator, shared by every metric of an entry (read-only)."""
    idx = np.random.default_rng(seed).integers(0, size, size=(n_resamples, size))
    idx.flags.writeable = False
    return idx


# ======================================================================================
# Episode execution
# ======================================================================================

#: what :func:`episode_metrics` needs from a rollout
METRIC_RECORD = ("attitude_error_deg", "torque", "rewards", "attitude", "angular_velocity",
                 "lumped_disturbance", "saturated", "internals")
#: the policy internals it reads (the observer's estimate, for ``observer_error``)
METRIC_INTERNALS = ("dM_hat",)

_SCENARIOS: dict[tuple[str, int], Any] = {}  # per-process cache of built entry scenarios


def episodes_job(context: tuple[Suite, PolicySpec, int | None],
                 job: tuple[int, list[int]]
                  ) -> list[tuple[int, int, dict[str, float], int]]:
    """The seeds of one entry in one batched rollout, as ``(entry, seed, metrics, steps)``
    rows, ``steps`` the control steps the episode ran (each episode bit-identical to a
    single-env one: the numbers do not depend on batching, workers or backend)."""
    from uav_attitude_env.rollout import rollout_batched

    suite, factory, max_steps = context
    ei, seeds = job
    key = (suite.hash, ei)
    if key not in _SCENARIOS:
        _SCENARIOS[key] = suite.entries[ei].build()
    trajs = rollout_batched(_SCENARIOS[key], factory(), list(seeds), max_steps=max_steps,
                            record=METRIC_RECORD, internals=METRIC_INTERNALS)
    return [(ei, sd, episode_metrics(tr, dict(suite.metric_params)), tr.num_steps)
            for sd, tr in zip(seeds, trajs)]


def refusal(entry: Any, factory: PolicySpec, seed: int) -> str | None:
    """Why the policy cannot run on ``entry`` (its ``ValueError`` at reset or on the first
    observation, e.g. a centralised law under limited links or an agent trained for another
    N), or None if it can. Decided before any episode runs (docs/evaluation.md)."""
    from uav_attitude_env.batched import BatchedCoopAttitude

    env = BatchedCoopAttitude(entry.build(), 1, autoreset=False)
    obs, _ = env.reset(seed=[seed])
    try:
        pol = factory()
        pol.reset_batch(env.nominal_models(), [seed])
        pol.act_batch(obs)
    except ValueError as e:
        return str(e).splitlines()[0] if str(e) else type(e).__name__
    return None


def start_method_for(factory: PolicySpec) -> str | None:
    """``spawn`` for saved agents (torch may already run threads in the parent, and forking
    those can deadlock), else the default (fork: fast, carries in-memory policies)."""
    return "spawn" if factory.kind == "agent" else None


def evaluate(
    policy: str | Policy | Callable[[], Policy] | PolicySpec,
    suite: str | Suite = "v1",
    *,
    split: str,
    workers: int = 1,
    entries: Sequence[str] | None = None,
    progress: bool = True,
    max_steps: int | None = None,
    bootstrap_resamples: int = 2000,
    bootstrap_seed: int = 0,
    batch: int = 1,
    start_method: str | None = None,
    backend: str = "local",
    address: str | None = None,
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """Run ``policy`` on every (entry, seed) of a split and aggregate the metrics.

    Args:
        policy: POLICY spec (see module docstring), instance or factory.
        suite: a registered suite name or a :class:`Suite`.
        split: ``"train"`` or ``"test"`` (keyword, required: no silent default).
        workers: worker processes (1 runs in this process).
        entries: restrict to these entry names (the result records which ran).
        progress: show a tqdm progress bar on stderr.
        max_steps: cut episodes short (tests only; recorded in the result).
        bootstrap_resamples, bootstrap_seed: the CI's resampling.
        batch: seeds of one entry simulated together in a batched env
            (:func:`uav_attitude_env.rollout.rollout_batched`; bit-identical to one at a
            time, several times faster).
        start_method: worker start method (default: :func:`start_method_for`).
        backend, address: the parallel backend (:func:`uav_attitude_env.parallel.run_jobs`).
        trust_pickle: let the agent loader unpickle an SB3 ``model.zip`` (trusted files).

    Returns:
        The result dict (what :func:`write_result` writes).

    Raises:
        TestSeedAccessError: ``split="test"`` inside ``training_context()``.
    """
    check_split_allowed(split, "evaluate()")
    s = get_suite(suite)
    factory = resolve_policy(policy, **({"trust_pickle": True} if trust_pickle else {}))
    names = list(entries) if entries is not None else s.entry_names
    for n in names:
        s.entry(n)  # raises naming the entry
    # entries the policy cannot run on are recorded with the reason, not run
    refused = {}
    for n in names:
        why = refusal(s.entry(n), factory, s.seeds(n, split=split)[0])
        if why is not None:
            refused[n] = why
            if progress:
                print(f"evaluate: {factory.spec} refuses entry {n!r}: {why}", file=sys.stderr)
    names = [n for n in names if n not in refused]
    index = {e.name: i for i, e in enumerate(s.entries)}
    bs = max(1, int(batch))
    jobs = []
    for n in names:
        sd = list(s.seeds(n, split=split))
        jobs += [(index[n], sd[j:j + bs]) for j in range(0, len(sd), bs)]
    n_episodes = sum(len(t[1]) for t in jobs)
    t0 = time.perf_counter()
    rows = run_jobs(episodes_job, jobs, (s, factory, max_steps), workers=workers,
                     progress=progress, desc=f"evaluate {factory.spec} on {s.name}/{split}",
                     unit="ep", weight=lambda t: len(t[1]),
                     describe=lambda t: f"entry {s.entries[t[0]].name!r} seeds {t[1]}",
                     start_method=start_method or start_method_for(factory),
                     backend=backend, address=address)
    results = {(ei, seed): m for chunk in rows for ei, seed, m, _ in chunk}
    steps = {(ei, seed): n for chunk in rows for ei, seed, _, n in chunk}
    wall = time.perf_counter() - t0

    from uav_attitude_env import __version__

    out_entries: dict[str, Any] = {}
    for n in names:
        e = s.entry(n)
        seeds = list(s.seeds(n, split=split))
        per = [results[(index[n], sd)] for sd in seeds]
        keys = [k for k in per[0] if all(k in p for p in per)]
        per_seed = {k: [float(p[k]) for p in per] for k in keys}
        metrics = {}
        for k, vals in per_seed.items():
            mean, lo, hi = bootstrap_ci(vals, bootstrap_resamples, 0.95, bootstrap_seed)
            metrics[k] = {"mean": mean, "ci95": [lo, hi], "n": len(vals)}
        out_entries[n] = {
            "scenario": e.scenario, "overrides": e.overrides, "core": e.core,
            "sweep": list(e.sweep) if e.sweep else None,
            "seeds": seeds, "metrics": metrics, "per_seed": per_seed,
            # what ran, for the leaderboard's checks (scoring.verify_result)
            "steps": [steps[(index[n], sd)] for sd in seeds],
            "horizon_steps": e.build().num_steps,
        }
    desc = factory.describe()
    return to_jsonable({
        "format": RESULT_FORMAT,
        "suite": {"name": s.name, "hash": s.hash, "split": split,
                  "entries_evaluated": names, "complete": names == s.entry_names},
        # entries the policy refused to run on, with its reason (scored as not solved)
        "refused": refused,
        "policy": desc,
        "package_version": __version__,
        "numpy_version": np.__version__,
        "bootstrap": {"method": "percentile", "level": 0.95,
                      "n_resamples": bootstrap_resamples, "seed": bootstrap_seed},
        "max_steps": max_steps,
        "entries": out_entries,
        "run": {"episodes": n_episodes, "workers": int(workers), "batch": bs,
                "wall_time_s": wall},
    })


def write_result(result: dict[str, Any], path: str | Path) -> Path:
    """Write a result dict as strict JSON, atomically (:func:`uav_attitude_env.io.write_json`)."""
    return write_json(path, result)
