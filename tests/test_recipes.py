"""Recipes and the saved-agent format: every recipe builds, bad recipes are named, a saved
agent (with normalisation and frame stacking) acts exactly like the trained SB3 model,
and agent files run no code."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import zipfile

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from uav_attitude_env.agents.config import (  # noqa: E402
    TrainConfig,
    list_recipes,
    load_recipes,
    recipe,
)
from uav_attitude_env.agents.saved.loading import load_policy  # noqa: E402
from uav_attitude_env.agents.sb3.envs import make_vec_env_for  # noqa: E402
from uav_attitude_env.agents.sb3.model import export_model, new_model  # noqa: E402

torch.set_num_threads(1)

FROM_SCRATCH = ("ppo-shared-paper2022", "ppo-shared-stack4-paper2022",
                "ppo-centralized-paper2022", "sac-centralized-paper2022")


def test_shipped_recipes_cover_the_required_kinds():
    names = set(list_recipes())
    assert set(FROM_SCRATCH) | {"ppo-residual-paper2022", "ppo-gains-paper2022"} <= names
    table = load_recipes()
    assert any(r.get("frame_stack", 1) > 1 for r in table.values())  # a memory variant


@pytest.mark.parametrize("name", list_recipes())
def test_every_recipe_loads_validates_and_builds_its_model(name, tmp_path):
    cfg = recipe(name, out=str(tmp_path / name), n_envs=1)
    assert cfg.recipe == name and cfg.policy_id == name
    if cfg.framework == "fast":  # no SB3 model: the fast trainer's envs and networks
        from uav_attitude_env.agents.config import scenario_of
        from uav_attitude_env.agents.fast_ppo import FastOptions, _Nets
        from uav_attitude_env.agents.fast_rows import _Rows

        from uav_attitude_env.batched import BatchedCoopAttitude
        from uav_attitude_env.scenario import make_scenario

        opts = FastOptions.from_dict(cfg.fast)
        scens = [make_scenario(cfg.scenario, **{**cfg.scenario_overrides, **m})
                 for m in opts.mix] or [scenario_of(cfg)]
        rows = _Rows([BatchedCoopAttitude(s, 1) for s in scens])
        nets = _Nets(torch, rows.D, rows.A, cfg, opts)
        x = torch.zeros((rows.R, rows.D))
        assert nets.mean(x).shape == (rows.R, rows.A) and nets.value(x).shape == (rows.R,)
        return
    venv, odim, adim = make_vec_env_for(cfg)
    model = new_model(cfg, venv)
    assert model.observation_space.shape == (odim,) and model.action_space.shape == (adim,)
    venv.close()


def test_flags_override_the_recipe_and_merge_nested_settings():
    cfg = recipe("ppo-shared-paper2022", seed=7, algo_kwargs={"n_epochs": 3},
                 scenario_overrides={"horizon": 5.0})
    assert cfg.seed == 7 and cfg.algo_kwargs["n_epochs"] == 3
    assert cfg.algo_kwargs["n_steps"] == 512  # merged, not replaced
    assert cfg.scenario_overrides == {"horizon": 5.0, "reward_weights": {"attitude_abs": 20.0}}


def test_bad_recipes_name_the_key_and_the_algorithm(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text('[mine]\nalgo = "ppo"\nlayout = "shared"\nlearning_rat = 0.1\n')
    with pytest.raises(ValueError, match=r"recipe 'mine': unknown key\(s\) \['learning_rat'\]"):
        load_recipes(f)
    f.write_text('[mine]\nalgo = "a2c"\nlayout = "shared"\n')
    with pytest.raises(ValueError, match="recipe 'mine': unknown algo 'a2c'"):
        load_recipes(f)
    f.write_text('[mine]\nalgo = "ppo"\nalgo_kwargs = { n_stepz = 3 }\n')
    with pytest.raises(ValueError, match=r"recipe 'mine': algo_kwargs: unknown key\(s\) \['n_stepz'\]"):
        load_recipes(f)
    with pytest.raises(ValueError, match="unknown recipe 'nope'"):
        recipe("nope")
    with pytest.raises(ValueError, match="unknown key"):
        TrainConfig.from_dict({"algo": "ppo", "bogus": 1})


def _obs_batch(n=7, seed=0, dim=21):
    return np.random.default_rng(seed).normal(0, 0.5, (n, dim)).astype(np.float32)


@pytest.mark.parametrize("algo,layout,stack", [("ppo", "shared", 1), ("ppo", "shared", 3),
                                                ("sac", "centralized", 1),
                                                ("td3", "centralized", 2)])
def test_saved_agent_acts_like_the_sb3_model(tmp_path, algo, layout, stack):
    """Round trip: export (weights + VecNormalize statistics), load with load_policy, same
    actions as the SB3 model's deterministic predict on the normalised, stacked input."""
    cfg = TrainConfig(algo=algo, layout=layout, timesteps=64, n_envs=1, net_arch=[16, 16],
                      normalize_obs=True, frame_stack=stack, out=str(tmp_path / "a"),
                      scenario_overrides={"horizon": 0.5},
                      algo_kwargs={"n_steps": 32, "batch_size": 32} if algo == "ppo" else
                      {"learning_starts": 10, "buffer_size": 100})
    venv, odim, _ = make_vec_env_for(cfg)
    model = new_model(cfg, venv)
    venv.reset()
    for _ in range(50):  # move the running statistics away from (0, 1)
        venv.step(np.stack([venv.action_space.sample() for _ in range(venv.num_envs)]))
    from uav_attitude_env.agents.sb3.envs import vecnormalize_of

    vn = vecnormalize_of(venv)
    assert not np.allclose(vn.obs_rms.mean, 0.0)
    export_model(model, venv, cfg, cfg.out)
    pol = load_policy(cfg.out)
    # three steps of raw follower observations, through our policy and through SB3
    from uav_attitude_env.scenario import make_scenario

    nom = make_scenario("paper2022").nominal()
    pol.reset_batch([nom])
    hist = np.zeros((4 if layout == "shared" else 1, odim), np.float32)
    for k in range(3):
        raw = _obs_batch(4, seed=k).reshape(1, 4, 21)
        u = pol.act_batch(raw)
        x = raw.reshape(4, 21) if layout == "shared" else raw.reshape(1, 84)
        f = vn.normalize_obs(x)
        w = f.shape[1]
        hist = np.concatenate([hist[:, w:], f], axis=1)
        a, _ = model.predict(hist, deterministic=True)
        np.testing.assert_allclose(u.reshape(-1, 3) if layout == "shared" else u.reshape(1, -1),
                                   np.clip(a, -1, 1).reshape(u.reshape(-1, 3).shape if layout ==
                                                             "shared" else (1, -1)) * 100.0,
                                   rtol=1e-5, atol=1e-5)
    venv.close()


