"""Export a native dataset to Minari through the centralised Gymnasium env.

Minari 0.5 has no multi-agent support (Farama-Foundation/Minari#190), so the dataset is
recorded as the centralised :class:`~uav_attitude_env.gym_env.CoopAttitudeEnv` (the
registered ids ``uav_attitude_env/CoopAttitude-v0`` …) would produce it:

* ``observations`` ``(T+1, 21·N)``: the per-agent observations concatenated in agent order;
* ``actions`` ``(T, 3·N)``; ``rewards`` ``(T,)``: the team reward (sum over agents);
* ``terminations``/``truncations`` ``(T,)``;
* ``infos`` (``T+1`` rows, row 0 is the reset): per-agent fields with an agent axis:
  ``agent_rewards (T+1, N)`` and, for a dataset generated with extras,
  ``attitude_error_deg (T+1, N)``, ``torque``, ``lumped_disturbance`` and the expert
  internals ``internals_<name>`` ``(T+1, N, 3)``. Step-only fields are zero in row 0.

The team is one Gymnasium agent whose observation is the concatenation of the followers'
observations and whose action is the concatenation of their actions, in agent order
(follower ``i`` owns columns ``21·i … 21·i+20`` of the observation and ``3·i … 3·i+2`` of
the action), so ``obs.reshape(T+1, N, 21)[:, i]`` is follower ``i``'s own observation, as a
decentralised learner would see it. The team reward is the sum of the agents' rewards,
each of which is kept in ``infos["agent_rewards"]``.

Minari writes its HDF5 file uncompressed; the finished file is rewritten once with the
same filters as the native format (:data:`MINARI_COMPRESSION`: byte-shuffle + gzip,
Fletcher-32), which Minari and h5py read transparently.

The buffers are built with :class:`minari.data_collector.EpisodeBuffer` and
:func:`minari.create_dataset_from_buffers`, which (unlike ``DataCollector``) need no jax.
Each buffer records its episode's seed, so ``recover_environment()`` + ``reset(seed=...)``
replays the episode.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from uav_attitude_env.data.native import NativeDataset, load_dataset

__all__ = ["gym_env_spec", "export_minari", "minari_datasets_path", "default_dataset_id",
           "MINARI_COMPRESSION", "compress_hdf5"]

#: filters of every array in the exported ``main_data.hdf5`` (h5py keywords)
MINARI_COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True,
                      "fletcher32": True}


@contextmanager
def minari_datasets_path(path: str | Path) -> Iterator[None]:
    """Temporarily set ``MINARI_DATASETS_PATH`` (Minari reads it on every call)."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def gym_env_spec(scenario: str, overrides: dict[str, Any] | None = None):
    """The registered Gymnasium spec of ``scenario`` with plain ``overrides`` as kwargs.

    Raises:
        ValueError: no registered id for the scenario, or a nested override (which the
            env constructor cannot take as a keyword).
    """
    import gymnasium

    from uav_attitude_env import GYM_IDS

    ids = {v: k for k, v in GYM_IDS.items()}
    if scenario not in ids:
        raise ValueError(f"minari export: scenario {scenario!r} has no registered Gymnasium id; "
                         f"registered scenarios are {sorted(ids)}")
    nested = sorted(k for k, v in (overrides or {}).items() if isinstance(v, dict))
    if nested:
        raise ValueError(f"minari export: nested overrides {nested} cannot be passed to the "
                         "registered env; use plain field overrides or the native format")
    spec = gymnasium.spec(ids[scenario])
    return dataclasses.replace(spec, kwargs={**spec.kwargs, **(overrides or {})})


def default_dataset_id(meta: dict[str, Any]) -> str:
    """``uav_attitude_env/<scenario>-<policy_id>-v0``."""
    return f"uav_attitude_env/{meta['scenario_name']}-{meta['policy']['policy_id']}-v0"


def _pad(x: np.ndarray) -> np.ndarray:
    return np.concatenate([np.zeros((1,) + x.shape[1:], dtype=x.dtype), x])


