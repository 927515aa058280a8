"""The Ray backend of :func:`uav_attitude_env.parallel.run_jobs` (``backend="ray"``).

Installed with the ``[ray]`` extra (``ray`` core only; it pins no gymnasium). Each job
runs as one Ray task; the shared ``context`` is put in the object store once and passed by
reference. At most ``workers`` jobs are in flight, so ``--workers`` sets the parallelism
on a cluster as it does locally. Results are yielded as they complete, with their job
index; :func:`~uav_attitude_env.parallel.run_jobs` puts them back in job order, so
results are identical to the local backend's (every job is a deterministic function of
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

A job whose worker dies is retried by Ray (``max_retries``); a job that raises is
reported as :class:`~uav_attitude_env.parallel.JobError` naming the job, and the
remaining jobs are cancelled.
"""

from __future__ import annotations

import contextlib
import os
import socket
import stat
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from uav_attitude_env.errors import JobError

__all__ = ["run_ray", "start_ray", "stop_ray", "import_ray", "check_address", "ray_temp_dir",
           "MAX_RETRIES"]

#: times Ray re-runs a job whose worker process died (not a job that raised)
MAX_RETRIES = 3
INSTALL_HINT = "the Ray backend needs ray: pip install 'uav-attitude-env[ray]'"


def ray_temp_dir() -> Path:
    """This user's folder for private instances: ``<tmp>/uav-attitude-ray-<uid>``, created
    0700 and checked to be a real directory owned by this user with no access for others
    (:func:`_private_dir`). The name holds a dash, so Python started in the temporary
    folder cannot import it as a package. ``/tmp`` is used instead when the temporary
    folder's path is too long for the Unix sockets Ray puts below it (107 bytes, of which
    the session takes ~64)."""
    d = Path(tempfile.gettempdir()) / f"uav-attitude-ray-{os.getuid()}"
    if len(str(d)) > 40 and Path("/tmp").is_dir():
        d = Path("/tmp") / d.name
    return _private_dir(d)


def _private_dir(d: Path) -> Path:
    """Create ``d`` with mode 0700 if missing; refuse one that is a symlink, not owned by
    this user, or open to others (a folder another user prepared for this one)."""
    try:
        os.mkdir(d, 0o700)
    except FileExistsError:
        pass
    st = os.lstat(d)
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        raise RuntimeError(f"Ray temp dir {d}: not a directory (a symlink or file is in the "
                           "way); remove it")
    if st.st_uid != os.getuid():
        raise RuntimeError(f"Ray temp dir {d}: owned by uid {st.st_uid}, not by this user "
                           f"({os.getuid()}); refusing to use it")
    if st.st_mode & 0o077:
        os.chmod(d, 0o700)  # ours, but opened up (e.g. by an old version): close it
    return d


def check_address(address: str, timeout: float = 3.0) -> tuple[str, int]:
    """Parse ``HOST:PORT`` / ``ray://HOST:PORT`` and check that a Ray head answers there
    with the token this process would use, within about ``timeout`` seconds each step.

    ``HOST:PORT`` must be a Ray GCS (``ray start --head``): one ``GetClusterId`` call is
    made with Ray's own authentication metadata. ``ray://`` is a Ray Client server: its
    gRPC channel must come up.

    Raises:
        ValueError: malformed address, nothing listening, not a Ray head, or the head
            refused the token — one line each.
    """
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"--address: expected HOST:PORT, got {address!r}")
    rest = address.strip()
    client = rest.startswith("ray://")
    if client:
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
    _probe_ray(address, f"{host}:{port}", client, timeout)
    return host, port


