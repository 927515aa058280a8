"""Native per-agent dataset format: one atomically written ``.npz`` file per episode.

Layout of a dataset directory::

    DIR/meta.json          format, scenario (JSON), policy id/config, package version,
                           agents, requested seeds
    DIR/ep000000.npz       one finished episode each (see :data:`EPISODE_KEYS`)
    DIR/.ep000007.npz.tmp* an episode being written (ignored by the loader)

Every episode file is written to a temporary name and then moved into place with
``os.replace``, which is atomic on POSIX: an interrupted run leaves every finished
episode readable and at most one partial temporary file per worker, which
:func:`load_dataset` ignores and reports.

Arrays in an episode file (``T`` steps, ``N`` agents in the order of ``agents``; the
agent axis is axis 1; :meth:`NativeEpisode.agent` gives one agent's view):

=========================  ==============  ==========================================
key                        shape / dtype   meaning
=========================  ==============  ==========================================
``observations``           (T+1, N, 21) f4 per-agent observations, incl. the reset one
``actions``                (T, N, 3) f4    env actions (``u / torque_limit``)
``rewards``                (T, N) f8       per-agent rewards
``terminations``           (T, N) bool     per-agent termination flags
``truncations``            (T, N) bool     per-agent truncation flags
``torque``                 (T, N, 3) f8    applied torque, N·m
``lumped_disturbance``     (T, N, 3) f8    exact ΔM_i(t_k), N·m
``attitude_error_deg``     (T+1, N) f8     error angle to the leader, deg
``internals.<name>``       (T, N, ...) f8  policy internals (expert: ``s``, ``sigma``,
                                           ``dM_hat``), as returned before each step
``seed``                   () int64        the episode's reset seed
``index``                  () int64        episode index in the dataset
``scenario_json``          () str          the episode's concrete scenario (JSON)
``policy_json``            () str          ``{"policy_id", "config", "spec"}``
``package_version``        () str          uav-attitude-env version
=========================  ==============  ==========================================
"""

from __future__ import annotations

import json
import os
import re
import warnings
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.scenario import Scenario

__all__ = ["NATIVE_FORMAT", "EPISODE_KEYS", "write_meta", "write_episode", "episode_arrays",
           "NativeEpisode", "NativeDataset", "load_dataset"]

NATIVE_FORMAT = "uav-attitude-native/1"
EPISODE_KEYS = ("observations", "actions", "rewards", "terminations", "truncations", "torque",
                "lumped_disturbance", "attitude_error_deg")
_EP_RE = re.compile(r"^ep(\d{6,})\.npz$")


