"""Native per-agent dataset format: one atomically written, compressed HDF5 file per episode.

Layout of a dataset directory::

    DIR/meta.json          format, scenario (JSON), policy id/config, package version,
                           agents, requested seeds, max steps, observation width, extras
    DIR/ep000000.h5        one finished episode each (see :data:`SCHEMA`)
    DIR/.ep000007.h5.tmp*  an episode being written (ignored by the loader, removed when
                           a run resumes)
    DIR/.lock              the writer lock of :func:`dataset_lock` (one writer at a time)
    DIR/card.md, card.json the dataset card (:mod:`~uav_attitude_env.data.card`)

Every episode file is written to a temporary name and then moved into place with
``os.replace``, which is atomic on POSIX: an interrupted run leaves every finished
episode readable and at most one partial temporary file, which :func:`load_dataset`
ignores and reports.

Arrays of an episode (``T`` steps, ``N`` agents in the order of ``agents``; as loaded, the
time axis is axis 0 and the agent axis is axis 1; :meth:`NativeEpisode.agent` gives one
agent's view). Everything is float32 (7 significant digits: far finer than the
observation noise, the observer's steady-state error of 0.004 N·m RMS or any reward
difference a learner sees; ``docs/environment.md``):

=========================  ==============  ==========================================
key                        shape / dtype   meaning
=========================  ==============  ==========================================
``observations``           (T+1, N, D) f4  per-agent observations, incl. the reset one
``actions``                (T, N, A) f4    env actions: ``u / torque_limit``, then the
                                           ``M = A − 3`` message floats (suite v2)
``rewards``                (T, N) f4       per-agent rewards
``terminations``           (T, N) bool     per-agent termination flags
``truncations``            (T, N) bool     per-agent truncation flags
``torque``                 (T, N, 3) f4    extra: applied torque, N·m
``lumped_disturbance``     (T, N, 3) f4    extra: exact ΔM_i(t_k), N·m
``attitude_error_deg``     (T+1, N) f4     extra: error angle to the leader, deg
``internals.<name>``       (T, N, ...) f4  extra: policy internals (expert: ``s``,
                                           ``sigma``, ``dM_hat``), before each step
=========================  ==============  ==========================================

Extras are stored only with ``extras=True`` (``generate-data --extras``).

File attributes: ``format``, ``seed`` (the reset seed), ``index`` (position in the
dataset), ``scenario_json`` (the episode's concrete scenario), ``policy_json``
(``{"policy_id", "config", "spec", "kind"}``), ``package_version``.

**Storage** (:data:`COMPRESSION`, measured in ``docs/datasets.md``): each array is stored
with its time axis last (``(N, ..., T)``: every stored row is one signal over time, which
compresses about 1.2× better than time-major rows), in chunks of at most
:data:`CHUNK_STEPS` steps, through HDF5's byte-shuffle and gzip (deflate) filters, with a
Fletcher-32 checksum per chunk so that a corrupted chunk is refused on reading. Loading
is exact: the arrays read are bit for bit the float32 arrays written.

**Checks before loading** (:func:`check_episode_file`): every declared shape and dtype
against the schema and ``meta.json`` (agents, observation width, at most ``max_steps``
steps, extras), the declared bytes against the bytes stored (deflate cannot compress
more than :data:`MAX_DEFLATE_RATIO`:1, so a file declaring more is refused before
anything is allocated), the seed against ``meta.json``'s seed for that index and the
suite's test seeds, the policy against ``meta.json``'s; :func:`load_dataset` also refuses
duplicate seeds.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.scenario import Scenario

__all__ = ["NATIVE_FORMAT", "EPISODE_KEYS", "EXTRA_KEYS", "SCHEMA", "COMPRESSION",
           "CHUNK_STEPS", "MAX_DEFLATE_RATIO", "write_meta", "check_meta", "action_dim", "write_episode",
           "episode_arrays", "dataset_lock", "clean_partial_files", "NativeEpisode",
           "NativeDataset", "load_dataset", "check_episode_file", "read_episode"]

NATIVE_FORMAT = "uav-attitude-native/2"
#: arrays every episode holds
EPISODE_KEYS = ("observations", "actions", "rewards", "terminations", "truncations")
#: opt-in arrays (``extras=True``), besides ``internals.<name>``
EXTRA_KEYS = ("torque", "lumped_disturbance", "attitude_error_deg")
#: ``key: (dtype, rows, trailing axes)``; rows ``"T"``: steps, ``"T1"``: steps + 1;
#: ``"N"`` agents, ``"D"`` the observation width, ``"A"`` the action width
SCHEMA: dict[str, tuple[str, str, tuple]] = {
    "observations": ("float32", "T1", ("N", "D")),
    "actions": ("float32", "T", ("N", "A")),
    "rewards": ("float32", "T", ("N",)),
    "terminations": ("bool", "T", ("N",)),
    "truncations": ("bool", "T", ("N",)),
    "torque": ("float32", "T", ("N", 3)),
    "lumped_disturbance": ("float32", "T", ("N", 3)),
    "attitude_error_deg": ("float32", "T1", ("N",)),
}
#: HDF5 filters of every stored array (h5py ``create_dataset`` keywords)
COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True,
               "fletcher32": True}
#: steps per chunk (time axis)
CHUNK_STEPS = 4096
#: deflate's largest possible compression ratio (RFC 1951: 258 bytes per 2-bit code ≈
#: 1032:1); a stored array claiming more is malformed
MAX_DEFLATE_RATIO = 1032
_ATTRS = {"format": str, "seed": int, "index": int, "scenario_json": str, "policy_json": str,
          "package_version": str}
_EP_RE = re.compile(r"^ep(\d{6,})\.h5$")
_TMP_RE = re.compile(r"^\.ep\d{6,}\.h5\.tmp")


# ======================================================================================
# meta.json
# ======================================================================================

#: ``meta.json`` fields and their types (``check_meta``)
_META: dict[str, type | tuple[type, ...]] = {
    "format": str, "scenario_name": str, "overrides": dict, "scenario": dict, "policy": dict,
    "package_version": str, "agents": list, "episodes_requested": int, "seeds": list,
    "max_steps": int, "obs_dim": int, "extras": bool, "allow_test_seeds": bool,
}
#: optional ``meta.json`` fields: type and the value when absent (``action_dim``: 3 + the
#: message width; datasets written before suite v2 data have torque-only actions)
_META_OPTIONAL: dict[str, tuple[type, Any]] = {"action_dim": (int, 3)}


def action_dim(meta: dict[str, Any]) -> int:
    """The stored action width ``A`` of a dataset (``3 + message_dim``)."""
    return int(meta.get("action_dim", _META_OPTIONAL["action_dim"][1]))


def write_meta(out: str | Path, meta: dict[str, Any]) -> Path:
    """Write ``meta.json`` atomically, strict JSON (``format`` is added)."""
    from uav_attitude_env.io import write_json

    return write_json(Path(out) / "meta.json", {"format": NATIVE_FORMAT, **meta})


def check_meta(meta: Any, where: str | Path) -> dict[str, Any]:
    """``meta`` if it is a complete native dataset description, else ``ValueError`` naming
    ``where`` and the field (types, non-empty agents, unique int seeds, one seed per
    requested episode, positive sizes)."""
    if not isinstance(meta, dict):
        raise ValueError(f"{where}: expected a JSON object, got {type(meta).__name__}")
    if meta.get("format") != NATIVE_FORMAT:
        raise ValueError(f"{where}: format {meta.get('format')!r}, expected {NATIVE_FORMAT!r}"
                         " (datasets of format 1 must be generated again)")
    for k, t in _META.items():
        v = meta.get(k)
        if not isinstance(v, t) or (t is int and isinstance(v, bool)):
            raise ValueError(f"{where}: field {k!r} must be {t.__name__}, got "
                             f"{type(v).__name__ if k in meta else 'nothing'}")
    for k, (t, _) in _META_OPTIONAL.items():
        if k in meta and (not isinstance(meta[k], t) or isinstance(meta[k], bool)):
            raise ValueError(f"{where}: field {k!r} must be {t.__name__}, got "
                             f"{type(meta[k]).__name__}")
    agents, seeds = meta["agents"], meta["seeds"]
    if not agents or not all(isinstance(a, str) for a in agents) or len(set(agents)) < len(agents):
        raise ValueError(f"{where}: field 'agents' must be a non-empty list of distinct names")
    if not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**63 for s in seeds):
        raise ValueError(f"{where}: field 'seeds' must be a list of non-negative integers")
    if len(set(seeds)) < len(seeds):
        raise ValueError(f"{where}: field 'seeds' repeats a seed")
    if not meta["allow_test_seeds"]:
        from uav_attitude_env.suites import suite_test_seeds

        test = suite_test_seeds(seeds)
        if test:
            raise ValueError(f"{where}: field 'seeds' holds suite test seeds {test[:3]} "
                             "(and 'allow_test_seeds' is false)")
    if meta["episodes_requested"] != len(seeds):
        raise ValueError(f"{where}: field 'episodes_requested' is {meta['episodes_requested']} "
                         f"but 'seeds' lists {len(seeds)}")
    for k in ("max_steps", "obs_dim"):
        if meta[k] < 1:
            raise ValueError(f"{where}: field {k!r} must be ≥ 1, got {meta[k]}")
    if not 3 <= action_dim(meta) <= 4096:
        raise ValueError(f"{where}: field 'action_dim' must be in [3, 4096], got "
                         f"{action_dim(meta)}")
    if not isinstance(meta["policy"].get("policy_id"), str):
        raise ValueError(f"{where}: field 'policy.policy_id' must be a string")
    return meta


# ======================================================================================
# writing
# ======================================================================================

def episode_arrays(traj: Any, extras: bool = False) -> dict[str, NDArray]:
    """The arrays of one :class:`~uav_attitude_env.rollout.Trajectory` in native layout
    (float32; with ``extras``, also :data:`EXTRA_KEYS` and the policy internals)."""
    T, n = traj.rewards.shape
    term = np.zeros((T, n), dtype=bool)
    trunc = np.zeros((T, n), dtype=bool)
    if T:
        term[-1] = bool(traj.terminated)
        trunc[-1] = bool(traj.truncated)
    f4 = np.float32
    out = {
        "observations": np.asarray(traj.observations, dtype=f4),
        "actions": np.asarray(traj.actions, dtype=f4),
        "rewards": np.asarray(traj.rewards, dtype=f4),
        "terminations": term,
        "truncations": trunc,
    }
    if extras:
        out.update(torque=np.asarray(traj.torque, dtype=f4),
                   lumped_disturbance=np.asarray(traj.lumped_disturbance, dtype=f4),
                   attitude_error_deg=np.asarray(traj.attitude_error_deg, dtype=f4))
        for k, v in (traj.internals or {}).items():
            out[f"internals.{k}"] = np.asarray(v, dtype=f4)
    return out


def _store(h5: Any, key: str, v: NDArray) -> None:
    """One array, time axis moved last, chunked and filtered (:data:`COMPRESSION`)."""
    disk = np.ascontiguousarray(np.moveaxis(v, 0, -1))
    chunks = disk.shape[:-1] + (max(1, min(CHUNK_STEPS, disk.shape[-1])),)
    h5.create_dataset(key, data=disk, chunks=chunks, **COMPRESSION)


def write_episode(out: str | Path, index: int, arrays: dict[str, NDArray], seed: int | None,
                  scenario: Scenario, policy: dict[str, Any], package_version: str) -> Path:
    """Write one episode file atomically (temp file in the same directory, fsync,
    ``os.replace``).

    Returns:
        The final path ``out/ep{index:06d}.h5``.
    """
    import h5py

    out = Path(out)
    final = out / f"ep{index:06d}.h5"
    tmp = out / f".{final.name}.tmp{os.getpid()}"
    try:
        with h5py.File(tmp, "w", libver="latest") as h:
            h.attrs.update(format=NATIVE_FORMAT, seed=np.int64(-1 if seed is None else seed),
                           index=np.int64(index), scenario_json=json.dumps(scenario.to_dict()),
                           policy_json=json.dumps(policy), package_version=package_version)
            for k, v in arrays.items():
                _store(h, k, v)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
    return final


@contextlib.contextmanager
def dataset_lock(out: str | Path) -> Iterator[Path]:
    """Hold the writer lock of dataset directory ``out`` (created) for the ``with`` block.

    The lock is an exclusive ``flock`` on ``out/.lock``, which the kernel releases when the
    holder exits for any reason (SIGKILL included), so it never goes stale.

    Raises:
        RuntimeError: another process holds it (naming the directory and that process).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lock = out / ".lock"
    fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
            raise RuntimeError(f"{out}: another generate-data run (pid {holder}) is writing "
                               "this dataset; wait for it or use another directory") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield lock
    finally:
        os.close(fd)  # releases the flock


