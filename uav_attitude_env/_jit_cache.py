"""Numba on-disk cache keyed by the package sources.

Numba's ``cache=True`` only checks the file that *defines* a kernel. Our fused kernels
inline helpers from other modules (``simulator._step_rows`` inlines ``dynamics`` and
``task`` kernels), so after editing a helper the cached fused kernel would silently run the
old code. We therefore point numba's cache at a directory named after a hash of all
package sources (this package and ``baselines``): any edit selects a fresh cache.

Nothing happens if the user set ``NUMBA_CACHE_DIR`` themselves. Must be imported before
any kernel is defined (``uav_attitude_env/__init__.py`` does it first).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def source_hash() -> str:
    """Short SHA-256 over the ``.py`` files of ``uav_attitude_env`` and ``baselines``."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for pkg in ("uav_attitude_env", "baselines"):
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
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