def write_meta(out: str | Path, meta: dict[str, Any]) -> Path:
    """Write ``meta.json`` atomically (``format`` is added)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "meta.json"
    tmp = out / f".meta.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps({"format": NATIVE_FORMAT, **meta}, indent=1, allow_nan=False))
    os.replace(tmp, path)
    return path


def episode_arrays(traj: Any) -> dict[str, NDArray]:
    """The arrays of one :class:`~uav_attitude_env.rollout.Trajectory` in native layout."""
    T, n = traj.rewards.shape
    term = np.zeros((T, n), dtype=bool)
    trunc = np.zeros((T, n), dtype=bool)
    if T:
        term[-1] = bool(traj.terminated)
        trunc[-1] = bool(traj.truncated)
    out = {
        "observations": np.asarray(traj.observations, dtype=np.float32),
        "actions": np.asarray(traj.actions, dtype=np.float32),
        "rewards": np.asarray(traj.rewards, dtype=np.float64),
        "terminations": term,
        "truncations": trunc,
        "torque": np.asarray(traj.torque, dtype=np.float64),
        "lumped_disturbance": np.asarray(traj.lumped_disturbance, dtype=np.float64),
        "attitude_error_deg": np.asarray(traj.attitude_error_deg, dtype=np.float64),
    }
    for k, v in (traj.internals or {}).items():
        out[f"internals.{k}"] = np.asarray(v, dtype=np.float64)
    return out


def write_episode(out: str | Path, index: int, arrays: dict[str, NDArray], seed: int | None,
                  scenario: Scenario, policy: dict[str, Any], package_version: str) -> Path:
    """Write one episode file atomically (temp file in the same directory, ``os.replace``).

    Returns:
        The final path ``out/ep{index:06d}.npz``.
    """
    out = Path(out)
    final = out / f"ep{index:06d}.npz"
    tmp = out / f".{final.name}.tmp{os.getpid()}"
    payload = dict(arrays)
    payload.update(
        seed=np.int64(-1 if seed is None else seed), index=np.int64(index),
        scenario_json=np.array(json.dumps(scenario.to_dict())),
        policy_json=np.array(json.dumps(policy)),
        package_version=np.array(package_version),
    )
    with open(tmp, "wb") as f:
        np.savez(f, **payload)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)
    return final


@dataclass
class NativeEpisode:
    """One loaded episode (arrays with the agent on axis 1)."""

    index: int
    seed: int
    agents: list[str]
    arrays: dict[str, NDArray]
    internals: dict[str, NDArray]
    scenario: dict[str, Any]
    policy: dict[str, Any]
    package_version: str

    @property
    def num_steps(self) -> int:
        return int(self.arrays["rewards"].shape[0])

    def __getitem__(self, key: str) -> NDArray:
        return self.arrays[key]

    def agent(self, name: str) -> dict[str, NDArray]:
        """Per-agent view: ``{"observations": (T+1, 21), "actions": (T, 3), ...,
        "internals.dM_hat": (T, 3)}`` for agent ``name``."""
        if name not in self.agents:
            raise KeyError(f"agent {name!r} not in {self.agents}")
        i = self.agents.index(name)
        out = {k: v[:, i] for k, v in self.arrays.items()}
        out.update({f"internals.{k}": v[:, i] for k, v in self.internals.items()})
        return out


def _read_episode(path: Path, agents: list[str]) -> NativeEpisode:
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    arrays = {k: d[k] for k in EPISODE_KEYS}
    internals = {k.split(".", 1)[1]: v for k, v in d.items() if k.startswith("internals.")}
    return NativeEpisode(int(d["index"]), int(d["seed"]), agents, arrays, internals,
                         json.loads(str(d["scenario_json"])), json.loads(str(d["policy_json"])),
                         str(d["package_version"]))


@dataclass
class NativeDataset:
    """A native dataset directory: the complete episodes and what was left over.

    Attributes:
        path: the directory.
        meta: contents of ``meta.json``.
        episode_files: complete episode files, by index.
        partial_files: temporary files of episodes that were being written (ignored).
        unreadable_files: ``ep*.npz`` files that failed to open (ignored; should not
            happen with atomic writes).
    """

    path: Path
    meta: dict[str, Any]
    episode_files: list[Path]
    partial_files: list[Path] = field(default_factory=list)
    unreadable_files: list[Path] = field(default_factory=list)

    @property
    def agents(self) -> list[str]:
        return list(self.meta["agents"])

    @property
    def num_episodes(self) -> int:
        """Number of complete episodes."""
        return len(self.episode_files)

    @property
    def num_requested(self) -> int:
        return int(self.meta.get("episodes_requested", len(self.episode_files)))

    @property
    def complete(self) -> bool:
        return self.num_episodes == self.num_requested

    def __len__(self) -> int:
        return self.num_episodes

    def __getitem__(self, i: int) -> NativeEpisode:
        return _read_episode(self.episode_files[i], self.agents)

    def __iter__(self) -> Iterator[NativeEpisode]:
        for p in self.episode_files:
            yield _read_episode(p, self.agents)

    @property
    def seeds(self) -> list[int]:
        return [ep.seed for ep in self]

    def summary(self) -> str:
        """e.g. ``"12 of 20 requested episodes complete; 1 partial file ignored"``."""
        s = f"{self.num_episodes} of {self.num_requested} requested episodes complete"
        if self.partial_files:
            s += f"; {len(self.partial_files)} partial file(s) ignored"
        if self.unreadable_files:
            s += f"; {len(self.unreadable_files)} unreadable file(s) ignored"
        return s

    def __repr__(self) -> str:
        return f"NativeDataset({str(self.path)!r}: {self.summary()})"


def load_dataset(path: str | Path, warn: bool = True) -> NativeDataset:
    """Open a native dataset directory; report (and warn) if episodes are missing.

    Raises:
        FileNotFoundError: no ``meta.json`` in ``path``.
        ValueError: ``meta.json`` is not a native dataset description.
    """
    path = Path(path)
    mp = path / "meta.json"
    if not mp.exists():
        raise FileNotFoundError(f"{path}: no meta.json, not a native uav-attitude dataset")
    try:
        meta = json.loads(mp.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{mp}: not valid JSON ({e})") from None
    if meta.get("format") != NATIVE_FORMAT:
        raise ValueError(f"{mp}: format {meta.get('format')!r}, expected {NATIVE_FORMAT!r}")
    files, partial, bad = [], [], []
    for p in sorted(path.iterdir()):
        if _EP_RE.match(p.name):
            try:
                with zipfile.ZipFile(p) as z:
                    if z.testzip() is not None:
                        raise zipfile.BadZipFile("CRC error")
                files.append(p)
            except (zipfile.BadZipFile, OSError):
                bad.append(p)
        elif p.name.startswith(".ep") and ".tmp" in p.name:
            partial.append(p)
    ds = NativeDataset(path, meta, files, partial, bad)
    if warn and not ds.complete:
        warnings.warn(f"{path}: {ds.summary()}", stacklevel=2)
    return ds
