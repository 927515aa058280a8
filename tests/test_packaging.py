"""The built wheel: it carries what users need (typing marker, license, recipes, the
leaderboard's reference results, baselines and agents as subpackages), and the leaderboard
works from the wheel alone with only the user's own result file."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                        "-q", str(ROOT), "-w", str(d)], capture_output=True, text=True,
                       timeout=300)
    if r.returncode != 0:
        pytest.fail(f"wheel build failed: {r.stderr[-2000:]}")
    (whl,) = d.glob("uav_attitude_env-*.whl")
    return whl


def test_wheel_contents(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    need = ["uav_attitude_env/py.typed", "uav_attitude_env/agents/recipes.toml",
            "uav_attitude_env/baselines/fntsmc.py", "uav_attitude_env/agents/rllib.py",
            "uav_attitude_env/ray_backend.py", "uav_attitude_env/agents/saved/format.py",
            "uav_attitude_env/agents/sb3/training.py",
            "uav_attitude_env/agents/methods/residual.py",
            "uav_attitude_env/evaluation/page.py"]
    need += [f"uav_attitude_env/evaluation/references/v1/{d}{p}.json"
             for p in ("zero", "fntsmc", "fntsmc-quadrotor") for d in ("", "rescored/")]
    missing = [n for n in need if n not in names]
    assert not missing, missing
    assert any(re.search(r"dist-info/licenses/LICENSE$", n) for n in names)
    meta = next(zipfile.ZipFile(wheel).read(n).decode() for n in names
                if n.endswith("dist-info/METADATA"))
    assert "License-Expression: MIT" in meta
    for label in ("Homepage", "Repository", "Changelog"):
        assert re.search(rf"Project-URL: {label}, https://", meta), label
    assert not any(n.startswith(("tests/", "results/", "agents/", "baselines/", "tools/"))
                   for n in names)
    # the repository scripts stay out of the wheel
    assert not {"uav_attitude_env/agents/study.py", "uav_attitude_env/agents/search.py"} & names


def test_leaderboard_from_the_wheel_with_only_the_users_result(wheel, tmp_path):
    """Unpacked wheel on PYTHONPATH, run from an empty folder (no repository around): the
    packaged references are found, no warning, every normalised column has a value."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(ROOT / "results" / "v1" / "rescored" / "pd.json", work / "mine.json")
    env = dict(os.environ, PYTHONPATH=str(site))
    code = ("import runpy, sys, uav_attitude_env; "
            f"assert uav_attitude_env.__file__.startswith({str(site)!r}), uav_attitude_env.__file__; "
            "sys.argv = ['uav-attitude', 'leaderboard', 'mine.json', '--out', 'board', "
            "'--no-plots']; runpy.run_module('uav_attitude_env.cli', run_name='__main__')")
    r = subprocess.run([sys.executable, "-W", "error::UserWarning", "-c", code], cwd=work,
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (work / "board" / "leaderboard.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| `pd` |"))
    assert "–" not in row, row
    zero = next(line for line in md.splitlines() if line.startswith("| `zero` |"))
    assert "| 0/8 | 0 % | 0.000 | 0.000 | 0.000 |" in zero, zero


def test_readme_links_are_absolute():
    """PyPI renders the README away from the repository: every link and image is absolute,
    and each one points at a file or folder that exists here."""
    text = (ROOT / "README.md").read_text()
    links = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", text)
    assert links
    base = re.compile(r"https://(github\.com/uav-attitude-env/uav-attitude-env/(blob|tree)/main/|"
                      r"raw\.githubusercontent\.com/uav-attitude-env/uav-attitude-env/main/)")
    for link in links:
        assert link.startswith(("https://", "#")), f"relative link in README: {link}"
        m = base.match(link)
        if m:
            rel = link[m.end():].split("#")[0]
            assert (ROOT / rel).exists(), f"README links to a missing path: {rel}"



def test_ci_runs_the_readme_test_command():
    """``.ci/run`` calls exactly the test command the README gives a newcomer."""
    readme = (ROOT / "README.md").read_text().splitlines()
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines()
          if ln.startswith("python3 -m venv")]
    assert len(ci) == 1, ".ci/run should hold one install-and-test command line"
    assert ci[0] in readme, "README.md's test command differs from the one .ci/run runs"

# tier: run with `pytest -m packaging` (CI runs every tier, see .ci/run)
pytestmark = pytest.mark.packaging
