"""Exceptions and input checks shared by modules that must not import each other.

:class:`TaskError` is raised by both backends of
:func:`uav_attitude_env.parallel.run_tasks` (the process pool in ``parallel`` and Ray in
``ray_backend``); it lives here so that neither backend imports the other for it.
:func:`check_real` refuses complex numbers, which numpy would silently truncate to their
real part when converting to float.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["TaskError", "check_real"]


class TaskError(RuntimeError):
    """A task failed; the message names it (entry, seed, …) and the cause."""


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
