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
    (pkg / "a.py").write_text("x = 1\n")
    ext = tmp_path / "baselines"
    ext.mkdir()
    (ext / "b.py").write_text("y = 1\n")
    monkeypatch.setattr(_jit_cache, "_source_dirs", lambda: [pkg, ext])
    h1 = _jit_cache.source_hash()
    (pkg / "a.py").write_text("x = 2\n")
    h2 = _jit_cache.source_hash()
    (ext / "b.py").write_text("y = 2\n")
    assert len({h1, h2, _jit_cache.source_hash()}) == 3


def test_source_dirs_include_the_baselines_subpackage():
    import uav_attitude_env.baselines as b

    dirs = _jit_cache._source_dirs()
    assert any(d == os.path.dirname(os.path.realpath(b.__file__)) or
               os.path.realpath(b.__file__).startswith(str(d)) for d in map(str, dirs))