def clean_partial_files(out: str | Path) -> list[Path]:
    """Remove the temporary files of interrupted writers (call under :func:`dataset_lock`:
    no other writer can own them then). Returns the removed paths."""
    gone = []
    for p in sorted(Path(out).iterdir()):
        if _TMP_RE.match(p.name) and p.is_file() and not p.is_symlink():
            p.unlink()
            gone.append(p)
    return gone


# ======================================================================================
# reading
# ======================================================================================

@dataclass
class NativeEpisode:
    """One loaded episode (arrays with the time on axis 0 and the agent on axis 1)."""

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
        """Steps T of the episode."""
        return int(self.arrays["rewards"].shape[0])

    def __getitem__(self, key: str) -> NDArray:
        return self.arrays[key]

    def agent(self, name: str) -> dict[str, NDArray]:
        """Per-agent view: ``{"observations": (T+1, D), "actions": (T, A), ...,
        "internals.dM_hat": (T, 3)}`` for agent ``name``."""
        if name not in self.agents:
            raise KeyError(f"agent {name!r} not in {self.agents}")
        i = self.agents.index(name)
        out = {k: v[:, i] for k, v in self.arrays.items()}
        out.update({f"internals.{k}": v[:, i] for k, v in self.internals.items()})
        return out


def _attr(h: Any, k: str, t: type) -> Any:
    v = h.attrs.get(k)
    if isinstance(v, bytes):
        v = v.decode()
    if t is int and isinstance(v, np.integer):
        v = int(v)
    if not isinstance(v, t) or isinstance(v, bool):
        raise ValueError(f"attribute {k!r}: expected {t.__name__}, got {type(v).__name__}")
    return v


