"""Tests of agents/: training with every method and layout, save/load/evaluate, resume, residual exactness,
observer sync, bad input. The default run is fast (tiny budgets); the learning test is
marked slow."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from uav_attitude_env.agents import load_policy  # noqa: E402
from uav_attitude_env.agents.config import TrainConfig  # noqa: E402
from uav_attitude_env.agents.methods.gains import GainEnv, GainPolicy, GainSchedule  # noqa: E402
from uav_attitude_env.agents.methods.residual import (  # noqa: E402
    ResidualParallelEnv,
    ResidualPolicy,
    make_expert,
    sync_applied_torque,
)
from uav_attitude_env.agents.runs import latest_checkpoint  # noqa: E402
from uav_attitude_env.agents.train import train  # noqa: E402

from uav_attitude_env.registry import make_policy  # noqa: E402
from uav_attitude_env.rollout import run_episode  # noqa: E402

torch.set_num_threads(1)

#: tiny PPO: one update per 64 steps per slot
PPO_TINY = {"n_steps": 32, "batch_size": 64, "n_epochs": 1}
OFF_TINY = {"learning_starts": 50, "buffer_size": 2000, "batch_size": 32}
SHORT = {"horizon": 0.5}  # 50-step episodes


def _cfg(tmp_path, method, layout=None, algo="ppo", **kw):
    name = f"{algo}-{layout if method == 'actor' else method}"
    base = dict(algo=algo, method=method, layout=layout, timesteps=256, out=str(tmp_path / name),
                n_envs=2, scenario_overrides=dict(SHORT), checkpoint_freq=128,
                algo_kwargs=dict(PPO_TINY if algo == "ppo" else OFF_TINY), net_arch=[16, 16],
                bc_episodes=1)
    base.update(kw)
    return TrainConfig(**base)


# ----------------------------------------------------------------------------- import
def test_import_is_light():
    code = ("import sys, uav_attitude_env.agents, uav_attitude_env.agents.cli; "
            "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ----------------------------------------------------------------------------- methods
@pytest.mark.parametrize("method,layout,algo", [
    ("actor", "centralized", "ppo"), ("actor", "shared", "ppo"), ("residual", "shared", "ppo"),
    ("gains", "centralized", "ppo"), ("bc", "centralized", "ppo"),
    ("actor", "centralized", "sac"), ("residual", "shared", "td3"),
])
def test_train_save_load_evaluate(tmp_path, method, layout, algo):
    cfg = _cfg(tmp_path, method, layout, algo)
    model = train(cfg, progress=False)
    assert model.num_timesteps >= cfg.timesteps
    out = Path(cfg.out)
    assert (out / "model.zip").exists()
    assert (out / "agent.json").exists() and (out / "policy.pt").exists()
    saved = json.loads((out / "config.json").read_text())
    assert (saved["method"], saved["layout"]) == (method, layout) and "mode" not in saved
    assert saved["algo"] == algo and saved["status"] == "done"
    meta = json.loads((out / "agent.json").read_text())
    assert meta["format"] == "uav-attitude-agent/2" and "mode" not in meta
    assert (meta["method"], meta["layout"]) == (method, layout)
    assert saved["num_timesteps"] == model.num_timesteps
    assert saved["scenario_overrides"] == SHORT
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    logs = list((out / "logs").rglob("progress.csv"))
    assert logs and logs[0].stat().st_size > 0
    assert list((out / "logs").rglob("events.out.tfevents.*"))
    pol = load_policy(out)
    tr = run_episode("paper2022", pol, seed=3, max_steps=20)
    assert tr.torque.shape == (20, 4, 3)
    assert tr.actions.shape == (20, 4, 3)
    assert np.all(np.isfinite(tr.torque))
    # the policy outputs torques in N·m: direct policies stay within the torque limit
    u = pol.act({f"follower_{i}": tr.observations[0, i] for i in range(4)})
    assert set(u) == {f"follower_{i}" for i in range(4)} and u["follower_0"].shape == (3,)
    if method in ("actor", "bc"):
        assert np.all(np.abs(tr.actions) <= 1.0 + 1e-6)


def test_evaluation_suite_scores_a_saved_agent(tmp_path):
    from uav_attitude_env.evaluation.runner import evaluate

    train(_cfg(tmp_path, "residual"), progress=False)
    res = evaluate(str(tmp_path / "ppo-residual"), "v1", split="train",
                   entries=["paper2022"], progress=False, max_steps=10)
    assert res["policy"]["policy_id"] == "ppo-residual"
    m = res["entries"]["paper2022"]["metrics"]
    assert m["peak_torque"]["n"] == len(res["entries"]["paper2022"]["seeds"])
    assert m["peak_torque"]["mean"] > 0


def test_shared_policy_runs_for_other_n(tmp_path):
    train(_cfg(tmp_path, "actor", "shared"), progress=False)
    pol = load_policy(tmp_path / "ppo-shared")
    tr = run_episode("paper2022", pol, seed=1, max_steps=5, num_followers=6)
    assert tr.torque.shape == (5, 6, 3)


def test_env_copies_get_distinct_seeds(tmp_path):
    cfg = _cfg(tmp_path, "actor", "centralized", n_envs=3, algo_kwargs={**PPO_TINY, "batch_size": 32})
    model = train(cfg, progress=False)
    model.env.seed(5)
    obs = model.env.reset()
    assert len({o.tobytes() for o in obs}) == 3
    from uav_attitude_env.gym_env import CoopAttitudeEnv

    for c in range(3):  # copy c is seeded seed + c
        o, _ = CoopAttitudeEnv("paper2022", **SHORT).reset(seed=5 + c)
        np.testing.assert_array_equal(obs[c], o)


# ----------------------------------------------------------------------------- resume
def test_resume_continues_step_count(tmp_path):
    cfg = _cfg(tmp_path, "actor", "centralized")
    m1 = train(cfg, progress=False)
    first = m1.num_timesteps
    ck = latest_checkpoint(cfg.out)
    assert ck.name == f"model_{first}_steps.zip"
    cfg2 = _cfg(tmp_path, "actor", "centralized", timesteps=first + 256)
    m2 = train(cfg2, resume=True, progress=False)
    assert m2.num_timesteps >= first + 256
    saved = json.loads((tmp_path / "ppo-centralized" / "config.json").read_text())
    assert saved["start_timesteps"] == first and saved["started_from"] == str(ck)
    segs = sorted(p.name for p in (tmp_path / "ppo-centralized" / "logs").iterdir())
    assert segs == ["from_000000000", f"from_{first:09d}"]
    rows = (tmp_path / "ppo-centralized" / "logs" / segs[1] / "progress.csv").read_text().splitlines()
    header = rows[0].split(",")
    steps = [float(r.split(",")[header.index("time/total_timesteps")]) for r in rows[1:]]
    assert min(steps) > first  # the count goes on from the checkpoint
    with pytest.raises(ValueError, match="refusing to load a stable-baselines3 model.zip"):
        load_policy(ck)  # a checkpoint is SB3's pickle: only with trust_pickle
    tr = run_episode("paper2022", load_policy(ck, trust_pickle=True), seed=0, max_steps=3)
    assert tr.torque.shape == (3, 4, 3)


def test_learning_curve_report_reads_all_segments(tmp_path):
    from uav_attitude_env.agents.report import plot_learning_curves, read_progress

    cfg = _cfg(tmp_path, "actor", "shared")
    train(cfg, progress=False)
    train(_cfg(tmp_path, "actor", "shared", timesteps=1024), resume=True, progress=False)
    prog = read_progress(cfg.out)
    steps = prog["time/total_timesteps"]
    assert steps.max() >= 1024 and np.all(np.diff(steps) >= 0)
    png = plot_learning_curves({"shared": cfg.out}, tmp_path / "lc.png", {"expert": -1.0})
    assert png.stat().st_size > 1000


def test_bc_from_a_native_dataset(tmp_path):
    from uav_attitude_env.data.generate import generate_native

    data = tmp_path / "data"
    generate_native("fntsmc", "paper2022", 2, data, overrides=dict(SHORT), progress=False)
    cfg = _cfg(tmp_path, "bc", timesteps=50, dataset=str(data))
    train(cfg, progress=False)
    saved = json.loads((tmp_path / "ppo-bc" / "config.json").read_text())
    assert saved["dataset"] == str(data) and saved["dataset_transitions"] == 2 * 50
    assert not (tmp_path / "ppo-bc" / "expert_data").exists()
    # a dataset of another N does not fit the scenario
    data3 = tmp_path / "data3"
    generate_native("fntsmc", "paper2022", 1, data3, overrides={**SHORT, "num_followers": 3},
                    progress=False)
    with pytest.raises(ValueError, match="dataset .* expected \\(84,\\)"):
        train(_cfg(tmp_path, "bc", out=str(tmp_path / "bc3"), dataset=str(data3)), progress=False)
    with pytest.raises(FileNotFoundError, match="not a native dataset"):
        train(_cfg(tmp_path, "bc", out=str(tmp_path / "bc4"), dataset=str(tmp_path)),
              progress=False)


def test_resume_bc_continues(tmp_path):
    cfg = _cfg(tmp_path, "bc", timesteps=100, checkpoint_freq=50)
    train(cfg, progress=False)
    m = train(_cfg(tmp_path, "bc", timesteps=150, checkpoint_freq=50), resume=True, progress=False)
    assert m.num_timesteps == 150
    assert (tmp_path / "ppo-bc" / "checkpoints" / "model_150_steps.zip").exists()


# ----------------------------------------------------------------------------- residual
def _expert_traj(seed, steps, **kw):
    return run_episode("paper2022", make_policy("fntsmc"), seed=seed, max_steps=steps, **kw)


def test_zero_residual_env_reproduces_expert_exactly():
    ref = _expert_traj(4, 400)
    env = ResidualParallelEnv("paper2022", scale=0.2)
    obs, _ = env.reset(seed=4)
    O, U = [np.stack([obs[a][:21] for a in env.possible_agents])], []
    for _ in range(400):
        obs, _, _, _, inf = env.step({a: np.zeros(3) for a in env.agents})
        O.append(np.stack([obs[a][:21] for a in env.possible_agents]))
        U.append(np.stack([inf[a]["torque"] for a in env.possible_agents]))
    np.testing.assert_array_equal(np.array(O), ref.observations)
    np.testing.assert_array_equal(np.array(U), ref.torque)


def test_zero_residual_policy_reproduces_expert_exactly():
    ref = _expert_traj(2, 600)
    pol = ResidualPolicy(make_expert("fntsmc"), lambda x: np.zeros((x.shape[0], 3)), 0.1)
    tr = run_episode("paper2022", pol, seed=2, max_steps=600)
    np.testing.assert_array_equal(tr.observations, ref.observations)
    np.testing.assert_array_equal(tr.torque, ref.torque)
    np.testing.assert_array_equal(tr.internals["dM_hat"], ref.internals["dM_hat"])


def test_zero_residual_vec_env_reproduces_expert_exactly():
    from uav_attitude_env.agents.methods.residual_vec import ResidualVecEnv

    v = ResidualVecEnv("paper2022", 2, scale=0.1, **SHORT)
    v.seed(11)
    o = v.reset()
    obs = [o[:, :21].reshape(2, 4, 21)]
    for _ in range(49):
        o, _, d, _ = v.step(np.zeros((8, 3), np.float32))
        assert not d.any()
        obs.append(o[:, :21].reshape(2, 4, 21))
    o, _, d, infos = v.step(np.zeros((8, 3), np.float32))
    assert d.all() and all(inf["TimeLimit.truncated"] for inf in infos)
    obs.append(np.array([inf["terminal_observation"][:21] for inf in infos]).reshape(2, 4, 21))
    obs = np.array(obs)
    for b in range(2):
        ref = _expert_traj(11 + b, None, **SHORT)
        np.testing.assert_array_equal(obs[:, b], ref.observations)


def test_zero_gain_action_reproduces_expert_exactly():
    ref = _expert_traj(5, 300)
    tr = run_episode("paper2022", GainPolicy(make_expert("fntsmc"),
                                             lambda x: np.zeros((x.shape[0], 5))),
                     seed=5, max_steps=300)
    np.testing.assert_array_equal(tr.observations, ref.observations)
    env = GainEnv("paper2022")
    o, _ = env.reset(seed=5)
    for _ in range(300):
        o, *_ = env.step(np.zeros(5, np.float32))
    np.testing.assert_array_equal(o.reshape(4, 21), ref.observations[300])


def test_gain_action_changes_gains_within_bounds():
    env = GainEnv("paper2022", bounds={"k1": 2.0, "beta": 4.0})
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([1.0, -1.0], np.float32))
    assert info["gains"]["k1"] == pytest.approx(2.0)  # paper k1 = 1
    assert np.allclose(info["gains"]["beta"], 0.2 / 4.0)
    # the fast path (scaled arrays) gives the controller that the scaled gains define
    from uav_attitude_env.baselines import FNTSMC

    ref = FNTSMC(env.par.nominal_model, k1=2.0, beta=0.05)
    ref.reset(0, env.par.nominal_model)
    e = make_expert("fntsmc")
    e.reset(0, env.par.nominal_model)
    sched = GainSchedule(e, {"k1": 2.0, "beta": 4.0})
    obs, _ = env.par.reset(seed=1)
    for _ in range(3):
        sched.apply(np.array([1.0, -1.0]))
        u, u_ref = e.act(obs), ref.act(obs)
        for a in u:
            np.testing.assert_allclose(u[a], u_ref[a], rtol=1e-12, atol=1e-12)
        obs, *_ = env.par.step({a: np.clip(u[a] / 100.0, -1, 1) for a in u})
    with pytest.raises(ValueError, match="unknown gain"):
        GainEnv("paper2022", bounds={"kappa": 2.0})
    with pytest.raises(ValueError, match="cannot be scheduled"):
        e.set_gain_multipliers({"n1": 2.0})  # the observer gains stay fixed
    e.set_gain_multipliers(None)  # back to the base gains: the expert again, bit for bit
    base = make_expert("fntsmc")
    base.reset(0, env.par.nominal_model)
    e.reset(0, env.par.nominal_model)
    np.testing.assert_array_equal(e.act(obs)["follower_1"], base.act(obs)["follower_1"])


def test_residual_torque_is_expert_plus_scaled_residual():
    env = ResidualParallelEnv("paper2022", scale=0.1)
    obs, _ = env.reset(seed=0)
    lim = env.scenario.torque_limit
    a = np.array([0.5, -1.0, 0.25])
    _, _, _, _, inf = env.step({ag: a for ag in env.agents})
    for ag in env.possible_agents:
        want = np.clip(inf[ag]["expert_torque"] + 0.1 * a * lim, -lim, lim)
        np.testing.assert_allclose(inf[ag]["torque"], want, rtol=1e-6)
        np.testing.assert_allclose(inf[ag]["residual_torque"], 0.1 * a * lim)


def test_residual_gate_scales_residual_and_removes_steady_state_bias():
    from uav_attitude_env.agents.methods.residual import error_gate

    env = ResidualParallelEnv("paper2022", scale=0.1, gate=0.1)
    obs, _ = env.reset(seed=0)
    lim = env.scenario.torque_limit
    raw = np.stack([obs[a][:21] for a in env.possible_agents])
    g = np.tanh((np.linalg.norm(raw[:, 0:3], axis=1) + np.linalg.norm(raw[:, 4:7], axis=1)) / 0.1)
    np.testing.assert_allclose(error_gate(raw, 0.1)[:, 0], g)
    a = np.array([0.5, -1.0, 0.25])
    _, _, _, _, inf = env.step({ag: a for ag in env.agents})
    for k, ag in enumerate(env.possible_agents):
        np.testing.assert_allclose(inf[ag]["residual_torque"], 0.1 * g[k] * a * lim)
    # a constant residual (a bias) no longer turns into a steady-state error
    def const(x):
        return np.full((x.shape[0], 3), 0.3)

    final = {}
    for gate in (None, 0.1):
        pol = ResidualPolicy(make_expert("fntsmc"), const, 0.1, gate=gate)
        final[gate] = run_episode("paper2022", pol, seed=3, horizon=20.0).attitude_error_deg[-1].max()
    assert final[None] > 1.0 and final[0.1] < 0.01


def test_residual_penalty_is_subtracted_from_reward():
    a = np.array([0.5, -1.0, 0.25])
    rewards = []
    for pen in (0.0, 2.0):
        env = ResidualParallelEnv("paper2022", scale=0.1, penalty=pen)
        env.reset(seed=0)
        _, r, *_ = env.step({ag: a for ag in env.agents})
        rewards.append(r["follower_0"])
    assert rewards[0] - rewards[1] == pytest.approx(2.0 * 0.01 * float(a @ a), rel=1e-9)
    from uav_attitude_env.agents.methods.residual_vec import ResidualVecEnv

    v = ResidualVecEnv("paper2022", 1, scale=0.1, penalty=2.0)
    v.seed(0)
    v.reset()
    _, rv, _, _ = v.step(np.tile(a, (4, 1)).astype(np.float32))
    assert rv[0] == pytest.approx(rewards[1], rel=1e-5)


def test_observer_tracks_lumped_disturbance_with_residual():
    """With a constant residual the synced observer still estimates the true ΔM;
    without the sync it would be off by the residual torque (3 N·m per axis)."""
    pol = ResidualPolicy(make_expert("fntsmc"), lambda x: np.full((x.shape[0], 3), 0.3), 0.1)
    tr = run_episode("paper2022", pol, seed=3, max_steps=1000)
    err = tr.internals["dM_hat"][200:] - tr.lumped_disturbance[200:]
    assert np.sqrt(np.mean(err**2)) < 0.1

    e = make_expert("fntsmc")  # unsynced reference: the bias appears in the estimate
    e_sync = make_expert("fntsmc")
    nom = make_policy("fntsmc")
    from uav_attitude_env.env import CoopAttitudeParallelEnv

    env = CoopAttitudeParallelEnv("paper2022")
    obs, _ = env.reset(seed=3)
    for p in (e, e_sync, nom):
        p.reset(3, env.nominal_model)
    u = e_sync.act(obs)
    e.act(obs)
    U = np.stack([u[a] for a in env.agents])
    sync_applied_torque(e_sync, U + 3.0, U)  # as if 3 N·m more had been applied
    # the next estimates differ by the observer's response to the 3 N·m step: the O2
    # integrator φ moved by −dt·n₁·3 per axis, so ΔM̂ = φ + n₁J*ω̃ + ξ moved by the same
    obs2, *_ = env.step({a: np.clip(u[a] / 100.0, -1, 1) for a in env.agents})
    e.act(obs2)
    e_sync.act(obs2)
    d = e_sync.internals()["dM_hat"] - e.internals()["dM_hat"]
    np.testing.assert_allclose(d, -0.01 * 20.0 * 3.0, rtol=1e-9)


# ----------------------------------------------------------------------------- bad input
def test_unknown_algo_method_layout():
    with pytest.raises(ValueError, match="unknown algo 'a2c'"):
        TrainConfig(algo="a2c")
    with pytest.raises(ValueError, match=r"method: unknown method 'imitation'; valid methods "
                                         r"are \['actor', 'residual', 'gains', 'bc'\]"):
        TrainConfig(method="imitation")
    with pytest.raises(ValueError, match=r"layout: unknown layout 'ring'; valid layouts are "
                                         r"\['centralized', 'shared'\]"):
        TrainConfig(layout="ring")
    with pytest.raises(ValueError, match=r"layout: method 'gains' allows layout\(s\) "
                                         r"\['centralized'\], got 'shared'"):
        TrainConfig(method="gains", layout="shared")
    with pytest.raises(ValueError, match="residual_scale"):
        TrainConfig(method="residual", residual_scale=0.0)
    with pytest.raises(ValueError, match="timesteps"):
        TrainConfig(timesteps=0)


def test_cli_rejects_unknown_algo_and_method(tmp_path):
    from uav_attitude_env.agents import config as acfg
    from uav_attitude_env.agents import constants, saved
    from uav_attitude_env.agents.saved import format as fmt

    from uav_attitude_env.cli import main

    # one list of methods, layouts and algorithms: the config, the saved-agent format and
    # the CLI (which reads agents.constants) all use the same objects
    assert acfg.METHODS is constants.METHODS and fmt.METHODS is constants.METHODS
    assert fmt.METHOD_LAYOUTS is constants.METHOD_LAYOUTS
    assert acfg.ALGO_NAMES is constants.ALGO_NAMES and saved.format.LAYOUTS is constants.LAYOUTS

    for args in (["--algo", "a2c"], ["--method", "imitation"], ["--mode", "imitation"],
                 ["--method", "gains", "--layout", "shared"]):
        with pytest.raises(SystemExit):
            main(["train", *args, "--out", str(tmp_path / "x")])


def test_new_run_refuses_to_mix_with_an_old_one(tmp_path):
    cfg = _cfg(tmp_path, "actor", "centralized")
    train(cfg, progress=False)
    with pytest.raises(FileExistsError, match="already holds a training run"):
        train(cfg, progress=False)
    train(_cfg(tmp_path, "actor", "centralized", timesteps=128, checkpoint_freq=64), progress=False,
          overwrite=True)
    names = sorted(p.name for p in (tmp_path / "ppo-centralized" / "checkpoints").iterdir())
    assert names == ["model_128_steps.zip", "model_64_steps.zip"]  # old checkpoints removed


def test_resume_from_missing_checkpoint(tmp_path):
    cfg = _cfg(tmp_path, "actor", "centralized")
    with pytest.raises(FileNotFoundError, match="no checkpoint found"):
        train(cfg, resume=True, progress=False)
    with pytest.raises(FileNotFoundError, match="nope.zip"):
        train(cfg, resume=tmp_path / "nope.zip", progress=False)


def test_model_spaces_must_match_scenario(tmp_path):
    cfg = _cfg(tmp_path, "actor", "centralized")
    train(cfg, progress=False)
    pol = load_policy(cfg.out)
    with pytest.raises(ValueError, match="model spaces do not match .*3 followers"):
        run_episode("paper2022", pol, seed=0, max_steps=2, num_followers=3)
    ck = latest_checkpoint(cfg.out)
    other = _cfg(tmp_path, "actor", "centralized", out=str(tmp_path / "n3"),
                 scenario_overrides={**SHORT, "num_followers": 3})
    with pytest.raises(ValueError, match="outside the run directory"):
        train(other, resume=ck, progress=False)  # another run's pickle: refused unread
    with pytest.raises(ValueError, match="model spaces do not match scenario 'paper2022'"):
        train(other, resume=ck, progress=False, trust_pickle=True)


def test_training_refuses_test_seeds(tmp_path):
    with pytest.raises(ValueError, match="test seeds"):
        train(_cfg(tmp_path, "actor", "centralized", seed=100_000), progress=False)


def test_load_policy_errors(tmp_path):
    with pytest.raises(ValueError, match="no agent.json"):
        load_policy(tmp_path / "missing")
    d = tmp_path / "bad"
    d.mkdir()
    (d / "model.zip").write_bytes(b"")
    with pytest.raises(ValueError, match="refusing to load a stable-baselines3 model.zip"):
        load_policy(d)
    with pytest.raises(ValueError, match="no config.json"):
        load_policy(d, trust_pickle=True)
    (d / "agent.json").write_text("{not json")
    (d / "policy.pt").write_bytes(b"")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_policy(d)


@pytest.mark.parametrize("method", ["residual", "gains", "actor"])
def test_frame_stacked_agents_start_each_episode_with_no_history(method):
    """A reused frame-stacked agent acts in its second episode exactly as a fresh copy
    does: the frame history of the first episode is not carried over (ActorPolicy always
    did this; ResidualPolicy and GainPolicy did not)."""
    import torch
    from uav_attitude_env.agents.methods.residual import EXPERT_FEATURES, make_expert
    from uav_attitude_env.agents.saved.format import make_mlp_actor
    from uav_attitude_env.agents.saved.loading import ActorPolicy
    from uav_attitude_env.agents.saved.predictor import ActorPredictor

    from uav_attitude_env.task import OBS_DIM

    scen = "ladder-2"
    n = 4

    def build():
        torch.manual_seed(0)
        if method == "residual":
            width, out = OBS_DIM + EXPERT_FEATURES, 3
        elif method == "gains":
            width, out = OBS_DIM * n, GainSchedule(make_expert("fntsmc"), None).dim
        else:
            width, out = OBS_DIM, 3
        pred = ActorPredictor(make_mlp_actor([2 * width, 16, out], "tanh", "clip"), None, 2)
        if method == "residual":
            return ResidualPolicy(make_expert("fntsmc"), pred, 0.5, "shared")
        if method == "gains":
            return GainPolicy(make_expert("fntsmc"), pred)
        return ActorPolicy(pred, "shared")

    def torques(pol, seed):
        return run_episode(scen, pol, seed=seed, max_steps=40, record=("torque",)).torque

    reused = build()
    first = torques(reused, 1)
    again = torques(reused, 2)
    fresh = torques(build(), 2)
    assert not np.array_equal(first[:5], again[:5])  # the episodes differ
    np.testing.assert_array_equal(again, fresh)
