"""The one parallel runner: evaluation, data generation and the reproduction use it.

:func:`run_tasks` maps ``fn(context, task)`` over ``tasks`` and returns the results **in
task order**, whatever order they complete in, with a progress bar that advances as
tasks complete. ``context`` is shipped to each worker once (not with every task).

Backends (``backend=``):

* ``"local"`` (default): this process for ``workers <= 1``, else a process pool. Workers
  exit when their parent dies (``PR_SET_PDEATHSIG`` on Linux, and a watchdog thread that
  polls the parent pid everywhere), so killing the parent leaves no orphans.
* ``"ray"``: Ray tasks on a local instance or a cluster (``address=``); see
  :mod:`uav_attitude_env.ray_backend` (installed with the ``[ray]`` extra).

A task that raises is reported as :class:`TaskError` naming the task (``describe(task)``),
and no partial result is returned: callers write their outputs only after
:func:`run_tasks` returned.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from uav_attitude_env.errors import TaskError

__all__ = ["run_tasks", "TaskError", "BACKENDS", "MAX_WORKERS"]

BACKENDS = ("local", "ray")
#: upper bound on worker processes (a typo like --workers 2000 must not fork-bomb the box)
MAX_WORKERS = 256

_CONTEXT: dict[str, Any] = {}


def _watch_parent(ppid: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != ppid:
            os._exit(1)


def _worker_init(context: Any, ppid: int) -> None:
    """Process-pool initializer: die with the parent, then install the context."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except OSError:
            pass
    if os.getppid() != ppid:  # the parent died before we got here
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True).start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _CONTEXT["value"] = context


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the tasks not started and end the workers now (Ctrl-C, a failed task): the
    pool's own shutdown would wait for every running and already-queued task."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown drops them
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()


def _call(fn: Callable[[Any, Any], Any], task: Any) -> Any:
    return fn(_CONTEXT["value"], task)


def run_tasks(fn: Callable[[Any, Any], Any], tasks: Sequence[Any], context: Any = None, *,
              workers: int = 1, progress: bool = True, desc: str = "", unit: str = "task",
              weight: Callable[[Any], int] = lambda task: 1,
              describe: Callable[[Any], str] = repr, start_method: str | None = None,
              backend: str = "local", address: str | None = None,
              on_result: Callable[[int, Any], Any] | None = None) -> list[Any]:
    """``[fn(context, task) for task in tasks]``, in parallel, in task order.

    Args:
        fn: a module-level (picklable) function ``fn(context, task) -> result``.
        tasks: the work items.
        context: data every task needs (suite, policy spec, …), sent to each worker once.
        workers: processes (local) or CPUs to use (Ray: concurrent tasks); ``1`` runs in
            this process.
        progress: show a tqdm bar on stderr, advancing by ``weight(task)`` per task.
        desc, unit: progress-bar label and unit.
        describe: how a failing task is named in :class:`TaskError`.
        start_method: ``fork``/``spawn``/``forkserver`` for local workers (default: fork
            where available).
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``ray`` backend only; None starts a local instance).
        on_result: called in this process as each task completes, ``on_result(i, result)``
            (completion order; e.g. to write an episode file at once); its return value
            replaces the result in the returned list.

    Raises:
        TaskError: a task raised (the first failure, naming the task).
        ValueError: bad ``workers``, ``backend`` or ``address`` combination.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers: must be an integer in [1, {MAX_WORKERS}], got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} not in {list(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError("address: only used with backend='ray'")
    tasks = list(tasks)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(weight(t) for t in tasks), desc=desc, unit=unit, file=sys.stderr)
    results: list[Any] = [None] * len(tasks)

    def done(i: int, res: Any) -> None:
        results[i] = res if on_result is None else on_result(i, res)
        if bar is not None:
            bar.update(weight(tasks[i]))

    try:
        if backend == "ray":
            from uav_attitude_env.ray_backend import run_ray

            for i, res in run_ray(fn, tasks, context, workers, address, describe):
                done(i, res)
        elif workers <= 1 or len(tasks) <= 1:
            for i, t in enumerate(tasks):
                try:
                    res = fn(context, t)
                except Exception as e:
                    raise TaskError(f"task {describe(t)} failed: {type(e).__name__}: {e}") from e
                done(i, res)
        else:
            method = start_method or ("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                                     initializer=_worker_init,
                                     initargs=(context, os.getpid())) as pool:
                futs = {pool.submit(_call, fn, t): i for i, t in enumerate(tasks)}
                pending = set(futs)
                try:
                    while pending:
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for f in finished:
                            i = futs[f]
                            try:
                                res = f.result()
                            except Exception as e:
                                raise TaskError(f"task {describe(tasks[i])} failed: "
                                                f"{type(e).__name__}: {e}") from e
                            done(i, res)
                except BaseException:
                    _stop_pool(pool)
                    raise
    finally:
        if bar is not None:
            bar.close()
    return results
