"""Evaluate any policy on a suite: parallel episodes, metrics, bootstrap CIs, JSON result.

POLICY specs (:func:`resolve_policy`):

* a baseline name (``fntsmc``, ``rfc-a``, ``pd``, ``zero``, ``random`` …, see
  ``baselines.BASELINES``);
* an import path ``package.module:attr`` where ``attr`` is a :class:`Policy` subclass, a
  :class:`Policy` instance or a factory returning one (called with no arguments);
* a saved agent file (``.zip``), loaded with ``agents.load_policy(path)``.

Every episode gets a fresh policy from the factory, reset with the episode seed, so the
numbers do not depend on how episodes are scheduled across worker processes.
"""

from __future__ import annotations

import copy
import importlib
import json
import multiprocessing as mp
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uav_attitude_env.evaluation.metrics import episode_metrics
from uav_attitude_env.evaluation.suite import Suite, check_split_allowed, get_suite
from uav_attitude_env.policy import Policy

__all__ = [
    "RESULT_FORMAT",
    "PolicyFactory",
    "resolve_policy",
    "bootstrap_ci",
    "evaluate",
    "write_result",
    "to_jsonable",
]

#: ``format`` field of result files.
RESULT_FORMAT = "uav-attitude-eval-result/1"

_IMPORT_PATH = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


