"""The graph-aware shared policy (agents/graph_policy.py) and the fast trainer's mix of
scenarios (agents/fast_ppo.py, ``fast.policy = "graph"``, ``fast.mix``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from uav_attitude_env.agents.config import TrainConfig  # noqa: E402
from uav_attitude_env.agents.fast_ppo import train_fast  # noqa: E402
from uav_attitude_env.agents.saved import AgentFileError  # noqa: E402
from uav_attitude_env.agents.saved.loading import load_policy  # noqa: E402

from uav_attitude_env.batched import BatchedCoopAttitude  # noqa: E402
from uav_attitude_env.scenario import make_scenario  # noqa: E402


def _cfg(tmp_path, name="g", scenario="pinned", mix=(), **kw):
    base = dict(algo="ppo", layout="shared", framework="fast", scenario=scenario,
                scenario_overrides={"horizon": 0.5}, timesteps=3000, n_envs=4,
                net_arch=[16, 16], normalize_obs=True, out=str(tmp_path / name),
                algo_kwargs={"n_steps": 25, "batch_size": 100, "n_epochs": 2},
                fast={"policy": "graph", "link_width": 8, "mix": list(mix)})
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def pinned_agent(tmp_path_factory):
    """A graph agent trained a few thousand steps on 'pinned' (message_dim 10)."""
    tmp = tmp_path_factory.mktemp("graph")
    train_fast(_cfg(tmp), progress=False)
    return tmp / "g"


def _reference(out, x, M):
    """The graph actor's action rebuilt by hand from policy.pt (docs in the module):
    neighbour sums over the in-degree, indicator flags, normalised groups, the link MLP
    (tanh after every layer) averaged with weights mask·a_ij, the head MLP, clip."""
    t = {k: v.double().numpy() for k, v in torch.load(out / "policy.pt", weights_only=True).items()}
    meta = json.loads((out / "agent.json").read_text())

    def norm(g, v):
        return np.clip((v - t[f"norm.{g}.mean"]) / np.sqrt(t[f"norm.{g}.var"] + 1e-8), -10, 10)

    def mlp(name, h, last_act):
        n = len(meta["actor"][name]) - 1
        for j in range(n):
            h = h @ t[f"{name}.{2 * j}.weight"].T + t[f"{name}.{2 * j}.bias"]
            if j < n - 1 or last_act:
                h = np.tanh(h)
        return h

    x = np.asarray(x, np.float64)
    R, D = x.shape
    deg = x[:, 20:21]
    mean_nb = np.where(deg > 0, x[:, 13:19] / np.where(deg > 0, deg, 1), 0.0)
    core = np.concatenate([x[:, :13], mean_nb, x[:, 19:20] > 0, deg > 0], 1)
    H = meta["actor"]["link"][-1]
    if D == 21:
        ol, present, pooled, anyl = np.zeros((R, 19)), np.zeros((R, 1)), np.zeros((R, H)), np.zeros((R, 1))
    else:
        ol, present = norm("ol", x[:, 21:40]), np.ones((R, 1))
        K = (D - 40) // (9 + M)
        s = x[:, 40:].reshape(R, K, 9 + M)
        h = mlp("link", norm("link", np.concatenate([s[..., 3:9], s[..., 2:3], s[..., 9:]], -1)), True)
        w = s[..., 0] * s[..., 1]
        ws = w.sum(1, keepdims=True)
        pooled = (h * w[..., None]).sum(1) / np.where(ws > 0, ws, 1)
        anyl = (ws > 0).astype(float)
    z = np.concatenate([norm("core", core), ol * present, present, pooled, anyl], 1)
    return np.clip(mlp("head", z, False), -1, 1)


@pytest.mark.parametrize("scenario,n", [("pinned", 4), ("switching", 5), ("pinned", 9),
                                        ("paper2022", 6), ("ladder-1", 1)])
def test_graph_agent_round_trips_to_the_hand_built_network(pinned_agent, scenario, n):
    """Loaded through load_policy, the agent gives the hand-built network's torques and
    messages on any N and in-degree, with the communication block and without it."""
    pol = load_policy(pinned_agent)
    env = BatchedCoopAttitude(make_scenario(scenario, num_followers=n, horizon=0.5), 2)
    obs, _ = env.reset(seed=5)
    pol.reset_batch(env.nominal_models(), [5, 6])
    for _ in range(3):
        got = pol.act_batch(obs)
        B, N, D = obs.shape
        M = env.family.communication.message_dim
        ref = _reference(pinned_agent, obs.reshape(B * N, D), 10).reshape(B, N, 13)
        lim = env.torque_limits[:, None, :]
        np.testing.assert_allclose(got[..., :3] / lim, ref[..., :3], atol=1e-5)
        if M:
            np.testing.assert_allclose(got[..., 3:], ref[..., 3:], atol=1e-5)
        else:
            assert got.shape == (B, N, 3)
        obs = env.step(got[..., :3] / lim if not M else
                       np.concatenate([got[..., :3] / lim, got[..., 3:]], -1)).obs


def test_pooling_ignores_slot_order_and_the_scale_of_the_weights(pinned_agent):
    """A GNN's mean aggregation: permuting the link slots, or scaling every weight a_ij
    (with the neighbour sums and the in-degree, which scale with it), leaves the action
    unchanged; a different neighbour state changes it."""
    pol = load_policy(pinned_agent)
    env = BatchedCoopAttitude(make_scenario("switching", num_followers=5, horizon=0.5), 1)
    obs, _ = env.reset(seed=1)
    pol.reset_batch(env.nominal_models())
    for _ in range(5):
        obs = env.step(np.random.default_rng(0).uniform(-1, 1, (1, 5, 13))).obs
    x = obs.astype(np.float64)
    D, per = x.shape[-1], 19
    K = (D - 40) // per
    assert K >= 2
    slots = x[..., 40:].reshape(1, 5, K, per)
    a0 = pol.act_batch(x)
    perm = np.concatenate([x[..., :40], slots[:, :, ::-1].reshape(1, 5, -1)], -1)
    np.testing.assert_allclose(pol.act_batch(perm), a0, atol=1e-5)
    scaled = slots.copy()
    scaled[..., 1] *= 3.0
    xs = np.concatenate([x[..., :40], scaled.reshape(1, 5, -1)], -1)
    xs[..., 13:19] *= 3.0
    xs[..., 20] *= 3.0
    np.testing.assert_allclose(pol.act_batch(xs), a0, atol=1e-4)
    moved = slots.copy()
    moved[..., 3:9] += 0.3 * (moved[..., 0:1] > 0)
    xm = np.concatenate([x[..., :40], moved.reshape(1, 5, -1)], -1)
    assert not np.allclose(pol.act_batch(xm), a0, atol=1e-4)


def test_mix_trains_on_several_graphs_and_sizes(tmp_path):
    """``fast.mix``: one batched env per entry, rows stacked; the agent is scored on
    another graph and N."""
    cfg = _cfg(tmp_path, scenario="graph", mix=[{"family": "chain", "num_followers": 3},
                                                {"family": "star", "num_followers": 5}],
               select_every=2000, select_seeds=2)
    run = train_fast(cfg, progress=False)
    rows = 4 * (3 + 5)
    assert run.num_timesteps == -(-3000 // (25 * rows)) * 25 * rows
    assert (tmp_path / "g" / "best" / "agent.json").exists()
    meta = json.loads((tmp_path / "g" / "agent.json").read_text())
    assert meta["actor"]["kind"] == "graph" and meta["action_dim"] == 3
    from uav_attitude_env.rollout import rollout_batched

    tr = rollout_batched(make_scenario("graph", family="random", num_followers=7),
                         load_policy(tmp_path / "g"), [0], max_steps=10)
    assert tr[0].torque.shape == (10, 7, 3) and np.isfinite(tr[0].torque).all()


def test_a_no_message_agent_reads_message_scenarios_and_sends_zeros(tmp_path):
    """Trained with message_dim 0, the agent acts on a message_dim-10 scenario: it reads
    the slots without their message part (the same action as on the message-free
    observation) and sends zero messages."""
    train_fast(_cfg(tmp_path, scenario_overrides={"horizon": 0.5, "communication":
                                                  {"message_dim": 0}}), progress=False)
    pol = load_policy(tmp_path / "g")
    assert pol.A == 3
    env10 = BatchedCoopAttitude(make_scenario("pinned", horizon=0.5), 1)
    env0 = BatchedCoopAttitude(make_scenario("pinned", horizon=0.5,
                                             communication={"message_dim": 0}), 1)
    o10, _ = env10.reset(seed=2)
    o0, _ = env0.reset(seed=2)
    pol.reset_batch(env10.nominal_models())
    a10 = pol.act_batch(o10)
    assert a10.shape == (1, 4, 13) and np.all(a10[..., 3:] == 0)
    pol.reset_batch(env0.nominal_models())
    np.testing.assert_allclose(pol.act_batch(o0), a10[..., :3], atol=1e-6)


def test_bad_graph_settings_and_tampered_graph_agents_are_refused(tmp_path, pinned_agent):
    with pytest.raises(ValueError, match="fast.policy"):
        _cfg(tmp_path, fast={"policy": "gnn"})
    with pytest.raises(ValueError, match="fast.policy"):
        _cfg(tmp_path, fast={"policy": "graph", "action_history": 1})
    with pytest.raises(ValueError, match="fast.mix"):
        _cfg(tmp_path, fast={"mix": {"family": "star"}})
    with pytest.raises(ValueError, match="fast.mix"):  # 21 and 59 observation entries
        train_fast(_cfg(tmp_path, "m", scenario="paper2022",
                        mix=[{}, {"communication": {"leader_access": "pinned"}}]), progress=False)
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(pinned_agent, bad)
    meta = json.loads((bad / "agent.json").read_text())
    for field, actor in (("actor.link", {**meta["actor"], "link": [5, 8, 8]}),
                         ("actor.head", {**meta["actor"], "head": [3, 16, 13]}),
                         ("actor.message_dim", {**meta["actor"], "message_dim": -1}),
                         ("actor.kind", {**meta["actor"], "kind": "transformer"})):
        (bad / "agent.json").write_text(json.dumps({**meta, "actor": actor}))
        with pytest.raises(AgentFileError, match=field):
            load_policy(bad)
    (bad / "agent.json").write_text(json.dumps({**meta, "action_dim": 3}))
    with pytest.raises(AgentFileError, match="action_dim"):
        load_policy(bad)
    (bad / "agent.json").write_text(json.dumps(meta))
    t = torch.load(bad / "policy.pt", weights_only=True)
    t["head.0.weight"][0, 0] = float("nan")
    torch.save(t, bad / "policy.pt")
    with pytest.raises(AgentFileError, match="NaN"):
        load_policy(bad)
