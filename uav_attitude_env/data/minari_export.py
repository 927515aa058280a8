"""Export a native dataset to Minari through the centralised Gymnasium env.

Minari 0.5 has no multi-agent support (Farama-Foundation/Minari#190), so the dataset is
recorded as the centralised :class:`~uav_attitude_env.gym_env.CoopAttitudeEnv` (the
registered ids ``uav_attitude_env/CoopAttitude-v0`` …) would produce it:

* ``observations`` ``(T+1, 21·N)``: the per-agent observations concatenated in agent order;
* ``actions`` ``(T, 3·N)``; ``rewards`` ``(T,)``: the team reward (sum over agents);
* ``terminations``/``truncations`` ``(T,)``;
* ``infos`` (``T+1`` rows, row 0 is the reset): per-agent fields with an agent axis:
  ``agent_rewards (T+1, N)``, ``attitude_error_deg (T+1, N)``, ``torque``,
  ``lumped_disturbance`` and the expert internals ``internals_<name>`` ``(T+1, N, 3)``.
  Step-only fields are zero in row 0.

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

__all__ = ["gym_env_spec", "export_minari", "minari_datasets_path", "default_dataset_id"]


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
        infos = {
            "agent_rewards": _pad(ep["rewards"]),
            "attitude_error_deg": ep["attitude_error_deg"],
            "torque": _pad(ep["torque"]),
            "lumped_disturbance": _pad(ep["lumped_disturbance"]),
        }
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
