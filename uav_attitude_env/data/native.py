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
           "NativeEpisode", "NativeDataset", "load_dataset", "check_episode_file"]

NATIVE_FORMAT = "uav-attitude-native/1"
EPISODE_KEYS = ("observations", "actions", "rewards", "terminations", "truncations", "torque",
                "lumped_disturbance", "attitude_error_deg")
_EP_RE = re.compile(r"^ep(\d{6,})\.npz$")


def write_meta(out: str | Path, meta: dict[str, Any]) -> Path:
    """Write ``meta.json`` atomically, strict JSON (``format`` is added)."""
    from uav_attitude_env.io import write_json

    return write_json(Path(out) / "meta.json", {"format": NATIVE_FORMAT, **meta})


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


#: the dtype kind and rank of each episode array ("T" rows: steps, "T1": steps + 1)
_SCHEMA: dict[str, tuple[str, str, tuple]] = {
    "observations": ("f", "T1", ("N", "D")),
    "actions": ("f", "T", ("N", 3)),
    "rewards": ("f", "T", ("N",)),
    "terminations": ("b", "T", ("N",)),
    "truncations": ("b", "T", ("N",)),
    "torque": ("f", "T", ("N", 3)),
    "lumped_disturbance": ("f", "T", ("N", 3)),
    "attitude_error_deg": ("f", "T1", ("N",)),
}
_SCALARS = {"seed": "i", "index": "i", "scenario_json": "U", "policy_json": "U",
            "package_version": "U"}


def _headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{key: (shape, dtype)}`` of an ``.npz`` file from the array headers only (no data,
    no pickles: an object array is reported by its dtype and refused by the checks)."""
    out = {}
    with zipfile.ZipFile(path) as z:
        if z.testzip() is not None:
            raise ValueError("CRC error (truncated or corrupted file)")
        for name in z.namelist():
            if not name.endswith(".npy"):
                raise ValueError(f"unexpected member {name!r}")
            with z.open(name) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    raise ValueError(f"member {name!r}: .npy format {version} not supported")
            out[name[:-4]] = (tuple(shape), np.dtype(dtype))
    return out


def check_episode_file(path: Path, agents: list[str]) -> str | None:
    """Why an episode file is unreadable (naming the field), or None if its schema is right:
    every key of :data:`EPISODE_KEYS` and the scalars present, dtypes as written, one
    common step count T (``T+1`` rows for the state-like arrays), the agent axis equal to
    the dataset's agents, internals ``(T, N, ...)`` and a scenario JSON that validates."""
    try:
        h = _headers(path)
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        return f"not a readable .npz file ({e})"
    n = len(agents)
    missing = [k for k in (*_SCHEMA, *_SCALARS) if k not in h]
    if missing:
        return f"missing field(s) {missing}"
    T = h["rewards"][0][0] if h["rewards"][0] else -1
    D = None
    for k, (kind, rows, tail) in _SCHEMA.items():
        shape, dt = h[k]
        if dt.kind != kind:
            return f"field {k!r}: dtype {dt}, expected kind {kind!r}"
        want_rows = T + 1 if rows == "T1" else T
        if len(shape) != 1 + len(tail) or shape[0] != want_rows:
            return f"field {k!r}: shape {shape}, expected ({want_rows}, ...) rows for T = {T}"
        if shape[1] != n:
            return f"field {k!r}: agent axis (axis 1) has {shape[1]} agents, the dataset has {n}"
        if len(tail) == 2:
            if tail[1] == "D":
                D = shape[2]
            elif shape[2] != tail[1]:
                return f"field {k!r}: shape {shape}, expected last axis {tail[1]}"
    if D is None or D < 1:
        return "field 'observations': no observation width"
    for k, kind in _SCALARS.items():
        shape, dt = h[k]
        if shape != () or dt.kind != kind:
            return f"field {k!r}: expected a scalar of kind {kind!r}, got {dt} {shape}"
    for k, (shape, dt) in h.items():
        if k.startswith("internals."):
            if dt.kind != "f" or len(shape) < 2 or shape[0] != T or shape[1] != n:
                return f"field {k!r}: shape {shape} {dt}, expected float (T={T}, N={n}, ...)"
        elif k not in _SCHEMA and k not in _SCALARS:
            return f"unexpected field {k!r}"
    try:
        with np.load(path, allow_pickle=False) as z:
            Scenario.from_dict(json.loads(str(z["scenario_json"])))
            json.loads(str(z["policy_json"]))
    except (ValueError, TypeError, KeyError, json.JSONDecodeError) as e:
        return f"field 'scenario_json'/'policy_json': {' '.join(str(e).split())[:200]}"
    return None


@dataclass
class NativeDataset:
    """A native dataset directory: the complete episodes and what was left over.

    Attributes:
        path: the directory.
        meta: contents of ``meta.json``.
        episode_files: complete, schema-checked episode files, by index.
        partial_files: temporary files of episodes that were being written (ignored).
        unreadable_files: ``ep*.npz`` files that are corrupt or malformed (ignored);
            ``problems[path]`` says why, naming the field.
    """

    path: Path
    meta: dict[str, Any]
    episode_files: list[Path]
    partial_files: list[Path] = field(default_factory=list)
    unreadable_files: list[Path] = field(default_factory=list)
    problems: dict[Path, str] = field(default_factory=dict)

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
            for p in self.unreadable_files[:3]:
                s += f" ({p.name}: {self.problems.get(p, 'unreadable')})"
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
    if not isinstance(meta, dict) or meta.get("format") != NATIVE_FORMAT:
        raise ValueError(f"{mp}: format {meta.get('format')!r}, expected {NATIVE_FORMAT!r}")
    agents = meta.get("agents")
    if not isinstance(agents, list) or not agents or not all(isinstance(a, str) for a in agents):
        raise ValueError(f"{mp}: field 'agents' must be a non-empty list of agent names")
    files, partial, bad, problems = [], [], [], {}
    for p in sorted(path.iterdir()):
        if _EP_RE.match(p.name):
            why = check_episode_file(p, agents)
            if why is None:
                files.append(p)
            else:
                bad.append(p)
                problems[p] = why
        elif p.name.startswith(".ep") and ".tmp" in p.name:
            partial.append(p)
    ds = NativeDataset(path, meta, files, partial, bad, problems)
    if warn and not ds.complete:
        warnings.warn(f"{path}: {ds.summary()}", stacklevel=2)
    return ds