def export_minari(native: str | Path | NativeDataset, datasets_path: str | Path,
                  dataset_id: str | None = None, overwrite: bool = True) -> str:
    """Write the episodes of a native dataset as a Minari dataset (hdf5).

    Args:
        native: native dataset directory (or loaded dataset).
        datasets_path: Minari root (what ``MINARI_DATASETS_PATH`` must point to).
        dataset_id: defaults to :func:`default_dataset_id`.
        overwrite: delete an existing local dataset of the same id first.

    Returns:
        The dataset id; load it with ``minari.load_dataset(id)`` while
        ``MINARI_DATASETS_PATH=datasets_path``.
    """
    import minari
    from minari.data_collector import EpisodeBuffer

    ds = native if isinstance(native, NativeDataset) else load_dataset(native)
    meta = ds.meta
    spec = gym_env_spec(meta["scenario_name"], meta.get("overrides"))
    did = dataset_id or default_dataset_id(meta)
    buffers = []
    for k, ep in enumerate(ds):
        obs = ep["observations"]
        T, n = ep["rewards"].shape
        infos = {"agent_rewards": _pad(ep["rewards"])}
        if "torque" in ep.arrays:
            infos.update(attitude_error_deg=ep["attitude_error_deg"], torque=_pad(ep["torque"]),
                         lumped_disturbance=_pad(ep["lumped_disturbance"]))
        for name, v in ep.internals.items():
            infos[f"internals_{name}"] = _pad(v)
        buffers.append(EpisodeBuffer(
            id=k, seed=ep.seed,
            observations=obs.reshape(T + 1, -1),
            actions=ep["actions"].reshape(T, -1),
            rewards=ep["rewards"].sum(axis=1).tolist(),
            terminations=ep["terminations"].any(axis=1).tolist(),
            truncations=ep["truncations"].any(axis=1).tolist(),
            infos=infos,
        ))
    pol = meta["policy"]
    root = Path(datasets_path)
    root.mkdir(parents=True, exist_ok=True)
    final = root.joinpath(*did.split("/"))
    if final.exists() and not overwrite:
        raise ValueError(f"minari export: dataset {did!r} already exists in {root}")
    # write into a temporary root beside the target, then move the finished dataset into
    # place: a run killed midway leaves no dataset that lists or loads with 0 episodes
    tmp_root = Path(tempfile.mkdtemp(prefix=".minari-export-", dir=root))
    try:
        _create(minari, did, buffers, spec, pol, meta, tmp_root)
        data_dir = tmp_root.joinpath(*did.split("/"), "data")
        compress_hdf5(data_dir / "main_data.hdf5")
        _update_size(data_dir)
        final.parent.mkdir(parents=True, exist_ok=True)
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp_root.joinpath(*did.split("/")), final)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return did


def _create(minari: Any, did: str, buffers: list, spec: Any, pol: dict, meta: dict,
            root: Path) -> None:
    with minari_datasets_path(root), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*author_email.*")
        minari.create_dataset_from_buffers(
            did, buffers, env=spec, eval_env=spec, algorithm_name=pol["policy_id"],
            author="uav-attitude-env", code_permalink="uav_attitude_env/data/minari_export.py",
            description=(f"{pol['policy_id']} on scenario {meta['scenario_name']} "
                         f"(overrides {meta.get('overrides')}), {len(buffers)} episodes, "
                         f"uav-attitude-env {meta['package_version']}. Centralised form: "
                         "per-agent fields (agent axis) in infos; see "
                         "uav_attitude_env/data/minari_export.py."),
            data_format="hdf5",
        )


def compress_hdf5(path: str | Path, filters: dict[str, Any] | None = None) -> None:
    """Rewrite an HDF5 file with every array chunked and filtered (``filters``, default
    :data:`MINARI_COMPRESSION`); groups, attributes and values are kept exactly. Written
    beside ``path`` and moved into place."""
    import h5py

    filters = dict(MINARI_COMPRESSION if filters is None else filters)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")

    def copy(src: Any, dst: Any) -> None:
        dst.attrs.update(dict(src.attrs))
        for k, v in src.items():
            if isinstance(v, h5py.Group):
                copy(v, dst.create_group(k, track_order=True))
            elif v.shape == () or v.dtype.kind in "OSUV" or v.size == 0:
                src.copy(v, dst, name=k)
            else:
                d = dst.create_dataset(k, data=v[()], chunks=True, maxshape=v.maxshape,
                                       **filters)
                d.attrs.update(dict(v.attrs))

    try:
        with h5py.File(path, "r") as src, h5py.File(tmp, "w", track_order=True) as dst:
            copy(src, dst)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _update_size(data_dir: Path) -> None:
    """Minari records ``dataset_size`` (MB) in ``metadata.json``: make it the compressed one."""
    import json

    mp = data_dir / "metadata.json"
    meta = json.loads(mp.read_text())
    meta["dataset_size"] = round(sum(p.stat().st_size for p in data_dir.iterdir()) / 1e6, 1)
    mp.write_text(json.dumps(meta))
