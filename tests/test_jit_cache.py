"""The numba cache directory is keyed by the package sources (stale-kernel guard)."""

import os
import subprocess
import sys

import uav_attitude_env  # noqa: F401
from uav_attitude_env import _jit_cache


def _cache_dir(env: dict) -> str:
    code = "import uav_attitude_env, numba; print(numba.config.CACHE_DIR)"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True).stdout.strip()


def test_cache_dir_follows_the_source_hash():
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    d = _cache_dir(env)
    assert d.endswith(os.path.join("uav_attitude_env", "numba", _jit_cache.source_hash()))


def test_user_cache_dir_is_respected(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    assert _cache_dir(env) == str(tmp_path)


def test_hash_changes_with_the_sources(tmp_path, monkeypatch):
    pkg = tmp_path / "uav_attitude_env"
    pkg.mkdir()
    (tmp_path / "baselines").mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    fake = pkg / "_jit_cache.py"
    fake.write_text("")
    monkeypatch.setattr(_jit_cache, "__file__", str(fake))
    h1 = _jit_cache.source_hash()
    (pkg / "a.py").write_text("x = 2\n")
    assert _jit_cache.source_hash() != h1