class _Marker:
    """Unpickling this creates a marker file (what a malicious agent file would do)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_crafted_sb3_zip_runs_nothing_and_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    bad = tmp_path / "evil.zip"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("data", json.dumps({"policy_class": {":serialized:": pickle.dumps(
            _Marker(str(marker))).hex()}}))
        z.writestr("policy.pth", pickle.dumps(_Marker(str(marker))))
    r = subprocess.run([sys.executable, "-m", "uav_attitude_env.cli", "evaluate", str(bad),
                        "--suite", "v1", "--split", "train", "--entries", "paper2022",
                        "--out", str(tmp_path / "res.json"), "--no-progress"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "refusing to load a stable-baselines3 model.zip" in r.stderr
    assert "Traceback" not in r.stderr
    assert not marker.exists()
    assert not (tmp_path / "res.json").exists()


def test_crafted_weights_file_runs_nothing_and_is_refused(tmp_path):
    from uav_attitude_env.agents.saved import AgentFileError

    cfg = TrainConfig(algo="ppo", layout="shared", timesteps=64, n_envs=1, net_arch=[8],
                      out=str(tmp_path / "a"), algo_kwargs={"n_steps": 32, "batch_size": 32})
    venv, _, _ = make_vec_env_for(cfg)
    export_model(new_model(cfg, venv), venv, cfg, cfg.out)
    venv.close()
    marker = tmp_path / "pwned"
    good = torch.load(tmp_path / "a" / "policy.pt", weights_only=True)
    torch.save({**good, "extra": _Marker(str(marker))}, tmp_path / "a" / "policy.pt")
    with pytest.raises(AgentFileError, match="refused: not a plain tensor file"):
        load_policy(tmp_path / "a")
    assert not marker.exists()
    # a well-formed file with a wrong shape or a bad field is named too
    torch.save({**good, "net.0.weight": torch.zeros(3, 3)}, tmp_path / "a" / "policy.pt")
    with pytest.raises(AgentFileError, match="tensor 'net.0.weight' has shape"):
        load_policy(tmp_path / "a")
    torch.save(good, tmp_path / "a" / "policy.pt")
    meta = json.loads((tmp_path / "a" / "agent.json").read_text())
    meta["frame_stack"] = 0
    (tmp_path / "a" / "agent.json").write_text(json.dumps(meta))
    with pytest.raises(AgentFileError, match="frame_stack"):
        load_policy(tmp_path / "a")


@pytest.mark.parametrize("framework", ["sb3", "fast"])
def test_snapshots_are_loadable_agents_with_their_wall_and_cpu_time(tmp_path, framework):
    """``snapshot_every``: every k steps the agent is exported to ``snapshots/<steps>/``
    with a row in ``snapshots.csv``; the last one acts exactly like the final agent, and an
    ``overwrite`` run removes the old snapshots (they are the run's own files)."""
    import csv

    from uav_attitude_env.agents.train import train

    kw = dict(algo="ppo", method="actor", layout="shared", n_envs=2, net_arch=[8], out=str(tmp_path / "run"),
              scenario_overrides={"horizon": 0.5}, snapshot_every=256, framework=framework,
              algo_kwargs={"n_steps": 32, "batch_size": 64, "n_epochs": 1})
    train(TrainConfig(timesteps=512, **kw), progress=False)
    with open(tmp_path / "run" / "snapshots.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    steps = [int(r["timesteps"]) for r in rows]
    assert len(steps) >= 2 and steps == sorted(steps) and steps[0] >= 256
    assert all(float(r["cpu_s"]) > 0 and float(r["wall_s"]) > 0 for r in rows)
    dirs = sorted(p.name for p in (tmp_path / "run" / "snapshots").iterdir())
    assert dirs == [f"{s:010d}" for s in steps]
    from uav_attitude_env.scenario import make_scenario

    nom = make_scenario("paper2022").nominal()
    obs = _obs_batch(4, seed=3).reshape(1, 4, 21)

    def act(path):
        pol = load_policy(path)
        pol.reset_batch([nom])
        return pol.act_batch(obs)

    assert steps[-1] == json.loads((tmp_path / "run" / "agent.json").read_text())["num_timesteps"]
    np.testing.assert_array_equal(act(tmp_path / "run"),
                                  act(tmp_path / "run" / "snapshots" / dirs[-1]))
    for d in dirs:
        assert np.isfinite(act(tmp_path / "run" / "snapshots" / d)).all()
    train(TrainConfig(timesteps=64, **{**kw, "snapshot_every": 0}), progress=False,
          overwrite=True)
    assert not (tmp_path / "run" / "snapshots").exists()
    assert not (tmp_path / "run" / "snapshots.csv").exists()


def test_snapshots_are_refused_with_rllib():
    with pytest.raises(ValueError, match="snapshot_every: not supported with framework 'rllib'"):
        TrainConfig(algo="ppo", method="actor", layout="shared", framework="rllib",
                    snapshot_every=100)
