"""The one parallel runner: evaluation, data generation and the reproduction use it.

:func:`run_jobs` maps ``fn(context, job)`` over ``jobs`` and returns the results **in
job order**, whatever order they complete in, with a progress bar that advances as
jobs complete. ``context`` is shipped to each worker once (not with every job).

Backends (``backend=``):

* ``"local"`` (default): this process for ``workers <= 1``, else a process pool. Workers
  exit when their parent dies (``PR_SET_PDEATHSIG`` on Linux, and a watchdog thread that
  polls the parent pid everywhere), so killing the parent leaves no orphans.
* ``"ray"``: each job a Ray task on a local instance or a cluster (``address=``); see
  :mod:`uav_attitude_env.ray_backend` (installed with the ``[ray]`` extra).

"Job" is the unit of parallel work throughout the package (a "task" is the
observation/reward specification of :mod:`uav_attitude_env.task`). The names of release
0.2, ``run_tasks`` and ``TaskError``, still import, with a ``DeprecationWarning``.

A job that raises is reported as :class:`JobError` naming the job (``describe(job)``),
and no partial result is returned: callers write their outputs only after
:func:`run_jobs` returned.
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

from uav_attitude_env.errors import JobError

__all__ = ["run_jobs", "JobError", "BACKENDS", "MAX_WORKERS"]

BACKENDS = ("local", "ray")
#: release-0.2 names → their current ones (module ``__getattr__`` below)
_RENAMED = {"run_tasks": "run_jobs", "TaskError": "JobError"}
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
    """Cancel the jobs not started and end the workers now (Ctrl-C, a failed job): the
    pool's own shutdown would wait for every running and already-queued job."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown drops them
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()


def _call(fn: Callable[[Any, Any], Any], job: Any) -> Any:
    return fn(_CONTEXT["value"], job)


def run_jobs(fn: Callable[[Any, Any], Any], jobs: Sequence[Any], context: Any = None, *,
              workers: int = 1, progress: bool = True, desc: str = "", unit: str = "job",
              weight: Callable[[Any], int] = lambda job: 1,
              describe: Callable[[Any], str] = repr, start_method: str | None = None,
              backend: str = "local", address: str | None = None,
              on_result: Callable[[int, Any], Any] | None = None) -> list[Any]:
    """``[fn(context, job) for job in jobs]``, in parallel, in job order.

    Args:
        fn: a module-level (picklable) function ``fn(context, job) -> result``.
        jobs: the work items.
        context: data every job needs (suite, policy spec, …), sent to each worker once.
        workers: processes (local) or CPUs to use (Ray: concurrent jobs); ``1`` runs in
            this process.
        progress: show a tqdm bar on stderr, advancing by ``weight(job)`` per job.
        desc, unit: progress-bar label and unit.
        describe: how a failing job is named in :class:`JobError`.
        start_method: ``fork``/``spawn``/``forkserver`` for local workers (default: fork
            where available).
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``ray`` backend only; None starts a local instance).
        on_result: called in this process as each job completes, ``on_result(i, result)``
            (completion order; e.g. to write an episode file at once); its return value
            replaces the result in the returned list.

    Raises:
        JobError: a job raised (the first failure, naming the job).
        ValueError: bad ``workers``, ``backend`` or ``address`` combination.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers: must be an integer in [1, {MAX_WORKERS}], got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} not in {list(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError("address: only used with backend='ray'")
    jobs = list(jobs)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=sum(weight(t) for t in jobs), desc=desc, unit=unit, file=sys.stderr)
    results: list[Any] = [None] * len(jobs)

    def done(i: int, res: Any) -> None:
        results[i] = res if on_result is None else on_result(i, res)
        if bar is not None:
            bar.update(weight(jobs[i]))

    try:
        if backend == "ray":
            from uav_attitude_env.ray_backend import run_ray

            for i, res in run_ray(fn, jobs, context, workers, address, describe):
                done(i, res)
        elif workers <= 1 or len(jobs) <= 1:
            for i, t in enumerate(jobs):
                try:
                    res = fn(context, t)
                except Exception as e:
                    raise JobError(f"job {describe(t)} failed: {type(e).__name__}: {e}") from e
                done(i, res)
        else:
            method = start_method or ("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                                     initializer=_worker_init,
                                     initargs=(context, os.getpid())) as pool:
                futs = {pool.submit(_call, fn, t): i for i, t in enumerate(jobs)}
                pending = set(futs)
                try:
                    while pending:
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for f in finished:
                            i = futs[f]
                            try:
                                res = f.result()
                            except Exception as e:
                                raise JobError(f"job {describe(jobs[i])} failed: "
                                                f"{type(e).__name__}: {e}") from e
                            done(i, res)
                except BaseException:
                    _stop_pool(pool)
                    raise
    finally:
        if bar is not None:
            bar.close()
    return results


def __getattr__(name: str) -> Any:
    """The release-0.2 names (``run_tasks``, ``TaskError``), with a ``DeprecationWarning``."""
    if name in _RENAMED:
        import warnings
        warnings.warn(f"uav_attitude_env.parallel.{name} is renamed {_RENAMED[name]}",
                      DeprecationWarning, stacklevel=2)
        return globals()[_RENAMED[name]]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
