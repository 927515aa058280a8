"""Strict JSON and atomic files: how the project writes everything it writes.

* :func:`to_jsonable` turns numpy scalars and arrays, tuples and nested containers into
  plain JSON types; non-finite floats become ``None`` (JSON ``null``), never the
  non-standard ``NaN``/``Infinity`` tokens.
* :func:`write_json` writes strict JSON atomically: a temporary file beside the target,
  then ``os.replace``; on any error the temporary file is removed and the target is left
  as it was.
* :func:`atomic_path` is the same guarantee for writers that need a path (``np.savez``,
  ``fig.savefig``, a directory).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["to_jsonable", "dumps", "write_json", "read_json", "atomic_path", "check_writable", "file_sha256"]


def to_jsonable(x: Any) -> Any:
    """numpy scalars/arrays, tuples and nested containers → plain JSON types (NaN/inf → None)."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, np.generic):
        return to_jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if x is None or isinstance(x, (str, int, float, bool)):
        return x
    return repr(x)


def dumps(obj: Any, indent: int | None = 1) -> str:
    """Strict JSON text of ``obj`` (after :func:`to_jsonable`)."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, ensure_ascii=False)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On an exception the temporary file (or directory) is deleted and ``path`` is left as
    it was. ``directory=True`` yields a fresh temporary directory that replaces a
    directory ``path`` (an existing one is removed only after the new one is complete).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if directory:
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    else:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        tmp = Path(name)
    # mkstemp/mkdtemp create 0600/0700; the result gets the permissions a plain open() or
    # mkdir() would give (0666/0777 minus the umask)
    os.chmod(tmp, (0o777 if directory else 0o666) & ~_umask())
    try:
        yield tmp
        if directory:
            old = None
            if path.exists():
                old = path.with_name(f".{path.name}.old{os.getpid()}")
                os.replace(path, old)
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        if directory:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        raise


def write_json(path: str | Path, obj: Any, indent: int | None = 1) -> Path:
    """Write ``obj`` as strict JSON, atomically (see module docstring)."""
    text = dumps(obj, indent) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def read_json(path: str | Path) -> Any:
    """Read a JSON file (``null`` stays ``None``).

    Raises:
        ValueError: the file is not valid JSON (naming the file and the position).
    """
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise ValueError(f"{path}: not valid JSON ({type(e).__name__}: {e})") from None


def check_writable(path: str | Path, directory: bool = False) -> Path:
    """Check, before any work, that ``path`` (a file, or a directory) could be written.

    Nothing is created: the deepest existing ancestor must be a writable directory (the
    writer creates the missing ones later). Raises ``ValueError`` naming the path and the
    reason (an existing directory where a file is wanted, a file where a directory is
    wanted or in the way of one, no write permission).
    """
    path = Path(path)
    if directory:
        if path.exists() and not path.is_dir():
            raise ValueError(f"{path}: exists and is not a directory")
    elif path.is_dir():
        raise ValueError(f"{path}: is a directory, expected a file path")
    anc = path if directory and path.exists() else path.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise ValueError(f"{path}: cannot be created, {anc} is a file, not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"{path}: not writable (no write permission in {anc})")
    return path


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
