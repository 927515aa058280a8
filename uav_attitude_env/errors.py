"""Exceptions and input checks shared by modules that must not import each other.

:class:`JobError` is raised by both backends of
:func:`uav_attitude_env.parallel.run_jobs` (the process pool in ``parallel`` and Ray in
``ray_backend``); it lives here so that neither backend imports the other for it.
:func:`check_real` refuses complex numbers, which numpy would silently truncate to their
real part when converting to float. :func:`check_int`, :func:`check_number` and
:func:`frozen_array` are the field checks of the frozen dataclasses (``ValueError`` naming
the field).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["JobError", "check_real", "check_int", "check_number", "frozen_array"]


class JobError(RuntimeError):
    """A job of :func:`~uav_attitude_env.parallel.run_jobs` failed; the message names it (entry, seed, …) and the cause."""


def check_real(x: Any, field: str) -> None:
    """Raise ``TypeError`` naming ``field`` if ``x`` (an array, a number, or nested
    lists/tuples/dicts of them) holds a complex number."""
    stack = [x]
    while stack:
        v = stack.pop()
        if isinstance(v, np.ndarray):
            if v.dtype.kind == "c":
                raise TypeError(f"{field}: complex values are not allowed, got dtype {v.dtype}")
            if v.dtype == object:
                stack.extend(v.ravel().tolist())
        elif isinstance(v, (complex, np.complexfloating)):
            raise TypeError(f"{field}: complex values are not allowed, got {v!r}")
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            stack.extend(v)


def check_int(v: Any, name: str, lo: int, hi: int) -> int:
    """An integer (not a bool, not a float) in ``[lo, hi]``, or ``ValueError`` naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{name}: must be an integer, got {v!r}")
    if not lo <= int(v) <= hi:
        raise ValueError(f"{name}: must lie in [{lo}, {hi}], got {v}")
    return int(v)


def check_number(v: Any, name: str, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False) -> float:
    """A finite real number (not a bool) within bounds, or ``ValueError`` naming ``name``."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: must be a number, got {v!r}")
    v = float(v)
    if not np.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"{name}: must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise ValueError(f"{name}: must be <= {hi:g}, got {v:g}")
    return v


def frozen_array(x: Any, name: str, shape: tuple[int, ...] | None = None) -> NDArray[np.float64]:
    """A read-only float64 copy of ``x`` (of ``shape`` if given), all finite, or
    ``ValueError`` naming ``name``."""
    try:
        a = np.array(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    a.setflags(write=False)
    return a
