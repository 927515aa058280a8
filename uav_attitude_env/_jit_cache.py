"""Numba on-disk cache keyed by the package sources.

Numba's ``cache=True`` only checks the file that *defines* a kernel. Our fused kernels
inline helpers from other modules (``simulator.step_rows`` inlines ``dynamics`` and
``task`` kernels), so after editing a helper the cached fused kernel would silently run the
old code. We therefore point numba's cache at a directory named after a hash of all
package sources (``uav_attitude_env`` with its ``baselines`` subpackage, wherever that is
installed from): any edit selects a fresh cache.

Nothing happens if the user set ``NUMBA_CACHE_DIR`` themselves. Must be imported before
any kernel is defined (``uav_attitude_env/__init__.py`` does it first).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path


def _source_dirs() -> list[Path]:
    """This package's directory and, if it lives elsewhere (an editable install maps the
    repository's top-level ``baselines/`` folder), the ``baselines`` subpackage's."""
    here = Path(__file__).resolve().parent
    dirs = [here]
    try:
        spec = importlib.util.find_spec("uav_attitude_env.baselines")
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        b = Path(spec.origin).resolve().parent
        if here not in b.parents:
            dirs.append(b)
    return dirs


def source_hash() -> str:
    """Short SHA-256 over the ``.py`` files of the package (see :func:`_source_dirs`)."""
    h = hashlib.sha256()
    for d in _source_dirs():
        for f in sorted(d.rglob("*.py")):
            h.update(f.relative_to(d.parent).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(base / "uav_attitude_env" / "numba" / source_hash())
    import numba

    numba.config.reload_config()


configure()