def _check_open(h: Any, path: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """The schema checks of :func:`check_episode_file` on an open file (no data read);
    returns the attributes."""
    import h5py

    from uav_attitude_env.suites import SUITES

    attrs = {k: _attr(h, k, t) for k, t in _ATTRS.items()}
    if attrs["format"] != NATIVE_FORMAT:
        raise ValueError(f"attribute 'format': {attrs['format']!r}, expected {NATIVE_FORMAT!r}")
    m = _EP_RE.match(path.name)
    if m and attrs["index"] != int(m.group(1)):
        raise ValueError(f"attribute 'index': {attrs['index']}, but the file name says "
                         f"{int(m.group(1))}")
    seeds = meta["seeds"]
    if not 0 <= attrs["index"] < len(seeds):
        raise ValueError(f"attribute 'index': {attrs['index']} outside the {len(seeds)} "
                         "requested episodes of meta.json")
    if attrs["seed"] != seeds[attrs["index"]]:
        raise ValueError(f"attribute 'seed': {attrs['seed']}, meta.json says "
                         f"{seeds[attrs['index']]} for episode {attrs['index']}")
    if not meta["allow_test_seeds"] and any(s.is_test_seed(attrs["seed"]) for s in SUITES.values()):
        raise ValueError(f"attribute 'seed': {attrs['seed']} is a suite test seed")
    try:
        policy = json.loads(attrs["policy_json"])
    except json.JSONDecodeError as e:
        raise ValueError(f"attribute 'policy_json': not JSON ({e})") from None
    if policy != meta["policy"]:
        raise ValueError("attribute 'policy_json': another policy than meta.json's "
                         f"{meta['policy'].get('policy_id')!r}")
    keys = set(h.keys())
    want = set(EPISODE_KEYS) | (set(EXTRA_KEYS) if meta["extras"] else set())
    missing = sorted(want - keys)
    if missing:
        raise ValueError(f"missing field(s) {missing}")
    extra = sorted(k for k in keys - want if not (meta["extras"] and k.startswith("internals.")))
    if extra:
        raise ValueError(f"unexpected field(s) {extra}")
    n, D, A = len(meta["agents"]), meta["obs_dim"], action_dim(meta)
    T = None
    file_size = path.stat().st_size
    stored = 0
    for k in sorted(keys, key=lambda k: (k != "rewards", k)):  # rewards first: it fixes T
        d = h[k]
        if not isinstance(d, h5py.Dataset):
            raise ValueError(f"field {k!r}: not an array")
        dtype, rows, tail = SCHEMA.get(k, ("float32", "T", ("N", None)))
        if d.dtype != np.dtype(dtype):
            raise ValueError(f"field {k!r}: dtype {d.dtype}, expected {dtype}")
        shape = d.shape  # on disk: (N, ..., rows)
        if T is None:
            if len(shape) != 2:
                raise ValueError(f"field 'rewards': stored shape {shape}, expected (N, T)")
            T = shape[-1]
            if T > meta["max_steps"]:
                raise ValueError(f"field 'rewards': {T} steps declared, meta.json allows at "
                                 f"most {meta['max_steps']}")
        want_rows = T + 1 if rows == "T1" else T
        if tail[-1] is None:  # internals: (N, any..., T)
            ok = len(shape) >= 2 and shape[0] == n and shape[-1] == want_rows
        else:
            full = tuple({"N": n, "D": D, "A": A}.get(a, a) for a in tail) + (want_rows,)
            ok = shape == full
        if not ok:
            expect = f"(N={n}, ..., {want_rows})" if tail[-1] is None else str(full)
            raise ValueError(f"field {k!r}: stored shape {shape}, expected {expect} (agents, "
                             f"{'width, ' if 'D' in tail or 'A' in tail else ''}"
                             f"{'T+1' if rows == 'T1' else 'T'} steps, time last)")
        size = d.id.get_storage_size()
        stored += size
        if d.nbytes > MAX_DEFLATE_RATIO * size + 4096:
            raise ValueError(f"field {k!r}: declares {d.nbytes} bytes but stores {size}: "
                             "more than deflate can compress")
    if stored > file_size:
        raise ValueError(f"arrays store {stored} bytes, more than the file's {file_size}")
    try:
        Scenario.from_dict(json.loads(attrs["scenario_json"]))
    except (ValueError, TypeError, KeyError, json.JSONDecodeError) as e:
        raise ValueError(f"attribute 'scenario_json': {' '.join(str(e).split())[:200]}") from None
    return attrs


def _read(path: Path, meta: dict[str, Any], data: bool | tuple[str, ...]
          ) -> tuple[dict, dict[str, NDArray]]:
    """Check, then read every array (``data=True``), the arrays named (a tuple) or none."""
    import h5py

    with h5py.File(path, "r") as h:
        attrs = _check_open(h, path, meta)
        keys = list(h.keys()) if data is True else list(data or ())
        arrays = {k: np.moveaxis(h[k][()], -1, 0) for k in keys}
    return attrs, arrays


def check_episode_file(path: str | Path, meta: dict[str, Any], data: bool = True) -> str | None:
    """Why an episode file cannot be part of the dataset ``meta`` describes (naming the
    field), or None. Checks the schema and the consistency rules of the module docstring
    before reading any array; with ``data``, then reads (decompresses and checksums)
    every array."""
    try:
        _read(Path(path), meta, data)
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as e:
        return " ".join(str(e).split())[:300] or type(e).__name__
    return None


def read_episode(path: str | Path, meta: dict[str, Any],
                 keys: tuple[str, ...] | None = None) -> NativeEpisode:
    """Load one episode file of the dataset ``meta`` describes (checked first): every
    array, or only those named in ``keys``.

    Raises:
        ValueError: the file is malformed or corrupted (naming the file and why).
    """
    path = Path(path)
    try:
        attrs, d = _read(path, meta, True if keys is None else tuple(keys))
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as e:
        raise ValueError(f"{path}: unreadable episode file ({' '.join(str(e).split())[:300]})"
                         ) from None
    arrays = {k: v for k, v in d.items() if not k.startswith("internals.")}
    internals = {k.split(".", 1)[1]: v for k, v in d.items() if k.startswith("internals.")}
    return NativeEpisode(attrs["index"], attrs["seed"], list(meta["agents"]), arrays, internals,
                         json.loads(attrs["scenario_json"]), json.loads(attrs["policy_json"]),
                         attrs["package_version"])


@dataclass
class NativeDataset:
    """A native dataset directory: the complete episodes and what was left over.

    Attributes:
        path: the directory.
        meta: contents of ``meta.json`` (checked by :func:`check_meta`).
        episode_files: complete, checked episode files, by index.
        partial_files: temporary files of episodes that were being written (ignored).
        unreadable_files: ``ep*.h5`` files that are corrupt, malformed or inconsistent
            with ``meta.json`` (ignored); ``problems[path]`` says why, naming the field.
    """

    path: Path
    meta: dict[str, Any]
    episode_files: list[Path]
    partial_files: list[Path] = field(default_factory=list)
    unreadable_files: list[Path] = field(default_factory=list)
    problems: dict[Path, str] = field(default_factory=dict)

    @property
    def agents(self) -> list[str]:
        """Agent names, in the order of the agent axis."""
        return list(self.meta["agents"])

    @property
    def num_episodes(self) -> int:
        """Number of complete episodes."""
        return len(self.episode_files)

    @property
    def num_requested(self) -> int:
        """Episodes ``meta.json`` asks for."""
        return int(self.meta["episodes_requested"])

    @property
    def complete(self) -> bool:
        """Every requested episode is present and readable."""
        return self.num_episodes == self.num_requested

    @property
    def num_transitions(self) -> int:
        """Joint transitions (steps of the whole team) of the complete episodes."""
        import h5py

        total = 0
        for p in self.episode_files:
            with h5py.File(p, "r") as h:
                total += int(h["rewards"].shape[-1])
        return total

    def __len__(self) -> int:
        return self.num_episodes

    def __getitem__(self, i: int) -> NativeEpisode:
        return read_episode(self.episode_files[i], self.meta)

    def __iter__(self) -> Iterator[NativeEpisode]:
        for p in self.episode_files:
            yield read_episode(p, self.meta)

    @property
    def seeds(self) -> list[int]:
        """Seeds of the complete episodes, by index."""
        return [self.meta["seeds"][int(_EP_RE.match(p.name).group(1))] for p in self.episode_files]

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


def load_dataset(path: str | Path, warn: bool = True, verify: bool = True) -> NativeDataset:
    """Open a native dataset directory; report (and warn) if episodes are missing.

    Every ``ep*.h5`` file is checked against ``meta.json`` (:func:`check_episode_file`);
    with ``verify`` its arrays are also read, so a corrupted chunk is found here and the
    file listed as unreadable. Files that fail are not returned. An episode whose seed
    another file already holds is refused too.

    Raises:
        FileNotFoundError: no ``meta.json`` in ``path``.
        ValueError: ``meta.json`` is not a native dataset description (naming the field).
    """
    path = Path(path)
    mp = path / "meta.json"
    if not mp.is_file():
        raise FileNotFoundError(f"{path}: no meta.json, not a native uav-attitude dataset")
    try:
        meta = json.loads(mp.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{mp}: not valid JSON ({e})") from None
    check_meta(meta, mp)
    files, partial, bad, problems, seen = [], [], [], {}, set()
    for p in sorted(path.iterdir()):
        if _EP_RE.match(p.name):
            why = check_episode_file(p, meta, data=verify)
            idx = int(_EP_RE.match(p.name).group(1))
            if why is None and idx in seen:
                why = "duplicate episode index"
            if why is None:
                files.append(p)
                seen.add(idx)
            else:
                bad.append(p)
                problems[p] = why
        elif _TMP_RE.match(p.name):
            partial.append(p)
    ds = NativeDataset(path, meta, files, partial, bad, problems)
    if warn and (not ds.complete or ds.unreadable_files):
        warnings.warn(f"{path}: {ds.summary()}", stacklevel=2)
    return ds
