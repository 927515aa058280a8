"""Exceptions shared by modules that must not import each other.

:class:`TaskError` is raised by both backends of
:func:`uav_attitude_env.parallel.run_tasks` (the process pool in ``parallel`` and Ray in
``ray_backend``); it lives here so that neither backend imports the other for it.
"""

from __future__ import annotations

__all__ = ["TaskError"]


class TaskError(RuntimeError):
    """A task failed; the message names it (entry, seed, …) and the cause."""
