"""The communication stage: defaults, light cone, loss, hold-last, actuator lag, sensor
delay, switching, bad input and the API contracts with messages (docs/communication.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.communication import Communication
from uav_attitude_env.scenario import InitialStateSpec, make_scenario
from uav_attitude_env.suites import SUITE_V1

V1_HASH = "47786306024deae0d80dc620e9590ecae85960894b09cffb5f9c9f865b24a215"
N = 4


def _run(env: BatchedCoopAttitude, actions: np.ndarray, seed: int = 3):
    obs0, info = env.reset(seed=seed)
    obs, ages = [obs0], [info.get("link_age")]
    for a in actions:
        r = env.step(a)
        obs.append(r.obs)
        ages.append(r.link_age)
    return np.array(obs), ages


def test_v1_hash_and_defaults_unchanged():
    assert SUITE_V1.hash == V1_HASH
    d = make_scenario("paper2022").to_dict()
    assert not {"communication", "actuator", "sensor_delay"} & set(d)
    env = BatchedCoopAttitude("paper2022")
    assert env._link is None and env.single_action_space.shape == (3,)


@pytest.mark.parametrize("extra", [{}, {"sensor_noise": {"attitude_std": 0.01, "rate_std": 0.02}}])
def test_stage_with_perfect_links_reproduces_the_default_env_bit_for_bit(extra):
    """A communication stage with perfect links (M = 1, zero messages) observes exactly
    what the original fused step computes: compiled entries, rewards, state."""
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (60, 2, N, 3))
    ref = BatchedCoopAttitude("paper2022-tv", num_envs=2, **extra)
    com = BatchedCoopAttitude("paper2022-tv", num_envs=2, communication={"message_dim": 1},
                              **extra)
    o_ref, _ = ref.reset(seed=5)
    o_com, _ = com.reset(seed=5)
    assert np.array_equal(o_ref, o_com[..., :21])
    for a in acts:
        r1 = ref.step(a)
        r2 = com.step(np.concatenate([a, np.zeros((2, N, 1))], axis=-1))
        assert np.array_equal(r1.obs, r2.obs[..., :21])
        assert np.array_equal(r1.reward, r2.reward)
        assert np.array_equal(r1.attitude, r2.attitude)


def test_light_cone_of_torques_and_messages():
    """A change in follower j's torque or message at step k first reaches follower i's
    observation at step k + d_ij when a_ij > 0, and never where a_ij = 0."""
    scen = make_scenario("paper2022")
    A = scen.adjacency
    D = np.zeros((N, N + 1))
    D[:, 1:] = 0.01 * (1 + np.arange(N * N).reshape(N, N) % 4)  # 1–4 steps per link
    comm = {"delay": D.tolist(), "message_dim": 2}
    T, k0 = 30, 5
    base = np.random.default_rng(1).uniform(-0.3, 0.3, (T, 1, N, 5))
    for j in range(N):
        for col in (0, 4):  # a torque axis, a message entry
            pert = base.copy()
            pert[k0, 0, j, col] += 0.5
            env_a = BatchedCoopAttitude(scen, communication=comm)
            env_b = BatchedCoopAttitude(scen, communication=comm)
            oa, _ = _run(env_a, base)
            ob, _ = _run(env_b, pert)
            for i in range(N):
                if i == j:
                    continue
                changed = np.flatnonzero(np.any(oa[:, 0, i] != ob[:, 0, i], axis=-1))
                if A[i, j] > 0:
                    d = int(round(D[i, 1 + j] / scen.control_dt))
                    # obs index s is what step s returned; the action of step k0 is
                    # first seen in the observation step k0 + d returns
                    assert changed.size and changed[0] == k0 + 1 + d, (i, j, col, changed)
                else:
                    assert changed.size == 0, (i, j, col, changed)


def test_pinned_access_leader_reaches_only_pinned_followers():
    scen = make_scenario("paper2022", communication={"leader_access": "pinned"})
    moved = scen.replace(leader=dataclasses.replace(
        scen.leader, initial_attitude=np.array([0.0, 0.0, np.sin(0.2), np.cos(0.2)])))
    acts = np.zeros((20, 1, N, 3))
    oa, _ = _run(BatchedCoopAttitude(scen), acts)
    ob, _ = _run(BatchedCoopAttitude(moved), acts)
    for i in range(N):
        differs = bool(np.any(oa[:, 0, i] != ob[:, 0, i]))
        assert differs == (scen.pinning[i] > 0), i


def test_loss_rate_seeding_and_hold_last():
    """Fresh-packet rate within a binomial band; same seed same packets; a held packet is
    the last one received (its message is the step it was made at)."""
    p, T, B = 0.3, 400, 4
    comm = {"loss": p, "message_dim": 1, "message_bound": 1e4}
    # torque mode: the message action is sent as it is (no scaling by message_bound)
    env = BatchedCoopAttitude("paper2022", num_envs=B, communication=comm,
                              action_mode="torque")
    env.reset(seed=11)
    A = env.scenarios[0].adjacency
    fresh = total = 0
    held_ok = True
    ages = []
    for s in range(T):
        a = np.zeros((B, N, 4))
        a[..., 3] = s  # the message is the step index of the action
        r = env.step(a)
        k = s + 1
        ages.append(r.link_age.copy())
        links = np.concatenate([np.ones((B, N, 1), bool), np.broadcast_to(A > 0, (B, N, N))],
                               axis=-1)
        age = r.link_age[links]
        fresh += int(np.sum(age == 0))
        total += age.size
        # hold-last: slot message = (step the packet was sent) − 1
        for i in range(N):
            for slot, j in enumerate(np.flatnonzero(A[i] > 0)):
                base = 21 + 19 + slot * 10
                g = r.link_age[:, i, 1 + j]
                sent = k - g
                expect = np.where(sent >= 1, sent - 1, 0.0)
                held_ok &= bool(np.all(r.obs[:, i, base + 9] == expect))
                held_ok &= bool(np.all(r.obs[:, i, base + 2] == g))
    q = 1 - p
    assert abs(fresh / total - q) < 5 * np.sqrt(q * p / total)
    assert held_ok
    env2 = BatchedCoopAttitude("paper2022", num_envs=B, communication=comm,
                               action_mode="torque")
    env2.reset(seed=11)
    for s in range(50):
        a = np.zeros((B, N, 4))
        a[..., 3] = s
        assert np.array_equal(env2.step(a).link_age, ages[s])
    env3 = BatchedCoopAttitude("paper2022", num_envs=1, communication=comm,
                               action_mode="torque")
    env3.reset(seed=12)  # env 1 of the batch: seeded 11 + 1
    for s in range(50):
        a = np.zeros((1, N, 4))
        a[..., 3] = s
        assert np.array_equal(env3.step(a).link_age[0], ages[s][1])


def test_gilbert_elliott_bursts():
    p, L, T = 0.3, 5.0, 3000
    env = BatchedCoopAttitude("paper2022", horizon=40.0, communication={
        "loss": p, "loss_model": "gilbert-elliott", "burst_length": L})
    env.reset(seed=2)
    lost = []
    for _ in range(T):
        lost.append(env.step(np.zeros((1, N, 3))).link_age[0, :, 0] > 0)  # leader links
    x = np.array(lost)  # (T, N)
    assert abs(x.mean() - p) < 0.08
    runs = []
    for i in range(N):
        r = 0
        for v in x[:, i]:
            if v:
                r += 1
            elif r:
                runs.append(r)
                r = 0
    assert abs(np.mean(runs) - L) < 1.5


def test_actuator_lag_matches_the_closed_form():
    """From rest under a constant command about a principal axis (no disturbance):
    ω(t) = (u/J)(t − τ(1 − e^{−t/τ})), applied torque u(1 − e^{−t/τ})."""
    tau, u, Jx = 0.06, 2.0, 20.0
    J = np.diag([Jx, 25.0, 30.0])[None]
    scen = make_scenario("ladder-1", inertia=J, nominal_inertia=J, physics_substeps=4,
                         initial_state=InitialStateSpec(0.0, 0.0),
                         actuator={"time_constant": tau})
    env = BatchedCoopAttitude(scen, action_mode="torque")
    env.reset(seed=0, options={"attitude": np.array([[0, 0, 0, 1.0]]),
                               "angular_velocity": np.zeros((1, 3))})
    a = np.array([[[u, 0.0, 0.0]]])
    for k in range(1, 101):
        r = env.step(a)
        t = k * scen.control_dt
        w = u / Jx * (t - tau * (1 - np.exp(-t / tau)))
        assert r.angular_velocity[0, 0, 0] == pytest.approx(w, rel=1e-6)
        t0 = t - scen.control_dt
        assert r.torque[0, 0, 0] == pytest.approx(u * (1 - np.exp(-t0 / tau)), rel=1e-6,
                                                  abs=1e-12)


def test_sensor_delay_delays_the_own_state():
    d = 3
    env = BatchedCoopAttitude("paper2022", sensor_delay=d * 0.01)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    Ws = [env.state.W[0].copy()]
    own = []
    for _ in range(12):
        r = env.step(rng.uniform(-1, 1, (1, N, 3)))
        Ws.append(r.angular_velocity[0])
        own.append(r.obs[0, :, 25:28])
    for k in range(1, 13):
        assert np.allclose(own[k - 1], Ws[max(k - d, 0)], atol=1e-6)


def test_switching_schedule_changes_the_links_in_force():
    scen = make_scenario("paper2022")
    A2 = np.zeros((N, N))
    A2[1, 0] = A2[2, 0] = A2[3, 0] = 1.0  # a star from follower 0
    env = BatchedCoopAttitude(scen, communication={"schedule": [
        {"t_start": 0.05, "adjacency": A2.tolist(), "pinning": scen.pinning.tolist()}]})
    _, info = env.reset(seed=0)
    before = info["link_age"][0] >= 0
    for _ in range(5):
        r = env.step(np.zeros((1, N, 3)))
    after = r.link_age[0] >= 0
    assert np.array_equal(before[:, 1:], scen.adjacency > 0)
    assert np.array_equal(after[:, 1:], A2 > 0)
    assert np.all(r.obs[0, :, 20] == A2.sum(axis=1))  # in-degree in force


@pytest.mark.parametrize("comm, match", [
    ({"delay": 0.015}, "communication.delay: must be a whole number"),
    ({"delay": -0.01}, "communication.delay: must be >= 0"),
    ({"delay": float("nan")}, "communication.delay: must be finite"),
    ({"delay": np.zeros((4, 4)).tolist()}, r"communication.delay: expected a scalar or shape"),
    ({"delay": np.zeros((3, 4)).tolist()}, r"communication.delay: expected shape \(4, 5\)"),
    ({"loss": 1.5}, r"communication.loss: must lie in \[0, 1\]"),
    ({"loss": -0.1}, r"communication.loss: must lie in \[0, 1\]"),
    ({"message_dim": 10**9}, "communication.message_dim"),
    ({"message_dim": -1}, "communication.message_dim"),
    ({"message_dim": 2.5}, "communication.message_dim"),
    ({"leader_access": "all"}, "communication.leader_access"),
    ({"schedule": [[0.1, np.zeros((3, 3)).tolist(), [0, 0, 0]]]},
     r"communication.schedule\[0\].adjacency: expected shape \(4, 4\)"),
    ({"schedule": [[0.2, np.eye(4).tolist(), [1, 0, 0, 0]]]},
     r"communication.schedule\[0\].adjacency: the diagonal"),
    ({"schedule": [[0.2, np.zeros((4, 4)).tolist(), [1, 0, 0, 0]],
                   [0.1, np.zeros((4, 4)).tolist(), [1, 0, 0, 0]]]},
     r"communication.schedule\[1\].t_start: times must be strictly increasing"),
    ({"schedule": [[0.2, np.zeros((4, 4)).tolist(), [1, 0]]]},
     r"communication.schedule\[0\].pinning: expected shape"),
])
def test_bad_communication_input_names_the_field(comm, match):
    with pytest.raises(ValueError, match=match):
        make_scenario("paper2022", communication=comm)


def test_bad_actuator_and_sensor_delay():
    with pytest.raises(ValueError, match="actuator.time_constant"):
        make_scenario("paper2022", actuator={"time_constant": -1.0})
    with pytest.raises(ValueError, match="sensor_delay: must be a whole number"):
        make_scenario("paper2022", sensor_delay=0.005)
    with pytest.raises(ValueError, match="communication.loss: must be a number"):
        make_scenario("paper2022", communication={"loss": "x"})
    with pytest.raises(ValueError, match="communication.loss"):
        Communication(loss=[[0.1, 0.2, 0.3]])


def test_normalized_messages_are_fractions_of_the_bound():
    env = BatchedCoopAttitude("paper2022", communication={"message_dim": 1,
                                                          "message_bound": 5.0})
    assert env.single_action_space.high.tolist() == [1.0, 1.0, 1.0, 1.0]
    env.reset(seed=0)
    a = np.zeros((1, N, 4))
    a[0, 0, 3] = 0.5
    a[0, 1, 3] = 3.0  # clipped to the bound
    r = env.step(a)
    slot = 21 + 19  # follower 1's only in-neighbour is follower 0 (the paper ring)
    assert r.obs[0, 1, slot + 9] == np.float32(2.5)
    assert r.obs[0, 2, slot + 9] == np.float32(5.0)


def test_bad_actions_with_messages_name_the_agent():
    env = BatchedCoopAttitude("paper2022", communication={"message_dim": 2})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"follower_0.*expected shape \(5,\)"):
        env.step(np.zeros((1, N, 3)))
    a = np.zeros((1, N, 5))
    a[0, 2, 4] = np.nan
    with pytest.raises(ValueError, match="follower_2.*NaN"):
        env.step(a)


def test_scenario_round_trip_with_communication():
    s = make_scenario("paper2022", communication={"delay": 0.02, "loss": 0.1,
                                                  "leader_access": "pinned",
                                                  "message_dim": 3},
                      actuator={"time_constant": 0.05}, sensor_delay=0.01)
    back = type(s).from_dict(s.to_dict())
    assert back.communication == s.communication
    assert back.actuator == s.actuator and back.sensor_delay == s.sensor_delay


def test_gymnasium_sb3_and_torchrl_checks_with_messages():
    """The centralised Gymnasium form, SB3's checker and TorchRL's spec check accept the
    env with a communication stage and messages (the action is 3 + M per agent)."""
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import uav_attitude_env as U

    env = gym.make("uav_attitude_env/CoopAttitude-v0", scenario="realistic").unwrapped
    assert env.action_space.shape == (4 * 13,)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    from stable_baselines3.common.env_checker import check_env as sb3_check

    sb3_check(gym.make("uav_attitude_env/CoopAttitude-v0", scenario="pinned").unwrapped)
    pytest.importorskip("torchrl", reason="install the [marl] extra")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    tenv = PettingZooWrapper(U.parallel_env("realistic", max_cycles=30), use_mask=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env_specs(tenv)
        td = tenv.rollout(40, break_when_any_done=False)
    assert td["next", "follower", "info", "link_age"].shape[-1] == 5


def test_fntsmc_do_runs_every_form_of_limited_information():
    """The distributed expert holds the team within the success band under pinned access
    with delay and loss; the centralised laws are refused there."""
    from uav_attitude_env.metrics import episode_metrics
    from uav_attitude_env.registry import make_policy
    from uav_attitude_env.rollout import rollout_batched

    trajs = rollout_batched("pinned", make_policy("fntsmc-do"), [0, 1], horizon=12.0,
                            communication={"leader_access": "pinned", "message_dim": 10,
                                           "delay": 0.05, "loss": 0.2})
    assert all(episode_metrics(t)["success"] == 1.0 for t in trajs)
    for name in ("fntsmc", "fntsmc-j", "rfc-b"):
        with pytest.raises(ValueError, match="centralised"):
            rollout_batched("pinned", make_policy(name), [0], max_steps=2)
    with pytest.raises(ValueError, match="pinned"):
        rollout_batched("pinned", make_policy("fntsmc-d"), [0], max_steps=2)


def test_v2_graph_split_holds():
    """Held-out graph families cannot be built from training code; train families can; no
    v2 test graph equals a graph of a training family (same N, any of 50 graph seeds)."""
    from uav_attitude_env.graph import TRAIN_GRAPH_FAMILIES, family_graph
    from uav_attitude_env.suites import (
        SUITE_V2,
        V2_TEST_GRAPHS,
        TestSeedAccessError,
        training_context,
    )

    with training_context():
        for fam, n, gs in V2_TEST_GRAPHS:
            with pytest.raises(TestSeedAccessError, match="held out"):
                make_scenario("graph", family=fam, num_followers=n, graph_seed=gs)
        for fam in TRAIN_GRAPH_FAMILIES:
            make_scenario("graph", family=fam, num_followers=6)
    for fam, n, gs in V2_TEST_GRAPHS:
        A, _ = family_graph(fam, n, gs)
        for tf in TRAIN_GRAPH_FAMILIES:
            for seed in range(50):
                assert not np.array_equal(A, family_graph(tf, n, seed)[0]), (fam, tf, seed)
    graph_entries = [e for e in SUITE_V2.entries if e.scenario == "graph"]
    assert {e.overrides["family"] for e in graph_entries} <= {"cycle", "weighted-tree", "dense"}
    assert SUITE_V2.hash != SUITE_V1.hash and SUITE_V1.hash == V1_HASH


_FAST_VS_STAGED = [
    ("paper2022", {"communication": {"delay": 0.05, "loss": 0.1, "message_dim": 4}}),
    ("comm-loss", {}),
    ("switching", {}),
    ("motor-lag", {}),
    ("sensor-delay", {}),
]


@pytest.mark.parametrize("name,kw", _FAST_VS_STAGED)
def test_fused_link_step_matches_the_staged_stages(name, kw):
    """The fused compiled step (one call over blocks of envs, float32 observations written
    directly) against the staged path (``LinkStage.measure / transmit / observe`` called
    one by one, then ``outputs_rows``): env 0 of a batch stepped with ``mask=[True,
    False]`` takes the staged path; a single env with the same seed takes the fused one
    (both auto-reset at step 40)."""
    fused = BatchedCoopAttitude(name, 1, max_cycles=40, **kw)
    staged = BatchedCoopAttitude(name, 2, max_cycles=40, **kw)
    o1, i1 = fused.reset(seed=4)
    o2, i2 = staged.reset(seed=4)
    assert np.array_equal(o1[0], o2[0])
    rng = np.random.default_rng(2)
    A = fused.single_action_space.shape[0]
    mask = np.array([True, False])
    for k in range(60):
        a = rng.uniform(-1, 1, (1, N, A))
        r1 = fused.step(a)
        r2 = staged.step(np.concatenate([a, np.zeros_like(a)]), mask=mask)
        for f in ("obs", "reward", "attitude", "angular_velocity", "torque", "terms",
                  "lumped_disturbance", "link_age", "terminated", "truncated"):
            assert np.array_equal(getattr(r1, f)[0], getattr(r2, f)[0]), (k, f)


@pytest.mark.parametrize("kw", [{}, {"communication": {"delay": 0.03, "loss": 0.2,
                                                        "message_dim": 2}}])
def test_threads_give_the_same_bits(kw):
    """``threads=n`` splits the blocks of envs over n threads: every output is the same
    bit for bit as the serial step, through auto-resets (3 blocks of 64 envs and a
    partial one)."""
    B = 150
    envs = [BatchedCoopAttitude("paper2022-tv", B, max_cycles=12, threads=t, **kw)
            for t in (1, 2, 3)]
    obs = [e.reset(seed=9)[0] for e in envs]
    assert all(np.array_equal(obs[0], o) for o in obs[1:])
    rng = np.random.default_rng(0)
    A = envs[0].single_action_space.shape[0]
    for _ in range(30):
        a = rng.uniform(-1.5, 1.5, (B, N, A))
        rs = [e.step(a) for e in envs]
        for f in ("obs", "final_obs", "reward", "team_reward", "attitude", "terms",
                  "disturbance", "lumped_disturbance", "terminated", "truncated"):
            for r in rs[1:]:
                assert np.array_equal(getattr(rs[0], f), getattr(r, f)), f
        if kw:
            assert all(np.array_equal(rs[0].link_age, r.link_age) for r in rs[1:])


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", 10_000])
def test_bad_threads_names_the_field(bad):
    with pytest.raises(ValueError, match="threads"):
        BatchedCoopAttitude("paper2022", 2, threads=bad)


def test_packed_stage_views_are_the_stage_buffers():
    """The fused step's views of the packed stage (``link_buffers.stage_rows`` on
    ``LinkStage.fbuf, .ibuf``) are the same memory, shapes and constants as the named
    views the staged path uses, for a block of rows ``lo:hi``."""
    from uav_attitude_env.link_buffers import stage_rows

    env = BatchedCoopAttitude("realistic", 70, max_cycles=20,
                              communication={"delay": 0.03, "loss": 0.1, "message_dim": 2,
                                             "loss_model": "gilbert-elliott",
                                             "leader_access": "pinned"})
    env.reset(seed=1)
    link = env._link
    lo, hi = 3, 67
    (hist, ds, rings, held, buf, lk, key, graph, pinned, slot, active, first, Qm,
     Wm) = stage_rows(link.fbuf, link.ibuf, lo, hi)
    pairs = [(hist[0], link.hist[0]), (hist[1], link.hist[1]), (rings[0], link.rings[0]),
             (rings[1], link.rings[1]), (held[0], link.held[0]), (held[1], link.held[1]),
             (buf[0], link.S), (buf[1], link.GB), (key, link.key), (graph[0], link.graph[0]),
             (graph[1], link.graph[1]), (slot, link.slot_src), (Qm, link._QW[0]),
             (Wm, link._QW[1])]
    for got, want in pairs:
        # the rings are slot-major, (slots, B, ...): their env rows are axis 1
        rings = (*link.rings, *link.hist)
        w = want[:, lo:hi] if any(want is r for r in rings) else want[lo:hi]
        assert got.shape == w.shape and got.dtype == w.dtype
        assert got.ctypes.data == w.ctypes.data and got.strides == w.strides
    for got, want in zip(lk[:4], (link.D, link.P, link.PGB, link.PBG)):
        assert got.shape == want.shape and got.ctypes.data == want.ctypes.data
    assert (ds, pinned, lk[4]) == (link.ds, True, True) and ds == 1
    assert active.all() and not first.any() and len(active) == hi - lo
    assert np.array_equal(link.D, np.full((N, N + 1), 3))  # 30 ms at 10 ms steps


def test_term_rows_are_the_term_columns_of_features_rows():
    """``task.term_rows`` (the fused communication step's reward terms) gives the term columns
    of ``task.features_rows`` bit for bit, on random states and graphs."""
    from uav_attitude_env.task import DEFAULT_TASK, features_rows, term_rows

    def normalize(x):
        return x / np.linalg.norm(x, axis=-1, keepdims=True)

    rng = np.random.default_rng(3)
    B, K = 9, len(DEFAULT_TASK.step_terms)
    Q = normalize(rng.normal(size=(B, N, 4)))
    W, Qd = rng.normal(size=(B, N, 3)), normalize(rng.normal(size=(B, 4)))
    wd, wdd = rng.normal(size=(B, 3)), rng.normal(size=(B, 3))
    A = rng.uniform(size=(B, N, N)) * (rng.uniform(size=(B, N, N)) < 0.5)
    b = rng.uniform(size=(B, N))
    want = np.full((B, N, K), 7.0)
    features_rows(Q, W, Qd, wd, wdd, A, b, np.zeros((B, N, DEFAULT_TASK.obs_dim)), want)
    got = np.full((B, N, K), 7.0)
    term_rows(Q, W, Qd, wd, A, got)
    assert np.array_equal(got, want)
    eff = [t.name for t in DEFAULT_TASK.step_terms].index("effort")
    assert np.all(got[..., eff] == 7.0)  # effort is written later, by outputs_rows
    assert not np.any(np.delete(got, eff, axis=-1) == 7.0)


def test_output_hash_tool_is_deterministic_and_sees_a_changed_bit():
    """``tools/output_hash.py``: the same configuration hashes the same on 1 and 2 threads
    and in a second run, and a different loss probability changes the hash."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "output_hash.py"
    spec = importlib.util.spec_from_file_location("tools_output_hash", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert len(tool.configurations()) == 20
    comm = {"communication": {"delay": 0.02, "loss": 0.3, "message_dim": 2}}
    h1 = tool.run_hash("paper2022", comm, 3, 1, steps=60)
    assert h1 == tool.run_hash("paper2022", comm, 3, 1, steps=60)
    assert h1 == tool.run_hash("paper2022", comm, 3, 2, steps=60)
    other = {"communication": {"delay": 0.02, "loss": 0.31, "message_dim": 2}}
    assert h1 != tool.run_hash("paper2022", other, 3, 1, steps=60)
