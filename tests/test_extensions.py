"""The extension points, end to end: a reward term, a scenario, a baseline, a recipe and
an algorithm, each written as one file of its own plus one registration (no file of the
package is edited), then trained with (a tiny budget), evaluated on a suite and scored.

Files touched per extension (the new file; the registration is a line in it or in the
caller): reward term 1 (a module holding a ``Task``, named by ``TrainConfig.task``),
scenario 1 (a builder and ``register_scenario``), baseline 1 (a Policy and
``register_policy``), recipe 1 (a TOML table, read with ``recipe(name, path=...)``),
algorithm 1 (``register_algorithm`` of a stable-baselines3 class).
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytestmark = pytest.mark.integration  # four tiny training runs and their evaluations

from uav_attitude_env.agents import load_policy  # noqa: E402
from uav_attitude_env.agents.config import TrainConfig, recipe  # noqa: E402
from uav_attitude_env.agents.train import train  # noqa: E402

from uav_attitude_env.evaluation import evaluate  # noqa: E402
from uav_attitude_env.evaluation.scoring import cost  # noqa: E402
from uav_attitude_env.suites import Suite, SuiteEntry  # noqa: E402

TINY = {"timesteps": 64, "n_envs": 1, "algo_kwargs": {"n_steps": 32, "batch_size": 32,
                                                       "n_epochs": 1},
        "checkpoint_freq": 10_000, "net_arch": [8]}

REWARD_FILE = '''
import numpy as np
from uav_attitude_env.task import DEFAULT_TASK, RewardTerm


def spin(ctx):
    """‖ω_i‖² of each follower, (B, N)."""
    return np.sum(np.asarray(ctx.angular_velocity) ** 2, axis=-1)


TASK = DEFAULT_TASK.extend(reward_terms=(
    RewardTerm("spin", 0.5, "‖ω_i‖²", "rad²/s²", compute=spin),))
'''

SCENARIO_FILE = '''
from uav_attitude_env.catalogue import paper2022
from uav_attitude_env.scenario import register_scenario


def short_pair(num_followers: int = 2, **fields):
    """Two followers of the paper, a 1 s horizon."""
    return paper2022(num_followers, **{"name": "test-short-pair", "horizon": 1.0, **fields})


register_scenario("test-short-pair", short_pair, replace=True)
'''

BASELINE_FILE = '''
import numpy as np
from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import register_policy
from uav_attitude_env.task import OBS_SLICES


class DampPolicy(Policy):
    """A PD law on the observed errors, u_i = −(k_p·sgn(q̃₀)·q̃_v + k_d·ω̃_i), clipped to u_max."""

    policy_id = "test-damp"

    def reset_batch(self, nominals, seeds=None):
        self._lim = np.stack([np.asarray(n.torque_limit, float) for n in nominals])[:, None]

    def act_batch(self, obs):
        o = np.asarray(obs, float)
        q = o[..., OBS_SLICES["attitude_error"]]
        w = o[..., OBS_SLICES["rate_error"]]
        sgn = np.where(q[..., 3:4] < 0, -1.0, 1.0)
        return np.clip(-(60.0 * sgn * q[..., :3] + 40.0 * w), -self._lim, self._lim)


register_policy("test-damp", lambda nominal=None, **kw: DampPolicy(nominal), replace=True)
'''

ALGORITHM_FILE = '''
from uav_attitude_env.agents.config import register_algorithm

# stable-baselines3's A2C: an actor-critic policy like PPO's, so its actor exports as is
register_algorithm("test-a2c", "stable_baselines3:A2C",
                   defaults={"n_steps": 8, "gamma": 0.99, "learning_rate": 7e-4},
                   kwargs={"n_steps", "gamma", "learning_rate", "ent_coef"}, replace=True)
'''

RECIPE_FILE = '''
[test-shared-short]
algo = "ppo"
method = "actor"
layout = "shared"
scenario = "ladder-1"
scenario_overrides = {horizon = 1.0}
notes = "a recipe of one's own, kept outside the package"
'''


def _module(tmp_path, monkeypatch, name: str, text: str):
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(text))
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    return importlib.import_module(name)


def _score(policy, scenario: str, overrides: dict | None = None):
    """Evaluate on a one-entry suite of 2 test seeds; return (result, cost J)."""
    suite = Suite("ext", (SuiteEntry("e", scenario, overrides or {"horizon": 1.0},
                                     train_seeds=(0,), test_seeds=(900_001, 900_002)),))
    r = evaluate(policy, suite, split="test", progress=False, bootstrap_resamples=50)
    assert r["entries"]["e"]["seeds"] == [900_001, 900_002]
    j = cost(r, "e")
    assert j is not None and np.isfinite(j) and j > 0
    return r, j


def test_a_reward_term_of_ones_own(tmp_path, monkeypatch):
    mod = _module(tmp_path, monkeypatch, "ext_reward", REWARD_FILE)
    import uav_attitude_env as U

    # the term and its weight reach the reward: r(spin weight 2) − r(default task)
    # = −dt · 2 · spin, with spin recomputed from the true rates in the infos
    cfg = TrainConfig(task="ext_reward:TASK", reward_weights={"spin": 2.0}, scenario="ladder-1")
    from uav_attitude_env.agents.config import task_of

    task = task_of(cfg)
    assert dict(zip(task.term_names, [t.weight for t in task.reward_terms]))["spin"] == 2.0
    a, b = U.parallel_env("ladder-1", task=task), U.parallel_env("ladder-1")
    a.reset(seed=3)
    b.reset(seed=3)
    act = {"follower_0": np.full(3, 0.3, np.float32)}
    _, ra, _, _, ia = a.step(act)
    _, rb, _, _, _ = b.step(act)
    w = np.asarray(ia["follower_0"]["angular_velocity"], float)
    dt = a.scenario.control_dt
    assert ia["follower_0"]["reward/spin"] == pytest.approx(float(w @ w), rel=1e-6)
    assert ra["follower_0"] - rb["follower_0"] == pytest.approx(-dt * 2.0 * float(w @ w),
                                                                rel=1e-5, abs=1e-9)
    assert mod.TASK is not task  # the weight made a new task; the file's is unchanged

    out = tmp_path / "run"
    train(TrainConfig(task="ext_reward:TASK", reward_weights={"spin": 2.0},
                      scenario="ladder-1", scenario_overrides={"horizon": 1.0},
                      out=str(out), **TINY), progress=False)
    _score(load_policy(out), "ladder-1")


def test_a_scenario_of_ones_own(tmp_path, monkeypatch):
    _module(tmp_path, monkeypatch, "ext_scenario", SCENARIO_FILE)
    from uav_attitude_env.scenario import list_scenarios, make_scenario

    assert "test-short-pair" in list_scenarios()
    s = make_scenario("test-short-pair", num_followers=3)
    assert s.num_followers == 3 and s.horizon == 1.0
    out = tmp_path / "run"
    train(TrainConfig(layout="shared", scenario="test-short-pair", out=str(out), **TINY),
          progress=False)
    _score(load_policy(out), "test-short-pair", {})
    _score("fntsmc", "test-short-pair", {})


def test_a_baseline_of_ones_own(tmp_path, monkeypatch):
    _module(tmp_path, monkeypatch, "ext_baseline", BASELINE_FILE)
    _, j_pd = _score("test-damp", "ladder-1", {"horizon": 3.0})
    _, j_zero = _score("zero", "ladder-1", {"horizon": 3.0})
    assert j_pd < j_zero  # the PD law beats doing nothing
    # it is also an expert to train a residual on
    out = tmp_path / "run"
    train(TrainConfig(method="residual", expert="test-damp", scenario="ladder-1",
                      scenario_overrides={"horizon": 1.0}, out=str(out), **TINY),
          progress=False)
    _score(load_policy(out), "ladder-1")


def test_a_recipe_of_ones_own(tmp_path):
    path = tmp_path / "my_recipes.toml"
    path.write_text(RECIPE_FILE)
    out = tmp_path / "run"
    cfg = recipe("test-shared-short", path=path, out=str(out), **TINY)
    assert cfg.recipe == "test-shared-short" and cfg.policy_id == "test-shared-short"
    train(cfg, progress=False)
    r, _ = _score(load_policy(out), "ladder-1")
    assert r["policy"]["policy_id"] == "test-shared-short"


def test_an_algorithm_of_ones_own(tmp_path, monkeypatch):
    _module(tmp_path, monkeypatch, "ext_algorithm", ALGORITHM_FILE)
    from uav_attitude_env.agents.sb3.model import algo_class

    assert algo_class("test-a2c").__name__ == "A2C"
    with pytest.raises(ValueError, match="algo_kwargs: unknown key"):
        TrainConfig(algo="test-a2c", algo_kwargs={"n_epochs": 3})
    out = tmp_path / "run"
    train(TrainConfig(algo="test-a2c", scenario="ladder-1",
                      scenario_overrides={"horizon": 1.0}, timesteps=64, n_envs=1,
                      net_arch=[8], out=str(out)), progress=False)
    pol = load_policy(out)
    assert pol.policy_id == "test-a2c-centralized"
    _score(pol, "ladder-1")

