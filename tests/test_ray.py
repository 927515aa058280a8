"""The Ray backend of the parallel runner, on real Ray (a private 2-CPU local instance, and
a head node started with ``ray start --head`` like a user would): results equal the local
backend's, failures name the task, a bad ``--address`` fails fast, nothing is written to
the home directory.

Needs the ``[ray]`` extra; skipped with a reason without it.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

# Ray reads its auth mode when it is imported: token authentication on, as on a real cluster
os.environ.setdefault("RAY_AUTH_MODE", "token")
ray = pytest.importorskip("ray", reason="the Ray backend needs the [ray] extra")

from uav_attitude_env.data import generate_native, load_dataset  # noqa: E402
from uav_attitude_env.data.native import read_episode  # noqa: E402
from uav_attitude_env.evaluation import evaluate  # noqa: E402
from uav_attitude_env.parallel import JobError, run_jobs  # noqa: E402
from uav_attitude_env.ray_backend import check_address  # noqa: E402

ENTRIES = ["paper2022", "ladder-1"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(autouse=True)
def _private_home(tmp_path, monkeypatch):
    """Ray must leave nothing in the home directory (the project's numba cache aside)."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    yield
    assert sorted(p.name for p in home.iterdir()) == []


@pytest.fixture(scope="module", autouse=True)
def token(tmp_path_factory):
    """A cluster token, as an admin distributes one (``RAY_AUTH_TOKEN_PATH``)."""
    token = tmp_path_factory.mktemp("auth") / "token"
    token.write_text("0123456789abcdef" * 4)
    token.chmod(0o600)
    old = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(token)
    yield token
    if old is None:
        os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
    else:
        os.environ["RAY_AUTH_TOKEN_PATH"] = old


@pytest.fixture(scope="module")
def head(token):
    """A real head node on a free port (``ray start --head``, token authentication),
    stopped afterwards."""
    port = _free_port()
    ray_cli = str(Path(sys.executable).with_name("ray"))
    home = token.parent
    cmd = [ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2",
           "--include-dashboard=false", "--disable-usage-stats",
           f"--temp-dir={Path('/tmp') / f'uav_ray_head_{port}'}"]
    subprocess.run(cmd, check=True, env=dict(os.environ, HOME=str(home)), capture_output=True,
                   timeout=120)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=120,
                       env=dict(os.environ, HOME=str(home)))


def _eval(**kw):
    return evaluate("fntsmc", split="test", entries=ENTRIES, max_steps=150, progress=False,
                    workers=2, **kw)


def test_ray_local_instance_equals_local_backend():
    local = _eval()
    on_ray = _eval(backend="ray")
    assert on_ray["suite"] == local["suite"]
    assert on_ray["entries"] == local["entries"]  # every per-seed metric, bit for bit
    assert not ray.is_initialized()  # the private instance was shut down


def test_generate_data_on_a_cluster_equals_local(head, tmp_path):
    a = generate_native("fntsmc", "ladder-1", 5, tmp_path / "local", seed_start=10,
                        workers=2, batch=2, progress=False)
    b = generate_native("fntsmc", "ladder-1", 5, tmp_path / "ray", seed_start=10,
                        workers=2, batch=2, progress=False, backend="ray", address=head)
    assert a.episodes == b.episodes == 5
    da, db = load_dataset(tmp_path / "local"), load_dataset(tmp_path / "ray")
    assert da.meta == db.meta and da.complete and db.complete
    for fa, fb in zip(da.episode_files, db.episode_files, strict=True):
        assert fa.name == fb.name
        ea, eb = read_episode(fa, da.meta), read_episode(fb, db.meta)
        assert (ea.seed, ea.scenario, ea.policy) == (eb.seed, eb.scenario, eb.policy)
        assert sorted(ea.arrays) == sorted(eb.arrays)
        for k in ea.arrays:
            np.testing.assert_array_equal(ea[k], eb[k], err_msg=f"{fa.name}:{k}")
    # resume: a deleted episode is regenerated on Ray, the others are kept
    (tmp_path / "ray" / da.episode_files[2].name).unlink()
    c = generate_native("fntsmc", "ladder-1", 5, tmp_path / "ray", seed_start=10, workers=2,
                        batch=2, progress=False, backend="ray", address=head)
    assert c.generated == 1 and load_dataset(tmp_path / "ray").complete


def _maybe_fail(context, task):
    if task == 3:
        raise ValueError(f"{context} cannot do {task}")
    return task * 10


def test_one_process_uses_a_private_instance_then_a_cluster_with_another_token(
        head, tmp_path, monkeypatch):
    """Ray caches the first token a process loads; each start must use the current one."""
    own = tmp_path / "own_token"
    own.write_text("fedcba9876543210" * 4)
    own.chmod(0o600)
    with monkeypatch.context() as m:
        m.setenv("RAY_AUTH_TOKEN_PATH", str(own))
        private = _eval(backend="ray")
    on_cluster = _eval(backend="ray", address=head)
    assert on_cluster["entries"] == private["entries"]