def _probe_ray(address: str, target: str, client: bool, timeout: float) -> None:
    """One authenticated gRPC call to the Ray head at ``target`` (see check_address)."""
    try:
        import grpc
    except ImportError:  # Ray not installed: start_ray reports it
        return
    _reload_token()
    channel = grpc.insecure_channel(target)
    try:
        if client:
            try:
                grpc.channel_ready_future(channel).result(timeout=timeout)
            except grpc.FutureTimeoutError:
                raise ValueError(f"--address {address}: something listens there but it is not "
                                 f"a Ray Client server (no gRPC answer in {timeout:g} s)"
                                 ) from None
            return
        from ray.core.generated import gcs_service_pb2, gcs_service_pb2_grpc

        metadata, has_token = _auth_metadata()
        stub = gcs_service_pb2_grpc.NodeInfoGcsServiceStub(channel)
        try:
            stub.GetClusterId(gcs_service_pb2.GetClusterIdRequest(), timeout=timeout,
                              metadata=metadata)
        except grpc.RpcError as e:
            code = e.code() if hasattr(e, "code") else None
            if code == grpc.StatusCode.UNAUTHENTICATED:
                what = "refused this process's token" if has_token else \
                    "needs a token and this process has none"
                raise ValueError(f"--address {address}: the Ray head {what} (set "
                                 "RAY_AUTH_TOKEN or RAY_AUTH_TOKEN_PATH to the cluster's "
                                 "token, as `ray start` printed)") from None
            raise ValueError(f"--address {address}: something listens there but it is not a "
                             f"Ray head (GCS) ({getattr(code, 'name', code)}); give the "
                             "port of `ray start --head --port=PORT`, or ray://HOST:10001 "
                             "for a Ray Client server") from None
    finally:
        channel.close()


def import_ray() -> Any:
    """``import ray``, or a RuntimeError giving the pip command."""
    try:
        import ray
    except ImportError:
        raise RuntimeError(INSTALL_HINT) from None
    return ray


def _auth_metadata() -> tuple[tuple[tuple[str, str], ...], bool]:
    """(gRPC metadata carrying this process's Ray token, whether there is a token)."""
    try:
        from ray._private.authentication.grpc_authentication_client_interceptor import (
            _get_authentication_metadata_tuple,
        )

        md = tuple(_get_authentication_metadata_tuple())
    except Exception:  # noqa: BLE001 - no token configured (Ray raises), or an older Ray
        return (), False
    return md, bool(md)


def start_ray(num_cpus: int, address: str | None = None,
              env_vars: dict[str, str] | None = None) -> bool:
    """Start a private local instance (``address=None``) or join a cluster; return whether
    this call started it (and the caller must call :func:`stop_ray`). An instance this
    process already started is reused as it is.

    A private instance is bound to 127.0.0.1, keeps its files in :func:`ray_temp_dir` and
    gets a fresh token (:func:`_fresh_token`) unless the caller set one.

    Args:
        num_cpus: CPUs of a local instance (ignored when joining a cluster).
        address: ``HOST:PORT`` of a running cluster (probed first), or None.
        env_vars: set in every worker (``runtime_env``), e.g. the training-context flag.
    """
    ray = import_ray()
    if address is None and ray.is_initialized():
        return False
    kw: dict[str, Any] = dict(log_to_driver=False, logging_level="warning")
    if env_vars:
        kw["runtime_env"] = {"env_vars": dict(env_vars)}
    if address is not None:
        check_address(address)
        _reload_token()
        ray.init(address=address, **kw)
        return True
    tmp = ray_temp_dir()
    _fresh_token(tmp)
    _reload_token()
    try:
        with _loopback_only():
            # address="local": a new instance even if `ray start` runs on this machine
            ray.init(address="local", num_cpus=num_cpus, _temp_dir=str(tmp),
                     _node_ip_address="127.0.0.1", include_dashboard=False, **kw)
    except BaseException:
        _drop_token()
        raise
    return True