def to_jsonable(x: Any) -> Any:
    """numpy scalars/arrays, tuples and nested containers → plain JSON types."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if x is None or isinstance(x, (str, int, float, bool)):
        return x
    return repr(x)


# ======================================================================================
# Policy resolution
# ======================================================================================


@dataclass(frozen=True)
class PolicyFactory:
    """Picklable recipe for fresh policies: ``factory()`` → a new :class:`Policy`.

    Attributes:
        spec: what the user gave (baseline name, import path or file path).
        kind: ``"baseline"``, ``"import"``, ``"agent"`` or ``"object"``.
        obj: for ``kind="object"``, a :class:`Policy` instance (deep-copied per call) or a
            zero-argument callable returning one.
    """

    spec: str
    kind: str
    obj: Any = None

    def __call__(self) -> Policy:
        if self.kind == "baseline":
            return _make_baseline(self.spec)
        if self.kind == "agent":
            return _load_agent(self.spec)
        target = self.obj if self.kind == "object" else _import_attr(self.spec)
        return _instantiate(target, self.spec)

    def describe(self) -> dict[str, Any]:
        """``{"spec", "kind", "policy_id", "config"}`` of a freshly built policy."""
        p = self()
        return {"spec": self.spec, "kind": self.kind,
                "policy_id": str(getattr(p, "policy_id", type(p).__name__)),
                "config": to_jsonable(p.config() if hasattr(p, "config") else {})}


def _baseline_names() -> list[str]:
    try:
        from baselines import list_baselines
    except ModuleNotFoundError:
        return ["random", "zero"]
    return list_baselines()


def _make_baseline(name: str) -> Policy:
    try:
        from baselines import make_baseline
    except ModuleNotFoundError:
        from uav_attitude_env.policy import RandomPolicy, ZeroPolicy

        floors = {"zero": ZeroPolicy, "random": RandomPolicy}
        return floors[name]()
    return make_baseline(name)


def _import_attr(spec: str) -> Any:
    if not _IMPORT_PATH.match(spec):
        raise ValueError(
            f"malformed import path {spec!r}: expected 'package.module:attribute' "
            "(one colon, Python identifiers separated by dots)")
    mod_name, attr = spec.split(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ModuleNotFoundError as e:
        raise ValueError(f"import path {spec!r}: cannot import module {mod_name!r} ({e})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"import path {spec!r}: module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _instantiate(target: Any, spec: str) -> Policy:
    if isinstance(target, Policy):
        return copy.deepcopy(target)
    if isinstance(target, type) and issubclass(target, Policy):
        return target()
    if callable(target):
        p = target()
        if not isinstance(p, Policy) and not (hasattr(p, "act") and hasattr(p, "reset")):
            raise TypeError(f"policy {spec!r}: the factory returned {type(p).__name__}, "
                            "not a Policy (needs reset(seed, nominal) and act(obs))")
        return p
    raise TypeError(f"policy {spec!r}: {type(target).__name__} is not a Policy class, "
                    "instance or factory")


def _load_agent(path: str) -> Policy:
    try:
        agents = importlib.import_module("agents")
    except ModuleNotFoundError:
        agents = None
    loader = getattr(agents, "load_policy", None)
    if loader is None:
        raise RuntimeError(
            f"policy file {path!r}: loading saved agents needs agents.load_policy(path), "
            "which this installation does not provide (the agents package is missing or "
            "has no load_policy)")
    return loader(path)


def resolve_policy(policy: str | Policy | Callable[[], Policy]) -> PolicyFactory:
    """Turn a POLICY argument into a :class:`PolicyFactory` (validated: built once).

    Raises:
        ValueError: unknown baseline name / malformed or unresolvable import path /
            missing file, each naming the problem.
    """
    if isinstance(policy, PolicyFactory):
        return policy
    if not isinstance(policy, str):
        if not (isinstance(policy, Policy) or callable(policy)):
            raise TypeError(f"policy: expected a name, import path, Policy or factory, "
                            f"got {type(policy).__name__}")
        spec = getattr(policy, "policy_id", None) or getattr(policy, "__name__", "object")
        fac = PolicyFactory(str(spec), "object", policy)
    elif ":" in policy and not os.path.exists(policy):
        fac = PolicyFactory(policy, "import")
    elif policy.endswith(".zip") or os.path.sep in policy or os.path.exists(policy):
        if not os.path.exists(policy):
            raise ValueError(f"policy file {policy!r} does not exist")
        fac = PolicyFactory(policy, "agent")
    else:
        names = _baseline_names()
        if policy not in names:
            raise ValueError(
                f"unknown policy {policy!r}: not a baseline name (valid: {names}), not an "
                "import path 'module:attr' and not an existing agent file")
        fac = PolicyFactory(policy, "baseline")
    fac()  # fail early, in the parent process, with the message above
    return fac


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
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.size, size=(n_resamples, v.size))
    means = v[idx].mean(axis=1)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return mean, float(lo), float(hi)


# ======================================================================================
# Episode execution
# ======================================================================================

_WORKER: dict[str, Any] = {}


def _init_worker(suite: Suite, factory: PolicyFactory, max_steps: int | None) -> None:
    _WORKER.clear()
    _WORKER.update(suite=suite, factory=factory, max_steps=max_steps, scen={})


def _run_one(entry_index: int, seed: int) -> tuple[int, int, dict[str, float]]:
    from uav_attitude_env.env import CoopAttitudeParallelEnv
    from uav_attitude_env.rollout import run_episode

    suite: Suite = _WORKER["suite"]
    entry = suite.entries[entry_index]
    cache = _WORKER["scen"]
    if entry_index not in cache:
        cache[entry_index] = entry.build()
    env = CoopAttitudeParallelEnv(cache[entry_index])
    traj = run_episode(env, _WORKER["factory"](), seed=seed, max_steps=_WORKER["max_steps"])
    return entry_index, seed, episode_metrics(traj, dict(suite.metric_params))


def _fork_context():
    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else None)


def evaluate(
    policy: str | Policy | Callable[[], Policy] | PolicyFactory,
    suite: str | Suite = "v1",
    *,
    split: str,
    workers: int = 1,
    entries: Sequence[str] | None = None,
    progress: bool = True,
    max_steps: int | None = None,
    bootstrap_resamples: int = 2000,
    bootstrap_seed: int = 0,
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

    Returns:
        The result dict (what :func:`write_result` writes).

    Raises:
        TestSeedAccessError: ``split="test"`` inside ``training_context()``.
    """
    check_split_allowed(split, "evaluate()")
    s = get_suite(suite)
    factory = resolve_policy(policy)
    names = list(entries) if entries is not None else s.entry_names
    for n in names:
        s.entry(n)  # raises naming the entry
    index = {e.name: i for i, e in enumerate(s.entries)}
    tasks = [(index[n], seed) for n in names for seed in s.seeds(n, split=split)]
    t0 = time.perf_counter()
    results: dict[tuple[int, int], dict[str, float]] = {}
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(tasks), desc=f"evaluate {factory.spec} on {s.name}/{split}",
                   unit="ep", file=sys.stderr)
    try:
        if workers <= 1:
            _init_worker(s, factory, max_steps)
            for ei, seed in tasks:
                results[(ei, seed)] = _run_one(ei, seed)[2]
                if bar is not None:
                    bar.update()
        else:
            with ProcessPoolExecutor(max_workers=int(workers), mp_context=_fork_context(),
                                     initializer=_init_worker,
                                     initargs=(s, factory, max_steps)) as pool:
                futs = [pool.submit(_run_one, ei, seed) for ei, seed in tasks]
                for f in as_completed(futs):
                    ei, seed, m = f.result()
                    results[(ei, seed)] = m
                    if bar is not None:
                        bar.update()
    finally:
        if bar is not None:
            bar.close()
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
        }
    desc = factory.describe()
    return to_jsonable({
        "format": RESULT_FORMAT,
        "suite": {"name": s.name, "hash": s.hash, "split": split,
                  "entries_evaluated": names, "complete": names == s.entry_names},
        "policy": desc,
        "package_version": __version__,
        "numpy_version": np.__version__,
        "bootstrap": {"method": "percentile", "level": 0.95,
                      "n_resamples": bootstrap_resamples, "seed": bootstrap_seed},
        "max_steps": max_steps,
        "entries": out_entries,
        "run": {"episodes": len(tasks), "workers": int(workers), "wall_time_s": wall},
    })


def write_result(result: dict[str, Any], path: str | Path) -> Path:
    """Write a result dict as JSON (atomically: temp file, then ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(result, indent=1, allow_nan=False, ensure_ascii=False) + "\n")
    os.replace(tmp, path)
    return path
