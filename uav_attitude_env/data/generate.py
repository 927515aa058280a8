"""Expert-data generation: roll a policy out over seeds, in parallel, into a native dataset.

Episodes are rolled out with :func:`uav_attitude_env.rollout.rollout_batched` (the
project's one rollout loop) in worker processes; this process writes each finished episode
atomically (:func:`~uav_attitude_env.data.native.write_episode`) while holding the
directory's writer lock (:func:`~uav_attitude_env.data.native.dataset_lock`), so two runs
cannot mix one dataset. Re-running the same command on the same directory resumes:
finished episodes are kept, temporary files of an interrupted run are removed, missing
episodes are generated.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uav_attitude_env.data.native import (
    clean_partial_files,
    dataset_lock,
    load_dataset,
    write_episode,
    write_meta,
)
from uav_attitude_env.evaluation.runner import start_method_for
from uav_attitude_env.io import to_jsonable
from uav_attitude_env.parallel import run_jobs
from uav_attitude_env.registry import PolicySpec, resolve_policy
from uav_attitude_env.scenario import make_scenario
from uav_attitude_env.suites import SUITES, check_training_seeds

__all__ = ["GenerationReport", "generate_native", "generate_tier"]


@dataclass
class GenerationReport:
    """What a generation run did.

    Attributes:
        path: the native dataset directory.
        episodes: complete episodes in the directory after the run.
        generated: episodes written by this run.
        transitions: joint transitions (env steps of all agents) written by this run.
        wall_time_s: wall time of the rollouts, writes and the dataset card, s.
        cleaned: temporary files of an interrupted run removed on resume.
    """

    path: Path
    episodes: int
    generated: int
    transitions: int
    wall_time_s: float
    cleaned: int = 0

    @property
    def transitions_per_s(self) -> float:
        """Joint transitions per second of wall time."""
        return self.transitions / self.wall_time_s if self.wall_time_s > 0 else float("nan")


#: what a dataset episode records (:data:`DATA_RECORD_EXTRAS` with ``extras``)
DATA_RECORD = ("observations", "actions", "rewards")
DATA_RECORD_EXTRAS = DATA_RECORD + ("torque", "lumped_disturbance", "attitude_error_deg",
                                    "internals")


def episodes_job(context: tuple[Any, PolicySpec, bool], items: list[tuple[int, int]]
                 ) -> list[tuple[int, int, dict[str, Any], Any]]:
    """Roll out several ``(index, seed)`` episodes in one batched env; returns
    ``(index, seed, arrays, scenario)`` for the driver to write (any backend, any host)."""
    from uav_attitude_env.data.native import episode_arrays
    from uav_attitude_env.rollout import rollout_batched

    family, factory, extras = context
    trajs = rollout_batched(family, factory(), [s for _, s in items],
                            record=DATA_RECORD_EXTRAS if extras else DATA_RECORD)
    return [(index, seed, episode_arrays(tr, extras), tr.scenario)
            for (index, seed), tr in zip(items, trajs)]


def generate_native(
    policy: str | Any,
    scenario: str,
    episodes: int,
    out: str | Path,
    *,
    overrides: dict[str, Any] | None = None,
    seed_start: int = 0,
    workers: int = 1,
    progress: bool = True,
    allow_test_seeds: bool = False,
    batch: int = 1,
    backend: str = "local",
    address: str | None = None,
    extras: bool = False,
    meta_extra: dict[str, Any] | None = None,
    references: dict[str, Any] | None = None,
) -> GenerationReport:
    """Generate ``episodes`` episodes with seeds ``seed_start, seed_start+1, …`` into ``out``.

    Args:
        policy: POLICY spec (baseline name, ``module:attr``, agent file) or object.
        scenario: scenario-table name; ``overrides`` are JSON overrides as in suites.
        episodes: number of episodes.
        out: native dataset directory (created).
        seed_start: first seed.
        workers: worker processes.
        progress: tqdm progress bar on stderr.
        allow_test_seeds: permit seeds that are test seeds of suite v1 (refused by
            default: datasets are training data).
        backend, address: the parallel backend (:func:`uav_attitude_env.parallel.run_jobs`);
            episode files are written by this process as jobs complete, so a cluster's
            workers need no access to ``out``.
        batch: episodes simulated together in one batched env per job
            (:func:`uav_attitude_env.rollout.rollout_batched`; bit-identical to one at a
            time).
        extras: also store torque, lumped disturbance, error angle and the policy's
            internals (:data:`~uav_attitude_env.data.native.EXTRA_KEYS`; about 3× the size).
        meta_extra: more ``meta.json`` fields (e.g. the tier; part of the dataset's identity).
        references: the normalised score's references for the card
            (:func:`uav_attitude_env.data.tiers.references`; default the suite's files).

    Raises:
        ValueError: a seed is a suite test seed, or ``out`` holds a different dataset.
        RuntimeError: another run holds ``out``'s writer lock.
    """
    from uav_attitude_env import __version__
    from uav_attitude_env.batched import BatchedCoopAttitude

    overrides = dict(overrides or {})
    seeds = list(range(int(seed_start), int(seed_start) + int(episodes)))
    if not allow_test_seeds:
        check_training_seeds(seeds, "seeds", "datasets are training data (choose another "
                             "--seed-start, or pass allow_test_seeds=True / "
                             "--allow-test-seeds deliberately)")
    factory = resolve_policy(policy)
    desc = factory.describe()
    family = make_scenario(scenario, **overrides)
    spaces = BatchedCoopAttitude(family, 1)  # the per-agent widths (suite v2: messages)
    obs_dim = int(spaces.single_observation_space.shape[0])
    act_dim = int(spaces.single_action_space.shape[0])
    out = Path(out)
    meta = to_jsonable({
        "scenario_name": scenario, "overrides": overrides, "scenario": family.to_dict(),
        "policy": desc, "package_version": __version__,
        "agents": [f"follower_{i}" for i in range(family.num_followers)],
        "episodes_requested": len(seeds), "seeds": seeds, "max_steps": family.num_steps,
        "obs_dim": obs_dim, "action_dim": act_dim, "extras": bool(extras), "allow_test_seeds": bool(allow_test_seeds),
        **(meta_extra or {}),
    })
    with dataset_lock(out):
        return _generate_locked(out, meta, seeds, family, factory, desc, scenario, extras,
                                batch, workers, progress, backend, address, __version__,
                                references)


def _generate_locked(out: Path, meta: dict, seeds: list[int], family: Any, factory: PolicySpec,
                     desc: dict, scenario: str, extras: bool, batch: int, workers: int,
                     progress: bool, backend: str, address: str | None, version: str,
                     references: dict[str, Any] | None = None) -> GenerationReport:
    if (out / "meta.json").exists():
        old = load_dataset(out, warn=False, verify=False).meta
        differ = [k for k in meta if k not in ("package_version",) and old.get(k) != meta[k]]
        if differ:
            raise ValueError(f"{out}: holds a different dataset ({', '.join(differ)} differ); "
                             "use an empty directory")
    cleaned = clean_partial_files(out)
    write_meta(out, meta)
    done = {int(p.name[2:-3]) for p in load_dataset(out, warn=False).episode_files}
    todo = [(i, s) for i, s in enumerate(seeds) if i not in done]
    bs = max(1, int(batch))
    jobs = [todo[j:j + bs] for j in range(0, len(todo), bs)]
    t0 = time.perf_counter()

    def write(_i: int, rows: list) -> int:  # in this process, as each job completes
        for index, seed, arrays, scen in rows:
            write_episode(out, index, arrays, seed, scen, desc, version)
        return sum(int(arrays["rewards"].shape[0]) for _, _, arrays, _ in rows)

    steps = sum(run_jobs(episodes_job, jobs, (family, factory, extras), workers=workers,
                          progress=progress, desc=f"generate {desc['policy_id']} on {scenario}",
                          unit="ep", weight=len,
                          describe=lambda t: f"episodes {[i for i, _ in t]} (seeds "
                                             f"{[s for _, s in t]})",
                          start_method=start_method_for(factory), backend=backend,
                          address=address, on_result=write))
    ds = load_dataset(out, warn=False, verify=False)  # written by this run, under the lock
    if ds.complete:
        from uav_attitude_env.data.card import write_card

        write_card(ds, references)
    wall = time.perf_counter() - t0
    return GenerationReport(out, ds.num_episodes, len(todo), steps, wall, len(cleaned))




def generate_tier(tier: str, entry: str, episodes: int, out: str | Path, *,
                  suite: str | None = None, references: str | dict[str, Any] = "files",
                  **kwargs: Any
                  ) -> GenerationReport:
    """Generate a D4RL-style tier (:mod:`~uav_attitude_env.data.tiers`) on a tier entry of
    ``suite`` (default: the suite whose tier entries hold ``entry``, v1 first): the entry's
    scenario and overrides, the tier's policy with the entry's expert, ``tier``, ``entry``
    and ``suite`` recorded in ``meta.json`` and the card. ``references``: ``"files"`` (the
    suite's packaged reference results, hash-checked; checked before any episode runs) or
    ``"recompute"`` (evaluated now on the entry's test seeds), or a record
    :func:`~uav_attitude_env.data.tiers.references` returned for this entry and the
    suite's current hash (to compute them once for several tiers); recorded in the card.
    ``kwargs`` go to :func:`generate_native`.

    Raises:
        ValueError: unknown tier, suite or reference source, or not a tier entry.
        StaleReferenceError: ``references="files"`` and the suite's files are stale.
    """
    from uav_attitude_env.data.tiers import TIERS, suite_of_entry, tier_entries, tier_policy
    from uav_attitude_env.data.tiers import references as refs_of

    if tier not in TIERS:
        raise ValueError(f"unknown tier {tier!r}; tiers are {list(TIERS)}")
    suite = suite or suite_of_entry(entry)
    if suite not in SUITES:
        raise ValueError(f"suite {suite!r}: suites are {list(SUITES)}")
    if entry not in tier_entries(suite):
        raise ValueError(f"entry {entry!r}: tiers exist for these core entries of suite "
                         f"{suite}: {tier_entries(suite)}")
    e = SUITES[suite].entry(entry)
    overrides = {**dict(e.overrides), **kwargs.pop("overrides", {})}
    refs = None
    if overrides == dict(e.overrides):  # the entry's conditions: a score, references first
        if isinstance(references, dict):
            refs = dict(references)
            if (refs.get("entry"), refs.get("suite"), refs.get("suite_hash")) != \
                    (entry, suite, SUITES[suite].hash):
                raise ValueError(f"references: a record for {refs.get('suite')}/"
                                 f"{refs.get('entry')} hash {str(refs.get('suite_hash'))[:12]}…,"
                                 f" not for {suite}/{entry} hash {SUITES[suite].hash[:12]}…")
        else:
            refs = refs_of(entry, suite, references, progress=kwargs.get("progress", True))
    extra = {**kwargs.pop("meta_extra", {}), "tier": tier, "entry": entry, "suite": suite}
    return generate_native(tier_policy(tier, e.expert, suite, entry), e.scenario, episodes, out,
                           overrides=overrides, meta_extra=extra, references=refs, **kwargs)
