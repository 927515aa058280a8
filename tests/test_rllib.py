"""RLlib training (``framework="rllib"``) end to end, on real RLlib: one PPO iteration on
``ladder-1``, then the checkpoint becomes a Policy through ``agents.load_policy`` and is
evaluated; the exported actor is RLlib's deterministic action; test seeds are refused.

Needs the ``[rllib]`` extra, which pins gymnasium 1.2.2, so ``.ci/run`` runs this file in
a second venv (``.venv-rllib``); skipped with a reason elsewhere.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("RAY_AUTH_MODE", "token")
pytest.importorskip("ray.rllib", reason="RLlib training needs the [rllib] extra")

from uav_attitude_env.agents import load_policy  # noqa: E402
from uav_attitude_env.agents.config import TrainConfig  # noqa: E402
from uav_attitude_env.agents.train import train  # noqa: E402

from uav_attitude_env.evaluation import evaluate  # noqa: E402


def _cfg(out, **kw):
    base = dict(framework="rllib", algo="ppo", layout="shared", scenario="ladder-1",
                scenario_overrides={"horizon": 1.0}, timesteps=200, n_envs=2, seed=3,
                algo_kwargs={"n_steps": 100, "batch_size": 100, "n_epochs": 1},
                select_every=200, select_seeds=2, checkpoint_freq=200, out=str(out))
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rllib") / "run"
    res = train(_cfg(out), progress=False)
    return out, res


def test_one_iteration_trains_exports_and_evaluates(run):
    out, res = run
    assert res.iterations == 1 and res.num_timesteps >= 200
    ck = out / "checkpoints" / f"rllib_{res.num_timesteps}"
    assert (ck / "rllib_checkpoint.json").is_file()  # RLlib's own checkpoint
    for path in (out, ck, out / "best"):
        pol = load_policy(path)  # safe format, no unpickling
        assert pol.config()["policy_id"] == "ppo-shared"
    r = evaluate(str(ck), split="test", entries=["ladder-1"], max_steps=50, progress=False)
    m = r["entries"]["ladder-1"]["metrics"]
    assert m["success"]["n"] == len(r["entries"]["ladder-1"]["seeds"])
    assert np.isfinite(m["itae"]["mean"])
    rows = (out / "logs" / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,timesteps") and len(rows) == 2
    assert (out / "selection.csv").read_text().count("\n") == 2


def test_exported_actor_is_rllibs_deterministic_action(run):
    """The exported network against RLlib's own module restored from the checkpoint:
    ``forward_inference``'s Gaussian mean, clipped to the [−1, 1] action box."""
    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule
    from uav_attitude_env.agents.saved import read_agent

    out, res = run
    ck = out / "checkpoints" / f"rllib_{res.num_timesteps}"
    module = RLModule.from_checkpoint(ck / "learner_group" / "learner" / "rl_module" / "shared")
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 21)).astype(np.float32)
    with torch.no_grad():
        dist = module.forward_inference({"obs": torch.from_numpy(obs)})["action_dist_inputs"]
        expected = np.clip(dist[:, :3].numpy(), -1, 1)
        _, actor, _ = read_agent(ck)
        got = actor(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)


def test_test_seeds_are_refused(tmp_path):
    with pytest.raises(ValueError, match="test seeds"):
        train(_cfg(tmp_path / "bad", seed=100000), progress=False)
    assert not (tmp_path / "bad" / "agent.json").exists()


def test_package_runs_on_rllibs_gymnasium():
    import gymnasium

    import uav_attitude_env

    env = gymnasium.make("uav_attitude_env/CoopAttitude-v0")
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape
    assert uav_attitude_env.parallel_env("ladder-1").possible_agents == ["follower_0"]
    print("gymnasium", gymnasium.__version__)


# tier: run with `pytest -m ray` (CI runs every tier, see .ci/run)
pytestmark = pytest.mark.ray
