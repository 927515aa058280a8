"""The fast off-policy trainer (agents/fast_sac.py): a compact SAC on the fast PPO's rows."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from uav_attitude_env.agents.config import TrainConfig, recipe  # noqa: E402
from uav_attitude_env.agents.fast_policy import FastActorPolicy  # noqa: E402
from uav_attitude_env.agents.fast_sac import _export, _SACNets, train_fast_sac  # noqa: E402
from uav_attitude_env.agents.saved.common import RunningNorm  # noqa: E402
from uav_attitude_env.agents.saved.loading import load_policy  # noqa: E402
from uav_attitude_env.agents.train import train  # noqa: E402

from uav_attitude_env.batched import BatchedCoopAttitude  # noqa: E402

SMALL = {"learning_starts": 400, "buffer_size": 5000, "batch_size": 64, "gradient_steps": 2}


def _cfg(tmp_path, name="run", **kw):
    base = dict(algo="sac", layout="shared", framework="fast", scenario="ladder-2",
                scenario_overrides={"horizon": 0.5}, timesteps=3000, n_envs=4,
                net_arch=[16, 16], normalize_obs=True, out=str(tmp_path / name),
                algo_kwargs=dict(SMALL))
    base.update(kw)
    return TrainConfig(**base)


def _reference_actions(out, x):
    """Deterministic actions rebuilt from policy.pt by hand: normalise, the MLP (ReLU between
    Linear layers), then tanh (the squashed mean)."""
    meta = json.loads((out / "agent.json").read_text())
    assert meta["actor"]["output"] == "tanh" and meta["actor"]["activation"] == "relu"
    t = torch.load(out / "policy.pt", weights_only=True)
    n = len(meta["actor"]["sizes"]) - 1
    m, v = t["obs_norm.mean"].numpy(), t["obs_norm.var"].numpy()
    z = np.clip((x - m) / np.sqrt(v + meta["obs_norm"]["epsilon"]), -10, 10)
    h = torch.as_tensor(z, dtype=torch.float32)
    for j in range(n):
        h = h @ t[f"net.{2 * j}.weight"].T + t[f"net.{2 * j}.bias"]
        if j < n - 1:
            h = torch.relu(h)
    return np.tanh(h.numpy().astype(np.float64))


def test_fast_sac_trains_and_its_agent_round_trips(tmp_path):
    run = train(_cfg(tmp_path, select_every=1500, select_seeds=2), progress=False)
    out = tmp_path / "run"
    assert run.num_timesteps >= 3000 and run.steps_per_s > 0
    done = json.loads((out / "config.json").read_text())
    assert done["status"] == "done" and done["num_timesteps"] == run.num_timesteps
    rows = (out / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("timesteps,wall_s,ep_return_mean,critic_loss")
    last = rows[-1].split(",")
    assert int(last[0]) == run.num_timesteps and int(last[-1]) > 0  # updates were made
    assert (out / "best" / "agent.json").exists() and (out / "selection.csv").exists()
    pol = load_policy(out)
    assert isinstance(pol, FastActorPolicy)
    env = BatchedCoopAttitude("ladder-2", 2, horizon=0.5)
    obs, _ = env.reset(seed=3)
    pol.reset_batch(env.nominal_models(), [3, 4])
    lim = env.torque_limits[:, None, :]
    got = pol.act_batch(obs) / lim
    ref = _reference_actions(out, obs.reshape(-1, obs.shape[-1]).astype(np.float64))
    np.testing.assert_allclose(got.reshape(ref.shape), ref, atol=1e-5)
    assert np.all(np.abs(got) < 1.0)


def test_the_saved_agent_acts_with_the_in_memory_squashed_mean(tmp_path):
    """The exported actor against the trainer's own networks: tanh of the mean path, on
    normalised inputs, for inputs with an action history."""
    torch.manual_seed(0)
    cfg = _cfg(tmp_path, fast={"action_history": 2})
    W, A = 21 + 2 * 3, 3
    nets = _SACNets(torch, W, A, cfg)
    rng = np.random.default_rng(1)
    norm = RunningNorm(W, cfg.norm_clip)
    norm.update(rng.normal(0.5, 2.0, (500, W)))
    with torch.no_grad():  # a non-trivial log-std head: the deterministic action ignores it
        nets.log_std.weight.normal_()
    _export(nets, norm, cfg, __import__("uav_attitude_env.agents.fast_ppo",
                                        fromlist=["FastOptions"]).FastOptions(action_history=2),
            A, tmp_path / "agent")
    pol = load_policy(tmp_path / "agent")
    env = BatchedCoopAttitude("ladder-2", 2, horizon=0.5)
    obs, _ = env.reset(seed=5)
    pol.reset_batch(env.nominal_models(), [5, 6])
    lim = env.torque_limits[:, None, :]
    hist = np.zeros((obs.shape[0] * obs.shape[1], 2 * A))
    for _ in range(3):
        x = np.concatenate([obs.reshape(-1, 21).astype(np.float64), hist], axis=1)
        with torch.no_grad():
            want = torch.tanh(nets.actor.net(torch.from_numpy(norm(x)))).numpy()
        got = (pol.act_batch(obs) / lim).reshape(want.shape)
        np.testing.assert_allclose(got, want, atol=1e-6)
        hist = np.concatenate([hist[:, A:], want], axis=1)


def test_the_squashed_gaussian_log_prob_matches_torch_distributions():
    """SAC's log π(a|s) with the tanh correction against torch.distributions'
    TransformedDistribution(Normal, TanhTransform) at the same sample."""
    from torch.distributions import Independent, Normal, TransformedDistribution
    from torch.distributions.transforms import TanhTransform

    torch.manual_seed(0)
    cfg = TrainConfig(algo="sac", layout="shared", framework="fast", net_arch=[8], out="unused")
    nets = _SACNets(torch, 5, 3, cfg)
    x = torch.randn(64, 5)
    a, logp = nets.sample(torch, x, torch.Generator().manual_seed(1))
    with torch.no_grad():
        h = nets.actor.net[:-1](x)
        mu, std = nets.actor.net[-1](h), nets.log_std(h).clamp(-20, 2).exp()
        dist = TransformedDistribution(Independent(Normal(mu, std), 1), [TanhTransform()])
        ref = dist.log_prob(a.clamp(-1 + 1e-6, 1 - 1e-6))
    keep = (a.abs() < 0.999).all(-1)  # away from ±1, where the ε of SB3's formula matters
    np.testing.assert_allclose(logp.detach()[keep].numpy(), ref[keep].numpy(), rtol=1e-3,
                               atol=1e-3)


def test_same_seed_same_weights_other_seed_other_weights(tmp_path):
    def weights(name, seed):
        train_fast_sac(_cfg(tmp_path, name, timesteps=1500, seed=seed), progress=False)
        return torch.load(tmp_path / name / "policy.pt", weights_only=True)

    a, b, c = weights("a", 0), weights("b", 0), weights("c", 1)
    assert set(a) == set(b)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert any(not torch.equal(a[k], c[k]) for k in a if k.startswith("net."))


def test_time_limit_ends_bootstrap_and_divergences_do_not(tmp_path, monkeypatch):
    """Every stored transition: the next input is the env's final observation where an
    episode hit its time limit, and only a termination is stored as terminal."""
    import uav_attitude_env.agents.fast_sac as fs
    from uav_attitude_env.agents.fast_rows import _Rows

    seen, added = [], []
    step0, add0 = _Rows.step, fs._Replay.add

    def step(self, a):
        r = step0(self, a)
        seen.append((r[0].copy(), r[2].copy(), r[3].copy(),
                     None if r[4] is None else r[4].copy()))
        return r

    def add(self, x, a, r, x2, term):
        added.append((x2.copy(), term.copy()))
        return add0(self, x, a, r, x2, term)

    monkeypatch.setattr(_Rows, "step", step)
    monkeypatch.setattr(fs._Replay, "add", add)
    # horizon 0.1 s: several time-limit ends within 600 steps
    train_fast_sac(_cfg(tmp_path, timesteps=600, scenario_overrides={"horizon": 0.1},
                        normalize_obs=False, fast={"stagger": False}), progress=False)
    n_tl = 0
    for (nobs, done, tl, final), (x2, term) in zip(seen, added):
        np.testing.assert_array_equal(term, (done & ~tl).astype(np.float32))
        np.testing.assert_array_equal(x2[~done], nobs[~done].astype(np.float32))
        if tl.any():
            np.testing.assert_array_equal(x2[tl], final[tl].astype(np.float32))
            assert not np.allclose(x2[tl], nobs[tl])  # not the next episode's first state
            n_tl += int(tl.sum())
    assert n_tl > 0


def test_bad_fast_sac_settings_are_refused_naming_them(tmp_path):
    with pytest.raises(ValueError, match="algo_kwargs.*use_sde"):
        _cfg(tmp_path, algo_kwargs={"use_sde": True})
    with pytest.raises(ValueError, match="algo_kwargs.ent_coef"):
        _cfg(tmp_path, algo_kwargs={"ent_coef": 0.0})
    with pytest.raises(ValueError, match="algo_kwargs.gradient_steps"):
        _cfg(tmp_path, algo_kwargs={"gradient_steps": 0})
    with pytest.raises(ValueError, match="algo_kwargs.batch_size"):
        _cfg(tmp_path, algo_kwargs={"batch_size": 0})
    with pytest.raises(ValueError, match="fast.caps_temporal"):
        _cfg(tmp_path, fast={"caps_temporal": 0.1})
    with pytest.raises(ValueError, match="fast.policy"):
        _cfg(tmp_path, fast={"policy": "graph"})
    with pytest.raises(ValueError, match="fast.reward_scale"):
        _cfg(tmp_path, fast={"reward_scale": -1})
    with pytest.raises(ValueError, match="method 'actor' and layout 'shared'"):
        _cfg(tmp_path, layout="centralized")
    for name, bad in (("frame_stack", 2), ("lr_schedule", "linear"), ("log_std_init", -1.0),
                      ("normalize_reward", True)):
        with pytest.raises(ValueError, match=name):
            _cfg(tmp_path, **{name: bad})
    with pytest.raises(ValueError, match="only used with framework 'fast'"):
        _cfg(tmp_path, framework="sb3", fast={"action_history": 1})
    with pytest.raises(ValueError, match="algo_kwargs.buffer_size"):
        train_fast_sac(_cfg(tmp_path, algo_kwargs={**SMALL, "buffer_size": 7}), progress=False)
    with pytest.raises(ValueError, match="test seeds"):
        train_fast_sac(_cfg(tmp_path, "seed", seed=100_000), progress=False)


def test_the_recipe_loads_and_keeps_ppo_on_the_ppo_trainer():
    from uav_attitude_env.agents.constants import framework_check_of, trainer_of

    cfg = recipe("sac-fast-paper2022", out="unused")
    assert (cfg.framework, cfg.algo, cfg.layout) == ("fast", "sac", "shared")
    assert trainer_of("fast", "sac").endswith("fast_sac:train_fast_sac")
    assert trainer_of("fast", "ppo").endswith("fast_ppo:train_fast")
    assert framework_check_of("fast", "ppo").endswith("fast_ppo:check_fast_config")


# ======================================================================================
# Learning (slow)
# ======================================================================================


def _mean_return(pol, scenario, seeds):
    from uav_attitude_env.rollout import rollout_batched

    return float(np.mean([t.rewards.sum() for t in rollout_batched(scenario, pol, seeds)]))


@pytest.mark.slow
def test_fast_sac_and_sb3_sac_reach_comparable_returns_on_ladder1(tmp_path):
    """The same SAC settings (network, rows per step, batch, buffer, learning rate, update
    ratio, entropy tuning, observation normalisation, budget, seed) with the compact SAC and
    with SB3's SAC on ``ladder-1``, the reward weights scaled by 100 for both (the recipe's
    ``reward_scale``, as scenario weights, which SB3 reads too): both beat the zero policy,
    and their returns (default reward, 10 training seeds) agree within 25 % of the zero
    policy's (one training seed each: the tolerance is run-to-run noise; docs/agents.md)."""
    from uav_attitude_env.policy import ZeroPolicy
    from uav_attitude_env.scenario import make_scenario

    pytest.importorskip("stable_baselines3")
    w = make_scenario("ladder-1").reward_weights
    scaled = {k: 100.0 * v for k, v in vars(w).items()}
    budget = 100_000
    kw = dict(algo="sac", layout="shared", scenario="ladder-1", timesteps=budget, n_envs=16,
              net_arch=[64, 64], normalize_obs=True, seed=0, select_every=0,
              scenario_overrides={"reward_weights": scaled},
              algo_kwargs={"learning_starts": 5_000, "buffer_size": 200_000,
                           "batch_size": 256, "learning_rate": 1e-3, "train_freq": 1,
                           "gradient_steps": 2, "tau": 0.005, "gamma": 0.99})
    runs = {"fast": TrainConfig(framework="fast", out=str(tmp_path / "fast"), **kw),
            "sb3": TrainConfig(framework="sb3", out=str(tmp_path / "sb3"),
                               checkpoint_freq=10 * budget, **kw)}
    for cfg in runs.values():
        train(cfg, progress=False)
    seeds = list(range(10))
    r = {name: _mean_return(load_policy(tmp_path / name), "ladder-1", seeds) for name in runs}
    r_zero = _mean_return(ZeroPolicy(), "ladder-1", seeds)
    print(f"returns on ladder-1: fast {r['fast']:.2f}, sb3 {r['sb3']:.2f}, zero {r_zero:.2f}")
    assert r["fast"] > r_zero and r["sb3"] > r_zero, (r, r_zero)
    assert math.isclose(r["fast"], r["sb3"], abs_tol=0.25 * abs(r_zero)), (r, r_zero)
