"""Dataset cards: what a native dataset holds, how it was made, its size, checksum and
versions, and (on a suite's core entry) its normalised score.

:func:`write_card` writes ``card.json`` (machine-readable) and ``card.md`` (the same for
people) into the dataset directory; ``generate-data`` calls it when a dataset is complete.
The checksum is ``sha256`` over the lines ``"<sha256 of file>  <file name>"`` of
``meta.json`` and every episode file in name order (``sha256sum``'s format; the per-file
digests are listed too), so ``sha256sum -c`` on the listed lines verifies a download.
"""

from __future__ import annotations

import hashlib
import platform
from pathlib import Path
from typing import Any

import numpy as np

from uav_attitude_env.data.native import (
    COMPRESSION,
    EPISODE_KEYS,
    EXTRA_KEYS,
    NATIVE_FORMAT,
    NativeDataset,
    action_dim,
    load_dataset,
    read_episode,
)
from uav_attitude_env.io import file_sha256

__all__ = ["entry_of", "dataset_card", "write_card", "file_sha256"]




def entry_of(meta: dict[str, Any], suite: str | None = None) -> str | None:
    """The core entry of ``suite`` (default ``meta["suite"]``, else v1) whose conditions a
    dataset was generated under: the core entry with the same scenario name and overrides
    (``meta["entry"]`` first), else None (then no normalised score: the references hold
    for the entry's conditions only)."""
    from uav_attitude_env.suites import get_suite

    core = [e for e in get_suite(suite or meta.get("suite", "v1")).entries if e.core]
    core.sort(key=lambda e: e.name != meta.get("entry"))
    for e in core:
        if e.scenario == meta["scenario_name"] and dict(e.overrides) == meta["overrides"]:
            return e.name
    return None


def dataset_card(ds: NativeDataset | str | Path, refs: dict[str, Any] | None = None
                 ) -> dict[str, Any]:
    """The card of a complete dataset (reads every episode once). ``refs``: the normalised
    score's references (:func:`uav_attitude_env.data.tiers.references`; default the
    suite's packaged files, hash-checked).

    Raises:
        ValueError: the dataset is not complete, or ``refs`` are for another entry.
        StaleReferenceError: the packaged references are of another suite hash.
    """
    import h5py

    from uav_attitude_env.data.tiers import episode_return, normalized_score, references, tier_doc

    ds = ds if isinstance(ds, NativeDataset) else load_dataset(ds, warn=False)
    if not ds.complete:
        raise ValueError(f"{ds.path}: {ds.summary()}; a card describes a complete dataset")
    meta = ds.meta
    returns, steps = [], 0
    for p in ds.episode_files:  # rewards only: the card costs a small part of a full read
        r = read_episode(p, meta, ("rewards",))["rewards"]
        returns.append(episode_return(r))
        steps += r.shape[0]
    files = [ds.path / "meta.json", *ds.episode_files]
    digests = [(file_sha256(p), p.name) for p in files]
    total = hashlib.sha256("".join(f"{d}  {n}\n" for d, n in digests).encode()).hexdigest()
    size = sum(p.stat().st_size for p in files)
    suite = meta.get("suite", "v1")
    entry = entry_of(meta)
    score = None
    if entry is not None:
        refs = refs if refs is not None else references(entry, suite)
        if (refs["entry"], refs["suite"]) != (entry, suite):
            raise ValueError(f"references of {refs['suite']}/{refs['entry']} given for a "
                             f"dataset of {suite}/{entry}")
        s = np.asarray(normalized_score(np.array(returns), entry, suite, refs), dtype=np.float64)
        score = {"entry": entry, "suite": suite, "suite_hash": refs["suite_hash"],
                 "mean": float(s.mean()), "std": float(s.std()), "min": float(s.min()),
                 "max": float(s.max()), "per_episode_seeds": "training seeds of the entry",
                 "references": refs}
    seeds = meta["seeds"]
    fields = list(EPISODE_KEYS) + (list(EXTRA_KEYS) + ["internals.*"] if meta["extras"] else [])
    return {
        "name": ds.path.name if ds.path.name != "native" else ds.path.parent.name,
        "what": {"scenario": meta["scenario_name"], "overrides": meta["overrides"],
                 "suite": suite, "entry": entry, "requested_entry": meta.get("entry"), "tier": meta.get("tier"),
                 "agents": meta["agents"],
                 "episodes": ds.num_episodes, "joint_transitions": steps,
                 "agent_transitions": steps * len(meta["agents"]), "fields": fields,
                 "observation_width": meta["obs_dim"], "action_width": action_dim(meta)},
        "how": {"policy": meta["policy"],
                "tier_policy": tier_doc(meta["tier"], suite, meta.get("entry"))
                if meta.get("tier") else None,
                "tier_doc": "uav_attitude_env/data/tiers.py, docs/datasets.md",
                "seeds": f"{seeds[0]}…{seeds[-1]}" if seeds else "", "seed_list": seeds,
                "generator": "uav-attitude generate-data (uav_attitude_env.data.generate)"},
        "episode_return": {"mean": float(np.mean(returns)), "std": float(np.std(returns))},
        "normalized_score": score,
        "size": {"bytes": size, "bytes_per_joint_transition": size / max(1, steps),
                 "storage": f"HDF5, {COMPRESSION}, float32, time axis last"},
        "checksum": {"sha256": total, "files": [{"name": n, "sha256": d} for d, n in digests]},
        "versions": {"format": NATIVE_FORMAT, "package": meta["package_version"],
                     "numpy": np.__version__, "h5py": h5py.__version__,
                     "hdf5": h5py.version.hdf5_version, "python": platform.python_version()},
    }