@contextlib.contextmanager
def _loopback_only() -> Iterator[None]:
    """Make a new local instance listen on 127.0.0.1 only.

    Ray's servers (GCS, raylet) listen on loopback only when the node's IP is 127.0.0.1,
    but ``ray.init`` replaces a loopback ``_node_ip_address`` by the machine's routable IP
    unless Ray thinks it cannot form a cluster (``ENABLE_RAY_CLUSTER``, read from
    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER`` at import). Both are set to "no cluster" while the
    instance starts (the environment variable for the processes it spawns), then restored.
    """
    try:
        from ray._private import ray_constants
    except ImportError:
        ray_constants = None
    var = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
    old_env, old_flag = os.environ.get(var), getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    os.environ[var] = "0"
    if old_flag is not None:
        ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        if old_flag is not None:
            ray_constants.ENABLE_RAY_CLUSTER = old_flag
        if old_env is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = old_env


def stop_ray() -> None:
    """Shut down the instance :func:`start_ray` started and delete its private token."""
    try:
        import_ray().shutdown()
    finally:
        _drop_token()


def _reload_token() -> None:
    """Ray keeps the first auth token it loads for the life of the process; drop that cache
    so this start uses the token the environment names now (a private instance, then a
    cluster with its own token, in one process)."""
    try:
        from ray._raylet import AuthenticationTokenLoader
    except ImportError:  # a Ray without token authentication
        return
    AuthenticationTokenLoader.instance().reset_cache()


#: the private token of the instance this process started: its path, and the
#: RAY_AUTH_TOKEN_PATH it replaced
_OWN_TOKEN: dict[str, Any] = {}
_TOKEN_PREFIX = "auth_token-"


def _fresh_token(d: Path) -> None:
    """Point Ray at a new random token in ``d`` (this user's 0700 folder), created with
    ``O_CREAT | O_EXCL | O_NOFOLLOW`` and mode 0600, so no planted file or symlink is ever
    used; unless the caller gave a token or turned authentication off. Tokens left by
    processes that no longer run (SIGKILL) are deleted."""
    if ("RAY_AUTH_TOKEN" in os.environ or "RAY_AUTH_TOKEN_PATH" in os.environ
            or os.environ.get("RAY_AUTH_MODE") == "disabled"):
        return
    import secrets

    for old in d.glob(f"{_TOKEN_PREFIX}*"):
        pid = old.name[len(_TOKEN_PREFIX):].split("-")[0]
        if pid.isdigit() and not _alive(int(pid)):
            old.unlink(missing_ok=True)
    path = d / f"{_TOKEN_PREFIX}{os.getpid()}-{secrets.token_hex(8)}"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32))
    _OWN_TOKEN.update(path=path, previous=os.environ.get("RAY_AUTH_TOKEN_PATH"))
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(path)


def _drop_token() -> None:
    if not _OWN_TOKEN:
        return
    path = _OWN_TOKEN.pop("path")
    prev = _OWN_TOKEN.pop("previous")
    path.unlink(missing_ok=True)
    if os.environ.get("RAY_AUTH_TOKEN_PATH") == str(path):
        if prev is None:
            os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
        else:
            os.environ["RAY_AUTH_TOKEN_PATH"] = prev


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _run_one(fn: Callable[[Any, Any], Any], context: Any, job: Any) -> Any:
    return fn(context, job)


def run_ray(fn: Callable[[Any, Any], Any], jobs: Sequence[Any], context: Any, workers: int,
            address: str | None, describe: Callable[[Any], str]) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, fn(context, jobs[index]))`` as their Ray tasks complete.

    Raises:
        RuntimeError: ray is not installed (the message gives the pip command).
        ValueError: ``address`` is malformed or unreachable.
        JobError: a job raised; the message names it with ``describe``.
    """
    ray = import_ray()
    owned = start_ray(workers, address)
    remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_run_one)
    pending: dict[Any, int] = {}
    try:
        fn_ref, ctx_ref = ray.put(fn), ray.put(context)
        queue = iter(enumerate(jobs))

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
                raise JobError(f"job {describe(jobs[i])} failed: "
                                f"{type(cause).__name__}: {cause}") from e
            except ray.exceptions.RayError as e:  # worker died more than MAX_RETRIES times, …
                raise JobError(f"job {describe(jobs[i])} failed on Ray after "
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
            stop_ray()
