"""The Ray backend of :func:`uav_attitude_env.parallel.run_tasks` (``backend="ray"``).

Installed with the ``[ray]`` extra (``ray`` core only; it pins no gymnasium). Each task
runs as one Ray task; the shared ``context`` is put in the object store once and passed by
reference. At most ``workers`` tasks are in flight, so ``--workers`` sets the parallelism
on a cluster as it does locally. Results are yielded as they complete, with their task
index; :func:`~uav_attitude_env.parallel.run_tasks` puts them back in task order, so
results are identical to the local backend's (every task is a deterministic function of
its inputs).

* ``address=None`` starts a private local instance with ``num_cpus=workers`` whose files
  stay under ``<tmp>/uav_attitude_env/ray`` (``_temp_dir``), and shuts it down afterwards.
  It keeps Ray's token authentication on, with a random token in that folder
  (``RAY_AUTH_TOKEN_PATH``; file mode 0600) instead of ``~/.ray/auth_token``, unless the
  caller set ``RAY_AUTH_TOKEN``/``RAY_AUTH_TOKEN_PATH`` or ``RAY_AUTH_MODE=disabled``.
* ``address="HOST:PORT"`` (or ``ray://HOST:PORT``) joins a running cluster (``ray start
  --head --port=PORT`` on the head node), with the cluster's own authentication setup
  (its token in ``~/.ray/auth_token`` or ``RAY_AUTH_TOKEN_PATH``, as ``ray start``
  printed). The address is probed first, so a wrong one
  fails in seconds with a one-line message instead of Ray's long retry loop. The package
  must be installed on every node.
* If this process already called ``ray.init`` and ``address`` is None, that instance is
  used as it is and left running.

A task whose worker dies is retried by Ray (``max_retries``); a task that raises is
reported as :class:`~uav_attitude_env.parallel.TaskError` naming the task, and the
remaining tasks are cancelled.
"""

from __future__ import annotations

import os
import socket
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = ["run_ray", "start_ray", "import_ray", "check_address", "ray_temp_dir", "MAX_RETRIES"]

#: times Ray re-runs a task whose worker process died (not a task that raised)
MAX_RETRIES = 3
INSTALL_HINT = "the Ray backend needs ray: pip install 'uav-attitude-env[ray]'"


def ray_temp_dir() -> Path:
    """Where a local instance keeps its session files: ``<tmp>/uav_attitude_env/ray``, or
    ``/tmp/uav_attitude_env-<uid>/ray`` when the temp folder's path is too long for the
    Unix sockets Ray puts below it (107 bytes, of which the session takes ~64)."""
    d = Path(tempfile.gettempdir()) / "uav_attitude_env" / "ray"
    if len(str(d)) > 40 and Path("/tmp").is_dir():
        d = Path("/tmp") / f"uav_attitude_env-{os.getuid()}" / "ray"
    return d


def check_address(address: str, timeout: float = 3.0) -> tuple[str, int]:
    """Parse ``HOST:PORT`` / ``ray://HOST:PORT`` and check something listens there.

    Raises:
        ValueError: malformed address, or nothing accepts connections at it.
    """
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"--address: expected HOST:PORT, got {address!r}")
    rest = address.strip()
    if rest.startswith("ray://"):
        rest = rest[len("ray://"):]
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"--address: expected HOST:PORT (or ray://HOST:PORT) with a port in "
                         f"[1, 65535], got {address!r}")
    port = int(port_text)
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=timeout):
            pass
    except OSError as e:
        raise ValueError(f"--address {address}: no Ray cluster reachable ({e.strerror or e}); "
                         f"start one with `ray start --head --port={port}` or leave --address "
                         f"out to run on a local instance") from None
    return host, port


def import_ray() -> Any:
    """``import ray``, or a RuntimeError giving the pip command."""
    try:
        import ray
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    return ray


def start_ray(num_cpus: int, address: str | None = None,
              env_vars: dict[str, str] | None = None) -> bool:
    """Start a private local instance (``address=None``) or join a cluster; return whether
    this call started it (and the caller must ``ray.shutdown()``). An instance this process
    already started is reused as it is.

    Args:
        num_cpus: CPUs of a local instance (ignored when joining a cluster).
        address: ``HOST:PORT`` of a running cluster (probed first), or None.
        env_vars: set in every worker (``runtime_env``), e.g. the training-context flag.
    """
    ray = import_ray()
    if address is None and ray.is_initialized():
        return False
    if address is None:
        _local_token()
    _reload_token()
    kw: dict[str, Any] = dict(log_to_driver=False, logging_level="warning")
    if env_vars:
        kw["runtime_env"] = {"env_vars": dict(env_vars)}
    if address is None:
        tmp = ray_temp_dir()
        tmp.mkdir(parents=True, exist_ok=True)
        # address="local": a new instance even if `ray start` runs on this machine
        ray.init(address="local", num_cpus=num_cpus, _temp_dir=str(tmp),
                 include_dashboard=False, **kw)
    else:
        check_address(address)
        ray.init(address=address, **kw)
    return True


def _reload_token() -> None:
    """Ray keeps the first auth token it loads for the life of the process; drop that cache
    so this start uses the token the environment names now (a private instance, then a
    cluster with its own token, in one process)."""
    try:
        from ray._raylet import AuthenticationTokenLoader
    except ImportError:  # a Ray without token authentication
        return
    AuthenticationTokenLoader.instance().reset_cache()


def _local_token() -> None:
    """Point Ray at a private token file under :func:`ray_temp_dir` (created once, 0600),
    unless the caller gave a token or turned authentication off."""
    if ("RAY_AUTH_TOKEN" in os.environ or "RAY_AUTH_TOKEN_PATH" in os.environ
            or os.environ.get("RAY_AUTH_MODE") == "disabled"):
        return
    import secrets

    path = ray_temp_dir() / "auth_token"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.stat().st_size == 0:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(secrets.token_hex(32))
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(path)


def _run_one(fn: Callable[[Any, Any], Any], context: Any, task: Any) -> Any:
    return fn(context, task)


def run_ray(fn: Callable[[Any, Any], Any], tasks: Sequence[Any], context: Any, workers: int,
            address: str | None, describe: Callable[[Any], str]) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, fn(context, tasks[index]))`` as Ray tasks complete.

    Raises:
        RuntimeError: ray is not installed (the message gives the pip command).
        ValueError: ``address`` is malformed or unreachable.
        TaskError: a task raised; the message names it with ``describe``.
    """
    from uav_attitude_env.parallel import TaskError

    ray = import_ray()
    owned = start_ray(workers, address)
    remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_run_one)
    pending: dict[Any, int] = {}
    try:
        fn_ref, ctx_ref = ray.put(fn), ray.put(context)
        queue = iter(enumerate(tasks))

        def submit() -> None:
            for i, t in queue:
                pending[remote.remote(fn_ref, ctx_ref, t)] = i
                if len(pending) >= workers:
                    return

        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            ref = ready[0]
            i = pending.pop(ref)
            try:
                res = ray.get(ref)
            except ray.exceptions.RayTaskError as e:
                cause = e.cause if getattr(e, "cause", None) is not None else e
                raise TaskError(f"task {describe(tasks[i])} failed: "
                                f"{type(cause).__name__}: {cause}") from e
            except ray.exceptions.RayError as e:  # worker died more than MAX_RETRIES times, …
                raise TaskError(f"task {describe(tasks[i])} failed on Ray after "
                                f"{MAX_RETRIES} retries: {type(e).__name__}: {e}") from e
            submit()
            yield i, res
    finally:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # already finished or gone
                pass
        if owned:
            ray.shutdown()