def _markdown(c: dict[str, Any]) -> str:
    w, h, s, sc = c["what"], c["how"], c["size"], c["normalized_score"]
    lines = [
        f"# Dataset card: {c['name']}", "",
        "## What", "",
        f"* scenario `{w['scenario']}` with overrides `{w['overrides']}`"
        + (f" (suite {w['suite']} entry `{w['entry']}`)" if w["entry"] else "")
        + (f" (entry `{w['requested_entry']}` with changed overrides: no normalised score)"
           if w["requested_entry"] and not w["entry"] else ""),
        f"* tier: {w['tier'] or '– (a policy of your choice)'}",
        f"* {w['episodes']} episodes, {w['joint_transitions']:,} joint transitions "
        f"({w['agent_transitions']:,} agent transitions), {len(w['agents'])} agents "
        f"({', '.join(w['agents'])})",
        f"* fields: {', '.join(f'`{f}`' for f in w['fields'])}; observation width "
        f"{w['observation_width']}, action width {w['action_width']} (docs/datasets.md)", "",
        "## How it was made", "",
        f"* policy `{h['policy']['policy_id']}` (`{h['policy']['spec']}`, {h['policy']['kind']}); "
        f"configuration in card.json"
        + (f"; tier policy: {h['tier_policy']} ({h['tier_doc']})" if h["tier_policy"] else ""),
        f"* seeds {h['seeds']} (training seeds; suite test seeds are refused)",
        f"* {h['generator']}", "",
        "## Score", "",
        f"* episode return {c['episode_return']['mean']:.4g} ± {c['episode_return']['std']:.3g}",
    ]
    if sc:
        r = sc["references"]
        src = ("the suite's reference files " + ", ".join(f"`{f['path']}` (sha256 "
               f"{f['sha256'][:12]}…)" for f in r["files"])) if r["source"] == "files" else \
            "recomputed on the entry's test seeds when the dataset was made"
        lines.append(f"* normalised score (D4RL, 0 = random, 100 = expert, references of suite "
                     f"{sc['suite']} entry `{sc['entry']}`): {sc['mean']:.1f} ± {sc['std']:.1f} "
                     f"(min {sc['min']:.1f}, max {sc['max']:.1f})")
        lines.append(f"* references: random {r['random']:.4g}, expert (`{r['expert_policy']}`) "
                     f"{r['expert']:.4g}; {src}; suite hash {r['suite_hash'][:12]}…")
    lines += [
        "", "## Size and checksum", "",
        f"* {s['bytes']:,} bytes, {s['bytes_per_joint_transition']:.1f} B per joint transition;"
        f" {s['storage']}",
        f"* sha256 (over `sha256sum` lines of meta.json and the episode files): "
        f"`{c['checksum']['sha256']}`", "",
        "## Versions", "",
        "* " + ", ".join(f"{k} {v}" for k, v in c["versions"].items()), "",
    ]
    return "\n".join(lines)


def write_card(ds: NativeDataset | str | Path, refs: dict[str, Any] | None = None
               ) -> dict[str, Any]:
    """Write ``card.json`` and ``card.md`` into the dataset directory (atomically);
    returns the card (``refs``: as :func:`dataset_card`)."""
    from uav_attitude_env.io import atomic_path, write_json

    ds = ds if isinstance(ds, NativeDataset) else load_dataset(ds, warn=False, verify=False)
    card = dataset_card(ds, refs)
    write_json(ds.path / "card.json", card)
    with atomic_path(ds.path / "card.md") as tmp:
        Path(tmp).write_text(_markdown(card))
    return card
