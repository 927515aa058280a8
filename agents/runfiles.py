"""What a training run wrote, so that resuming and overwriting touch only that.

* Every SB3 checkpoint and ``model.zip`` a run saves is recorded with its SHA-256 in
  ``OUT/checkpoints.json`` (:func:`save_model`). ``--resume`` unpickles a checkpoint only
  if it lies in the run's directory and its hash matches the record
  (:func:`check_resume`); any other file needs ``trust_pickle`` (``--trust-pickle``),
  because unpickling runs code from the file.
* ``--overwrite`` removes only files and folders named as a run names them
  (:func:`remove_run`), never a whole ``logs/`` or ``checkpoints/`` folder that may hold
  other things; emptied folders are removed.

Trust model (docs/agents.md): the record guards against resuming from a file that another
run or person made; it is not a signature — whoever can write ``OUT`` can rewrite it.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

from uav_attitude_env.io import file_sha256, read_json, write_json

__all__ = ["RECORD_FILE", "save_model", "check_resume", "remove_run", "sha256_of"]

RECORD_FILE = "checkpoints.json"
_FORMAT = "uav-attitude-checkpoints/1"
#: top-level files of a run directory
_RUN_FILES = ("model.zip", "config.json", "bc_summary.json", "agent.json", "policy.pt",
              "vecnormalize.json", "selection.csv", RECORD_FILE)
_AGENT_FILES = ("agent.json", "policy.pt")
_CKPT_FILE = re.compile(r"(model|vecnormalize)_\d+_steps\.(zip|json)")
_RLLIB_CKPT = re.compile(r"rllib_\d+")
_LOG_SEGMENT = re.compile(r"from_\d{9}")


sha256_of = file_sha256  # the one implementation is uav_attitude_env.io.file_sha256


def _records(out: Path) -> dict[str, str]:
    p = out / RECORD_FILE
    if not p.is_file():
        return {}
    try:
        d = read_json(p)
    except ValueError:
        return {}
    files = d.get("files") if isinstance(d, dict) and d.get("format") == _FORMAT else None
    return {k: v for k, v in files.items() if isinstance(v, str)} if isinstance(files, dict) \
        else {}


def save_model(model: Any, path: str | Path, out: str | Path) -> Path:
    """``model.save(path)`` and record the file's SHA-256 in ``out/checkpoints.json``."""
    path, out = Path(path), Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(path))
    rec = _records(out)
    rec[path.resolve().relative_to(out.resolve()).as_posix()] = sha256_of(path)
    write_json(out / RECORD_FILE, {"format": _FORMAT, "files": rec})
    return path


def check_resume(out: str | Path, ckpt: Path, trust_pickle: bool = False) -> None:
    """Raise ``ValueError`` unless ``ckpt`` is a checkpoint the run in ``out`` wrote
    (recorded SHA-256 matches) or ``trust_pickle`` is set."""
    if trust_pickle:
        return
    out = Path(out)
    why = "it lies outside the run directory"
    try:
        rel = ckpt.resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        rel = None
    if rel is not None:
        want = _records(out).get(rel)
        why = (f"{out / RECORD_FILE} has no record of it" if want is None else
               "its SHA-256 differs from the one the run recorded")
        if want is not None and sha256_of(ckpt) == want:
            return
    raise ValueError(f"resume: refusing to unpickle {ckpt}: {why} (unpickling runs code from "
                     "the file); resume from a checkpoint this run wrote, or pass "
                     "--trust-pickle (trust_pickle=True) for a file you made yourself")


def _remove_agent_dir(d: Path) -> None:
    for name in _AGENT_FILES:
        (d / name).unlink(missing_ok=True)
    _rmdir_if_empty(d)


def _rmdir_if_empty(d: Path) -> None:
    try:
        d.rmdir()
    except OSError:  # missing, or holds files the run did not make
        pass


def remove_run(out: str | Path) -> None:
    """Delete what a training run made in ``out`` (by the run's own file names) and
    nothing else; folders the run uses are removed only if that leaves them empty."""
    out = Path(out)
    for name in _RUN_FILES:
        (out / name).unlink(missing_ok=True)
    ck = out / "checkpoints"
    if ck.is_dir() and not ck.is_symlink():
        for p in ck.iterdir():
            if p.is_file() and _CKPT_FILE.fullmatch(p.name):
                p.unlink()
            elif p.is_dir() and not p.is_symlink() and _RLLIB_CKPT.fullmatch(p.name):
                shutil.rmtree(p)
        _rmdir_if_empty(ck)
    logs = out / "logs"
    if logs.is_dir() and not logs.is_symlink():
        for p in logs.iterdir():
            if p.is_dir() and not p.is_symlink() and _LOG_SEGMENT.fullmatch(p.name):
                shutil.rmtree(p)
        (logs / "progress.csv").unlink(missing_ok=True)
        _rmdir_if_empty(logs)
    for name in ("best", ".selection"):
        if (out / name).is_dir() and not (out / name).is_symlink():
            _remove_agent_dir(out / name)
