"""The project's file writing (uav_attitude_env.io): strict JSON, atomic replacement,
nothing left behind on failure, and the permissions a plain open() would give."""

import json
import os
import stat

import numpy as np
import pytest

from uav_attitude_env.io import atomic_path, read_json, write_json


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_and_directories_honour_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        f = write_json(tmp_path / "r.json", {"a": 1})
        with atomic_path(tmp_path / "d", directory=True) as d:
            (d / "x").write_text("x")
        with open(tmp_path / "plain", "w"):
            pass
    finally:
        os.umask(old)
    assert _mode(f) == _mode(tmp_path / "plain") == 0o666 & ~umask
    assert _mode(tmp_path / "d") == 0o777 & ~umask


def test_failed_write_leaves_the_target_and_no_temporary(tmp_path):
    target = tmp_path / "r.json"
    write_json(target, {"v": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("killed midway")
    assert json.loads(target.read_text()) == {"v": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_json_is_strict(tmp_path):
    p = write_json(tmp_path / "r.json", {"nan": float("nan"), "inf": np.inf, "x": np.float32(2.5)})
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"nan": None, "inf": None, "x": 2.5}
    assert read_json(p) == {"nan": None, "inf": None, "x": 2.5}