def test_failing_task_is_named_and_nothing_partial_is_returned(head):
    # this test module is not importable on Ray's workers; ship its functions by value
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    got = []
    with pytest.raises(JobError, match=r"job item-3 failed: ValueError: ctx cannot do 3"):
        run_jobs(_maybe_fail, range(6), "ctx", workers=2, progress=False, backend="ray",
                  address=head, describe=lambda t: f"item-{t}", on_result=lambda i, r: got.append(i))
    assert 3 not in got
    assert run_jobs(_maybe_fail, [0, 1, 2], "ctx", workers=2, progress=False, backend="ray",
                     address=head) == [0, 10, 20]


@pytest.mark.parametrize("address, message", [
    ("nonsense", "expected HOST:PORT"),
    ("127.0.0.1:0", "port in"),
    ("ray://127.0.0.1:notaport", "expected HOST:PORT"),
])
def test_malformed_address_is_refused(address, message):
    with pytest.raises(ValueError, match=message):
        check_address(address)


def test_unreachable_address_fails_fast_in_the_cli(tmp_path):
    port = _free_port()  # nothing listens here
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "uav_attitude_env.cli", "evaluate", "fntsmc",
                        "--split", "test", "--entries", "ladder-1", "--backend", "ray",
                        "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "r.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "no Ray cluster reachable" in last and f"--port={port}" in last
    assert time.perf_counter() - t0 < 60
    assert not (tmp_path / "r.json").exists()


_SCRIPT = """
import os, stat
from uav_attitude_env.parallel import run_jobs
from uav_attitude_env.ray_backend import ray_temp_dir, start_ray, stop_ray
def square(context, t):
    return context + t * t
assert start_ray(2)
tok = os.environ["RAY_AUTH_TOKEN_PATH"]
print("token", tok, oct(os.lstat(tok).st_mode & 0o777), oct(os.lstat(ray_temp_dir()).st_mode & 0o777))
print(run_jobs(square, [1, 2, 3], 100, workers=2, progress=False, backend="ray"))
stop_ray()
print("left", os.path.exists(tok), os.environ.get("RAY_AUTH_TOKEN_PATH"))
"""


def test_private_instance_keeps_its_token_out_of_home(tmp_path):
    """A user with no Ray auth set up: the private instance gets a fresh 0600 token in this
    user's 0700 folder (deleted at shutdown), and ``~`` stays empty."""
    home = tmp_path / "fresh_home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    short = Path(tempfile.mkdtemp(prefix="uavr", dir="/tmp"))  # Ray's sockets need short paths
    env.update(HOME=str(home), TMPDIR=str(short))
    r = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True,
                       text=True, timeout=300)
    try:
        assert r.returncode == 0, r.stderr[-2000:]
        lines = r.stdout.strip().splitlines()
        _, tok, mode, dmode = lines[0].split()
        assert Path(tok).parent == short / f"uav-attitude-ray-{os.getuid()}"
        assert (mode, dmode) == ("0o600", "0o700")
        assert lines[1] == "[101, 104, 109]" and lines[2] == "left False None"
        assert sorted(p.name for p in home.iterdir() if p.name != ".cache") == []
    finally:
        shutil.rmtree(short, ignore_errors=True)


def _silent_server():
    """A TCP server that accepts and never answers (not a Ray head)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(8)
    return s


@pytest.mark.parametrize("scheme", ["", "ray://"])
def test_an_address_that_is_not_a_ray_head_fails_in_seconds_in_one_line(tmp_path, scheme):
    with _silent_server() as s:
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "uav_attitude_env.cli", "evaluate", "fntsmc",
                            "--split", "test", "--entries", "ladder-1", "--backend", "ray",
                            "--address", f"{scheme}127.0.0.1:{s.getsockname()[1]}",
                            "--no-progress",
                            "--out", str(tmp_path / "r.json")],
                           capture_output=True, text=True, timeout=120)
        took = time.perf_counter() - t0
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "not a Ray" in r.stderr, r.stderr
    assert took < 30 and not (tmp_path / "r.json").exists()


def test_a_wrong_token_is_refused_in_one_line(head, tmp_path, monkeypatch):
    bad = tmp_path / "bad_token"
    bad.write_text("f" * 64)
    bad.chmod(0o600)
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(bad))
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="refused this process's token"):
        check_address(head)
    assert time.perf_counter() - t0 < 10


# tier: run with `pytest -m ray` (CI runs every tier, see .ci/run)
pytestmark = pytest.mark.ray
