"""The registry: entry points fill it, the core never imports baselines/agents, and the
project's import names cannot be shadowed by PyPI's `baselines`/`agents` or local folders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from uav_attitude_env import registry
from uav_attitude_env.policy import Policy, ZeroPolicy


def test_entry_points_declare_the_baselines_the_loader_and_train():
    assert {"fntsmc", "rfc-a", "pd", "zero", "random"} <= set(registry.list_policies())
    assert [n for n, _ in registry.agent_loaders()] == ["sb3"]
    assert "train" in [n for n, _ in registry.command_registrars()]


def test_runtime_registration_and_duplicates():
    registry.register_policy("test-zero-copy", lambda nominal=None, **kw: ZeroPolicy(nominal))
    try:
        assert isinstance(registry.make_policy("test-zero-copy"), ZeroPolicy)
        with pytest.raises(ValueError, match="already registered"):
            registry.register_policy("fntsmc", lambda nominal=None: ZeroPolicy())
    finally:
        registry._RUNTIME.pop("test-zero-copy", None)


def test_core_imports_neither_baselines_nor_agents():
    code = textwrap.dedent("""
        import sys, json
        import uav_attitude_env
        from uav_attitude_env import env, gym_env, rollout, simulator, task, policy, registry
        from uav_attitude_env import metrics, suites
        from uav_attitude_env.evaluation import runner, leaderboard
        from uav_attitude_env.data import native, generate
        from uav_attitude_env import reproduction, benchmark, cli
        cli.build_parser()
        print(json.dumps(sorted(m for m in sys.modules
                                if m.split('.')[:2] in (['uav_attitude_env', 'baselines'],
                                                        ['uav_attitude_env', 'agents'])
                                and m not in ('uav_attitude_env.agents.cli',
                                              'uav_attitude_env.agents.constants',
                                              'uav_attitude_env.agents'))))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    # building the parser registers `train` (agents.cli: argparse and the lists of
    # agents.constants, no code of its own) and nothing else
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


@pytest.fixture()
def shadowing_dir(tmp_path):
    """A working directory with local `agents/` and `baselines/` folders and the modules
    PyPI's `baselines` / `agents` distributions would install."""
    for name in ("agents", "baselines"):
        d = tmp_path / name
        d.mkdir()
        (d / "__init__.py").write_text(f"raise ImportError('the local {name} folder was "
                                       "imported')\n")
        (d / "policies.py").write_text("raise ImportError('shadowed')\n")
    return tmp_path


def test_local_agents_and_baselines_folders_do_not_shadow(shadowing_dir, tmp_path):
    """Scripts, `python -m` and the CLI run from a directory with local `agents/` and
    `baselines/` packages still use the project's own."""
    script = shadowing_dir / "run.py"
    root = os.path.dirname(os.path.dirname(os.path.abspath(registry.__file__)))
    script.write_text(textwrap.dedent(f"""
        from uav_attitude_env.registry import make_policy
        from uav_attitude_env.rollout import run_episode
        import uav_attitude_env.agents as a, uav_attitude_env.baselines as b
        for m in (a, b):
            assert "site-packages" in m.__file__ or m.__file__.startswith({root!r}), m.__file__
        tr = run_episode("paper2022", make_policy("fntsmc"), seed=0, max_steps=5)
        print("ok", tr.num_steps)
    """))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, str(script)], cwd=shadowing_dir, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "ok 5" in r.stdout
    # python -m from the same directory (cwd first on sys.path)
    r = subprocess.run([sys.executable, "-m", "uav_attitude_env.cli", "rollout", "--policy",
                        "fntsmc", "--out", str(tmp_path / "out")],
                       cwd=shadowing_dir, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out").is_dir()
    # the console script, which also has the working directory on sys.path when run as -m
    r = subprocess.run([sys.executable, "-m", "uav_attitude_env.cli", "train", "--help"],
                       cwd=shadowing_dir, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_every_registered_policy_is_a_policy():
    for name in registry.list_policies():
        assert isinstance(registry.make_policy(name), Policy), name
