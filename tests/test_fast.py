"""The fast trainer (agents/fast_ppo.py) and its saved agents (agents/fast_policy.py)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from uav_attitude_env.agents.config import TrainConfig, recipe  # noqa: E402
from uav_attitude_env.agents.fast_ppo import RunningNorm, train_fast  # noqa: E402
from uav_attitude_env.agents.saved import AgentFileError  # noqa: E402
from uav_attitude_env.agents.saved.loading import load_policy  # noqa: E402

from uav_attitude_env.batched import BatchedCoopAttitude  # noqa: E402


def _cfg(tmp_path, name="run", **kw):
    base = dict(algo="ppo", layout="shared", framework="fast", scenario="ladder-2",
                scenario_overrides={"horizon": 0.5}, timesteps=4000, n_envs=4,
                net_arch=[16, 16], normalize_obs=True, out=str(tmp_path / name),
                algo_kwargs={"n_steps": 25, "batch_size": 100, "n_epochs": 2})
    base.update(kw)
    return TrainConfig(**base)


def _reference_actions(out, obs, history):
    """Deterministic actions rebuilt from policy.pt by hand: normalise, run the MLP (tanh
    between Linear layers), clip; the input is [obs, own last k actions]."""
    meta = json.loads((out / "agent.json").read_text())
    t = torch.load(out / "policy.pt", weights_only=True)
    n = len(meta["actor"]["sizes"]) - 1
    k, A = meta["action_history"], meta["action_dim"]
    R, D = obs.shape
    hist = np.zeros((R, k * A))
    acts = []
    for x in list(obs[None]) * history:
        z = np.concatenate([x, hist], axis=1) if k else x.astype(np.float64)
        m, v = t["obs_norm.mean"].numpy(), t["obs_norm.var"].numpy()
        z = np.clip((z - m) / np.sqrt(v + meta["obs_norm"]["epsilon"]), -10, 10)
        h = torch.as_tensor(z, dtype=torch.float32)
        for j in range(n):
            h = h @ t[f"net.{2 * j}.weight"].T + t[f"net.{2 * j}.bias"]
            if j < n - 1:
                h = torch.tanh(h)
        a = np.clip(h.numpy().astype(np.float64), -1, 1)
        acts.append(a)
        if k:
            hist = np.concatenate([hist[:, A:], a], axis=1)
    return acts


@pytest.mark.parametrize("history", [0, 2])
def test_fast_trainer_runs_and_its_agent_round_trips(tmp_path, history):
    cfg = _cfg(tmp_path, fast={"action_history": history, "action_rate_penalty": 1.0,
                               "caps_temporal": 0.1, "caps_spatial": 0.1})
    run = train_fast(cfg, progress=False)
    out = tmp_path / "run"
    assert run.num_timesteps >= 4000 and run.steps_per_s > 0
    done = json.loads((out / "config.json").read_text())
    assert done["status"] == "done" and done["num_timesteps"] == run.num_timesteps
    rows = (out / "progress.csv").read_text().splitlines()
    assert len(rows) == 1 + run.num_timesteps // (25 * 4 * 4)
    pol = load_policy(out)
    env = BatchedCoopAttitude("ladder-2", 2, horizon=0.5)
    obs, _ = env.reset(seed=3)
    pol.reset_batch(env.nominal_models(), [3, 4])
    lim = env.torque_limits[:, None, :]
    # the same observation three times: with a history the actions differ, and must match
    # the hand-built reference that feeds the own last actions back
    x = obs.reshape(-1, obs.shape[-1])
    ref = _reference_actions(out, x, 3)
    got = [pol.act_batch(obs) / lim for _ in range(3)]
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g.reshape(r.shape), r, atol=1e-5)
    if history:
        assert not np.allclose(got[0], got[1])  # the history changes the input
        pol.reset_envs(np.array([True, True]))
        np.testing.assert_allclose(pol.act_batch(obs) / lim, got[0], atol=1e-6)


def test_fast_recipe_from_the_cli(tmp_path):
    out = tmp_path / "cli"
    p = subprocess.run(
        [sys.executable, "-m", "uav_attitude_env.cli", "train", "--recipe", "ppo-fast-paper2022",
         "--seed", "0", "--out", str(out), "--timesteps", "3000", "--n-envs", "2",
         "--horizon", "0.3", "--select-every", "0", "--no-progress",
         "--algo-kwargs", '{"n_steps": 10, "batch_size": 64, "n_epochs": 1}',
         "--fast", '{"action_history": 1}'], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert (out / "agent.json").exists() and (out / "policy.pt").exists()
    meta = json.loads((out / "agent.json").read_text())
    assert meta["trainer"] == "fast" and meta["action_history"] == 1
    assert meta["train_config"]["fast"] == {"torch_threads": 1, "action_history": 1}
    from uav_attitude_env.rollout import rollout_batched

    tr = rollout_batched("paper2022", load_policy(out), [0, 1], max_steps=20)
    assert all(np.isfinite(t.torque).all() for t in tr)


def test_bad_fast_settings_are_refused_naming_them(tmp_path):
    with pytest.raises(ValueError, match="fast: unknown key"):
        _cfg(tmp_path, fast={"caps": 1})
    with pytest.raises(ValueError, match="fast.caps_sigma"):
        _cfg(tmp_path, fast={"caps_sigma": -1})
    with pytest.raises(ValueError, match="fast.action_history"):
        _cfg(tmp_path, fast={"action_history": 1.5})
    with pytest.raises(ValueError, match="frame_stack"):
        _cfg(tmp_path, frame_stack=2)
    with pytest.raises(ValueError, match="use_sde"):
        _cfg(tmp_path, algo_kwargs={"use_sde": True})
    with pytest.raises(ValueError, match="method 'actor' or 'residual' and layout 'shared'"):
        _cfg(tmp_path, layout="centralized")
    with pytest.raises(ValueError, match="method 'actor' or 'residual' and layout 'shared'"):
        _cfg(tmp_path, method="residual", layout="centralized")
    with pytest.raises(ValueError, match="only used with framework 'fast'"):
        _cfg(tmp_path, framework="sb3", fast={"action_history": 1})
    with pytest.raises(ValueError, match="test seeds"):
        train_fast(_cfg(tmp_path, seed=100_000), progress=False)


def test_a_tampered_fast_agent_is_refused(tmp_path):
    train_fast(_cfg(tmp_path, timesteps=400, fast={"action_history": 1}), progress=False)
    out = tmp_path / "run"
    meta = json.loads((out / "agent.json").read_text())
    for field, bad in (("action_history", -1), ("action_dim", 4), ("action_history", True)):
        (out / "agent.json").write_text(json.dumps({**meta, field: bad}))
        with pytest.raises(AgentFileError, match=field):
            load_policy(out)


def test_running_norm_matches_the_moments_of_all_rows():
    rng = np.random.default_rng(0)
    chunks = [rng.normal(3.0, 2.0, (n, 4)) for n in (7, 100, 1)]
    norm = RunningNorm(4, clip=10.0)
    for c in chunks:
        norm.update(c)
    allx = np.concatenate(chunks)
    np.testing.assert_allclose(norm.mean, allx.mean(0), rtol=1e-5)
    np.testing.assert_allclose(norm.var, allx.var(0), rtol=1e-4)


def test_caps_spatial_makes_the_policy_locally_smooth(tmp_path):
    """A heavy spatial CAPS weight flattens the mean action around visited states."""
    out = {}
    for name, fast in (("plain", {}), ("caps", {"caps_spatial": 50.0, "caps_sigma": 0.5})):
        train_fast(_cfg(tmp_path, name, timesteps=6000, fast=fast, seed=1,
                        algo_kwargs={"n_steps": 25, "batch_size": 100, "n_epochs": 4,
                                     "learning_rate": 3e-3}), progress=False)
        out[name] = load_policy(tmp_path / name)
    env = BatchedCoopAttitude("ladder-2", 8, horizon=0.5)
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(0)
    spread = {}
    for name, pol in out.items():
        pol.reset_batch(env.nominal_models())
        a0 = pol.act_batch(obs)
        a1 = pol.act_batch(obs + rng.normal(0, 0.05, obs.shape).astype(np.float32))
        spread[name] = float(np.abs(a1 - a0).mean())
    assert spread["caps"] < 0.5 * spread["plain"], spread


# ======================================================================================
# Learning (slow)
# ======================================================================================


def _success_and_return(pol, scenario, seeds):
    from uav_attitude_env.metrics import episode_metrics
    from uav_attitude_env.rollout import rollout_batched

    tr = rollout_batched(scenario, pol, seeds)
    ms = [episode_metrics(t) for t in tr]
    return (float(np.mean([m["success"] for m in ms])),
            float(np.mean([t.rewards.sum() for t in tr])))


@pytest.mark.slow
def test_fast_recipe_beats_zero_and_random_on_ladder1_within_a_minute(tmp_path):
    from uav_attitude_env.policy import RandomPolicy, ZeroPolicy

    # one follower: 256 envs give the 256 rows per step the recipe has on paper2022
    cfg = recipe("ppo-fast-paper2022", scenario="ladder-1", out=str(tmp_path / "l1"),
                 timesteps=500_000, n_envs=256, select_every=0, seed=0)
    t0 = time.time()
    train_fast(cfg, progress=False)
    wall = time.time() - t0
    seeds = list(range(10))  # training seeds of the suite (v1 train split)
    _, r_agent = _success_and_return(load_policy(tmp_path / "l1"), "ladder-1", seeds)
    _, r_zero = _success_and_return(ZeroPolicy(), "ladder-1", seeds)
    _, r_rand = _success_and_return(RandomPolicy(), "ladder-1", seeds)
    assert wall < 60.0 * 1.5, wall  # a minute on a quiet machine; slack for load
    assert r_agent > max(r_zero, r_rand), (r_agent, r_zero, r_rand)



def test_an_mlp_agent_without_messages_acts_on_the_compiled_entries_and_sends_zeros(tmp_path):
    """As the SB3 agents do (agents/saved/loading.py): on a scenario with a communication
    block and messages ('pinned', message_dim 10) a fast MLP trained without them acts on
    entries 0-20 (formed from what the follower receives) and sends a zero message."""
    train_fast(_cfg(tmp_path), progress=False)
    pol = load_policy(tmp_path / "run")
    env = BatchedCoopAttitude("pinned", 2)
    obs, _ = env.reset(seed=3)
    assert obs.shape[-1] > 21
    pol.reset_batch(env.nominal_models(), [3, 4])
    act = pol.act_batch(obs)
    assert act.shape == (2, env.num_followers, 3 + 10)
    np.testing.assert_array_equal(act[..., 3:], 0.0)
    ref = _reference_actions(tmp_path / "run", obs[..., :21].reshape(-1, 21), 1)[0]
    lim = env.torque_limits[:, None, :]
    np.testing.assert_allclose((act[..., :3] / lim).reshape(ref.shape), ref, atol=1e-5)
    from uav_attitude_env.rollout import rollout_batched

    tr = rollout_batched("pinned", pol, [0], max_steps=5)  # the env form users score with
    assert tr[0].torque.shape == (5, env.num_followers, 3) and np.isfinite(tr[0].torque).all()

@pytest.mark.parametrize("policy", ["mlp", "graph"])
def test_a_message_emitting_agent_runs_in_every_env_form(tmp_path, policy):
    """A fast agent trained on 'pinned' (message_dim 10: actions of 3 + 10), with the MLP
    or the graph actor (agents/graph_policy.py), acts through the batched rollout, the
    ParallelEnv, the AEC env, the centralised Gymnasium env and the Gymnasium VectorEnv."""
    import uav_attitude_env as u
    from uav_attitude_env.gym_env import CoopAttitudeEnv
    from uav_attitude_env.rollout import rollout_batched
    from uav_attitude_env.vector_env import CoopAttitudeVectorEnv

    train_fast(_cfg(tmp_path, scenario="pinned", timesteps=800, fast={"policy": policy}),
               progress=False)
    pol = load_policy(tmp_path / "run")
    assert pol.A == 13
    tr = rollout_batched("pinned", pol, [0, 1], max_steps=15)
    assert all(t.torque.shape == (15, 4, 3) and np.isfinite(t.torque).all() for t in tr)

    par = u.parallel_env("pinned", action_mode="torque", max_cycles=5)
    obs, _ = par.reset(seed=0)
    pol.reset(seed=0, nominal=par.core.nominal_models()[0])
    while par.agents:
        acts = pol.act(obs)
        assert all(a.shape == (13,) for a in acts.values())
        obs, *_ = par.step(acts)

    aec = u.env("pinned", action_mode="torque", max_cycles=5)
    aec.reset(seed=0)
    pol.reset(seed=0, nominal=aec.unwrapped.core.nominal_models()[0])
    acts = {}
    for agent in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        if term or trunc:
            aec.step(None)
            continue
        if not acts:  # one joint decision per cycle, from every follower's observation
            acts = pol.act({a: aec.observe(a) for a in aec.agents})
        aec.step(acts.pop(agent))

    genv = CoopAttitudeEnv("pinned", max_cycles=5)
    o, _ = genv.reset(seed=0)
    N, D = 4, genv.observation_space.shape[0] // 4
    pol.reset_batch(par.core.nominal_models())
    lim = np.asarray(par.core.nominal_models()[0].torque_limit)
    for _ in range(5):
        u_ = pol.act_batch(o.reshape(1, N, D))[0]
        u_[:, :3] /= lim  # the centralised env takes normalised torques, then messages
        o, *_ = genv.step(u_.reshape(-1).astype(np.float32))

    venv = CoopAttitudeVectorEnv("pinned", num_envs=2, action_mode="torque", max_cycles=5)
    o, _ = venv.reset(seed=0)
    pol.reset_batch(venv.core.nominal_models())
    for _ in range(5):  # the vector env's observations are flat (B, N·D)
        u_ = pol.act_batch(o.reshape(2, N, D))
        o, *_ = venv.step(u_.reshape(venv.action_space.shape).astype(np.float32))
    assert np.isfinite(o).all()


@pytest.mark.slow
def test_fast_and_sb3_on_ladder1_with_the_same_step_budget(tmp_path):
    """Same scenario, reward, network, budget (500 k slot steps): the fast recipe's final
    agent does at least as well as SB3's ppo-shared-ladder1 settings (mean return on 10
    training seeds) and trains faster. SB3 keeps its own rollout settings (512 steps × 16
    envs, minibatch 512, 10 epochs); see docs/agents.md for why the two differ."""
    from uav_attitude_env.agents.train import train

    budget = 500_000
    fast_cfg = recipe("ppo-fast-paper2022", scenario="ladder-1", out=str(tmp_path / "fast"),
                      timesteps=budget, n_envs=256, select_every=0, seed=0)
    sb3_cfg = recipe("ppo-shared-ladder1", out=str(tmp_path / "sb3"), timesteps=budget,
                     select_every=0, seed=0, checkpoint_freq=10 * budget)
    walls = {}
    for name, cfg in (("fast", fast_cfg), ("sb3", sb3_cfg)):
        t0 = time.time()
        train(cfg, progress=False)
        walls[name] = time.time() - t0
    seeds = list(range(10))
    s_fast, r_fast = _success_and_return(load_policy(tmp_path / "fast"), "ladder-1", seeds)
    s_sb3, r_sb3 = _success_and_return(load_policy(tmp_path / "sb3"), "ladder-1", seeds)
    print(f"fast: success {s_fast:.2f} return {r_fast:.1f} in {walls['fast']:.0f} s; "
          f"sb3: success {s_sb3:.2f} return {r_sb3:.1f} in {walls['sb3']:.0f} s")
    assert walls["fast"] < walls["sb3"]
    assert s_fast >= s_sb3 and r_fast >= r_sb3 - 0.1 * abs(r_sb3), (s_fast, r_fast, s_sb3, r_sb3)


def _residual_cfg(tmp_path, **kw):
    return _cfg(tmp_path, method="residual", residual_scale=0.2, residual_penalty=0.3,
                residual_gate=0.1, log_std_init=-1.0, **kw)


def test_fast_residual_rows_equal_the_sb3_residual_wrapper():
    """The fast trainer's residual rows against ResidualVecEnv (agents/methods/residual_vec.py)
    on the same seeds and residuals: features, penalised rewards, episode ends and the
    final observation's features (horizon 0.1 s: several episode ends)."""
    pytest.importorskip("stable_baselines3")
    from uav_attitude_env.agents.fast_rows import _ResidualRows
    from uav_attitude_env.agents.methods.residual_vec import ResidualVecEnv

    cfg = TrainConfig(algo="ppo", method="residual", layout="shared", framework="fast", scenario="ladder-2",
                      scenario_overrides={"horizon": 0.1}, n_envs=3, residual_scale=0.2,
                      residual_penalty=0.3, residual_gate=0.1, out="unused")
    rows = _ResidualRows(BatchedCoopAttitude("ladder-2", 3, horizon=0.1), cfg)
    ref = ResidualVecEnv("ladder-2", 3, scale=0.2, penalty=0.3, gate=0.1, horizon=0.1)
    ref.seed(7)
    np.testing.assert_allclose(rows.reset(7), ref.reset(), atol=1e-6)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(25):
        a = rng.uniform(-1.5, 1.5, (rows.R, 3))
        obs, rew, done, tl, final, _, _ = rows.step(a)
        ref.step_async(a)
        r_obs, r_rew, r_done, infos = ref.step_wait()
        np.testing.assert_allclose(obs, r_obs, atol=1e-5)
        np.testing.assert_allclose(rew, r_rew, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(done, r_done)
        for s in np.flatnonzero(tl):
            np.testing.assert_allclose(final[s], infos[s]["terminal_observation"], atol=1e-5)
        ends += int(done.sum())
    assert ends > 0


def test_fast_residual_agent_round_trips_to_the_same_actions(tmp_path):
    """A residual agent of the fast trainer is an ordinary residual agent: load_policy gives
    a ResidualPolicy whose torque is the expert's plus scale·gate·MLP(features)·u_max,
    rebuilt here by hand from policy.pt and a fresh expert."""
    from uav_attitude_env.agents.methods.residual import ResidualPolicy, error_gate

    from uav_attitude_env.registry import make_policy

    run = train_fast(_residual_cfg(tmp_path), progress=False)
    assert run.num_timesteps >= 4000
    out = tmp_path / "run"
    meta = json.loads((out / "agent.json").read_text())
    assert (meta["method"], meta["layout"]) == ("residual", "shared") and "trainer" not in meta
    assert meta["train_config"]["framework"] == "fast"
    pol = load_policy(out)
    assert isinstance(pol, ResidualPolicy)
    env = BatchedCoopAttitude("ladder-2", 2, horizon=0.5)
    obs, _ = env.reset(seed=3)
    noms = env.nominal_models()
    lim = env.torque_limits[:, None, :]
    expert = make_policy("fntsmc", None)
    pol.reset_batch(noms, [3, 4])
    expert.reset_batch(noms, [3, 4])
    got = pol.act_batch(obs)
    u_e = expert.act_batch(obs)
    B, N = obs.shape[:2]
    feats = np.concatenate([obs, np.clip(u_e / lim, -1, 1)], axis=-1).reshape(B * N, -1)
    t = torch.load(out / "policy.pt", weights_only=True)
    m, v = t["obs_norm.mean"].numpy(), t["obs_norm.var"].numpy()
    h = torch.as_tensor(np.clip((feats - m) / np.sqrt(v + meta["obs_norm"]["epsilon"]), -10, 10),
                        dtype=torch.float32)
    n = len(meta["actor"]["sizes"]) - 1
    for j in range(n):
        h = h @ t[f"net.{2 * j}.weight"].T + t[f"net.{2 * j}.bias"]
        if j < n - 1:
            h = torch.tanh(h)
    res = np.clip(h.numpy().astype(np.float64), -1, 1).reshape(B, N, 3) * error_gate(obs, 0.1)
    np.testing.assert_allclose(got, u_e + 0.2 * res * lim, rtol=1e-5, atol=1e-6)
    assert np.abs(res).max() > 0  # the residual is not trivially zero


def test_fast_residual_settings_are_refused_naming_them(tmp_path):
    with pytest.raises(ValueError, match="method 'residual'"):
        _residual_cfg(tmp_path, fast={"action_history": 1})
    with pytest.raises(ValueError, match="method 'residual'"):
        _residual_cfg(tmp_path, fast={"policy": "graph"})
