"""Batched envs (uav_attitude_env.batched, .vector_env, agents.sb3.shared_vec_env) against references.

The reference for every number is the single env: B ``CoopAttitudeParallelEnv`` objects
seeded ``seed + b`` (and, for the Gymnasium form, ``gymnasium.vector.SyncVectorEnv`` over
``CoopAttitudeEnv`` in the same autoreset mode).
"""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest

from uav_attitude_env import simulator as sim
from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.gym_env import CoopAttitudeEnv
from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import rollout_batched, run_episode
from uav_attitude_env.scenario import SensorNoise, make_scenario
from uav_attitude_env.vector_env import CoopAttitudeVectorEnv


def _noisy_randomized(**kw):
    s = make_scenario("randomized", sensor_noise=SensorNoise(0.01, 0.02), **kw)
    return s.replace(disturbance=dataclasses.replace(s.disturbance, noise_std=0.3))


# scenario, overrides, action amplitude (large amplitudes with a low max_rate diverge)
CASES = {
    "paper2022": ("paper2022", {"horizon": 0.08}, 1.5),
    "paper2022-tv-torque": ("paper2022-tv", {"horizon": 0.06, "action_mode": "torque"}, 150.0),
    "randomized-diverging": ("randomized", {"horizon": 0.15, "max_rate": 0.6}, 3.0),
    "randomized-noisy": (_noisy_randomized(horizon=0.07), {}, 1.0),
    "quadrotor": ("quadrotor", {"horizon": 0.012}, 1.2),
}


def _stack(d, agents, key=None):
    return np.stack([np.asarray(d[a] if key is None else d[a][key]) for a in agents])


@pytest.mark.parametrize("case", list(CASES))
def test_batch_matches_single_envs_bit_for_bit(case):
    scen, ov, amp = CASES[case]
    B, seed, steps = 4, 10, 24
    core = BatchedCoopAttitude(scen, B, **ov)
    envs = [CoopAttitudeParallelEnv(scen, **ov) for _ in range(B)]
    ags = core.possible_agents
    obs, info = core.reset(seed=seed)
    for b, e in enumerate(envs):
        o, inf = e.reset(seed=seed + b)
        np.testing.assert_array_equal(obs[b], _stack(o, ags))
        np.testing.assert_array_equal(info["attitude"][b], _stack(inf, ags, "attitude"))
        assert info["attitude_error_deg"][b].tolist() == [inf[a]["attitude_error_deg"]
                                                          for a in ags]
    rng = np.random.default_rng(0)
    ends = 0
    for t in range(steps):
        act = rng.uniform(-amp, amp, (B, core.num_followers, 3)).astype(np.float32)
        r = core.step(act)
        for b, e in enumerate(envs):
            o, rew, te, tr, inf = e.step({a: act[b, i] for i, a in enumerate(ags)})
            where = f"step {t}, env {b}"
            np.testing.assert_array_equal(r.final_obs[b], _stack(o, ags), err_msg=where)
            np.testing.assert_array_equal(r.reward[b], [rew[a] for a in ags], err_msg=where)
            assert r.team_reward[b] == sum(rew.values()), where
            assert (r.terminated[b], r.truncated[b]) == (te[ags[0]], tr[ags[0]]), where
            for key, val in (("attitude", r.attitude), ("angular_velocity", r.angular_velocity),
                             ("torque", r.torque), ("disturbance", r.disturbance),
                             ("lumped_disturbance", r.lumped_disturbance),
                             ("saturated", r.saturated),
                             ("attitude_error_deg", r.attitude_error_deg)):
                np.testing.assert_array_equal(val[b], _stack(inf, ags, key), err_msg=key)
            for k, v in r.term_info().items():
                assert v[b].tolist() == [inf[a][k] for a in ags], k
            assert r.t[b] == inf[ags[0]]["t"]
            if te[ags[0]] or tr[ags[0]]:
                ends += 1
                o, _ = e.reset()  # no seed: the env's generator continues, as in the batch
                np.testing.assert_array_equal(r.obs[b], _stack(o, ags), err_msg=where)
            else:
                np.testing.assert_array_equal(r.obs[b], r.final_obs[b])
    assert ends >= B  # every env went through at least one auto-reset


def test_randomized_draws_per_env_and_repacks_on_reset():
    core = BatchedCoopAttitude("randomized", 3, horizon=0.02)
    core.reset(seed=4)
    J = [s.inertia for s in core.scenarios]
    assert not np.allclose(J[0], J[1]) and not np.allclose(J[1], J[2])
    before = [s for s in core.scenarios]
    core.step(np.zeros((3, 4, 3)))
    core.step(np.zeros((3, 4, 3)))  # horizon reached: every env auto-resets
    assert all(a is not b for a, b in zip(before, core.scenarios))
    p = core.params
    for b, s in enumerate(core.scenarios):
        one = sim.episode_params([s])
        rows = slice(4 * b, 4 * b + 4)
        for name in ("J", "Jinv", "Js", "amp", "freq", "phase", "bias"):
            np.testing.assert_array_equal(getattr(p, name)[rows], getattr(one, name), name)
        np.testing.assert_array_equal(p.A[b], s.adjacency)
        np.testing.assert_array_equal(p.b[b], s.pinning)
    np.testing.assert_array_equal(core.state.t, 0.0)
    np.testing.assert_array_equal(core.episode_index, 2)


def test_autoreset_same_step_semantics():
    core = BatchedCoopAttitude("paper2022", 2, horizon=0.03)
    obs0, _ = core.reset(seed=0)
    assert core.family.num_steps == 3
    z = np.zeros((2, 4, 3))
    for k in range(1, 4):
        r = core.step(z)
        if k < 3:
            assert not r.done.any()
            np.testing.assert_array_equal(r.obs, r.final_obs)
    assert r.truncated.all() and not r.terminated.any()
    np.testing.assert_allclose(r.t, 0.03)  # final infos are those of the finished step
    assert not np.array_equal(r.obs, r.final_obs)  # obs already starts the next episode
    np.testing.assert_array_equal(core.state.t, 0.0)
    np.testing.assert_array_equal(core.state.k, 0)
    # the new episode is the second episode of each env's generator
    e = CoopAttitudeParallelEnv("paper2022", horizon=0.03)
    e.reset(seed=1)
    o2, _ = e.reset()
    np.testing.assert_array_equal(r.obs[1], _stack(o2, core.possible_agents))

    manual = BatchedCoopAttitude("paper2022", 2, autoreset=False, horizon=0.03)
    manual.reset(seed=0)
    for _ in range(3):
        r2 = manual.step(z)
    np.testing.assert_array_equal(r2.obs, r2.final_obs)  # nothing reset
    with pytest.raises(RuntimeError, match="env 0"):
        manual.step(z)
    o, _ = manual.reset(mask=np.array([True, True]))
    np.testing.assert_array_equal(o, r.obs)


def test_reset_mask_and_options():
    core = BatchedCoopAttitude("paper2022", 3)
    obs, _ = core.reset(seed=7)
    z = np.zeros((3, 4, 3))
    core.step(z)
    Q = np.tile([0.0, 0.0, 0.0, 1.0], (3, 4, 1))
    o, info = core.reset(mask=np.array([False, True, False]), options={"attitude": Q})
    np.testing.assert_array_equal(core.state.t, [0.01, 0.0, 0.01])
    np.testing.assert_array_equal(info["attitude"][1], Q[1])
    np.testing.assert_array_equal(o[1, :, :4], np.tile([0, 0, 0, 1], (4, 1)))
    with pytest.raises(ValueError, match="env 0, agent 'follower_2'"):
        Qbad = Q.copy()
        Qbad[0, 2] = [0.0, 0.0, 0.0, 2.0]
        core.reset(options={"attitude": Qbad})


def test_per_env_seeding():
    z = np.zeros((4, 4, 3))

    def run(seed):
        c = BatchedCoopAttitude("randomized", 4, horizon=0.02)
        o, _ = c.reset(seed=seed)
        out = [o]
        for _ in range(3):
            out.append(c.step(z).obs)
        return np.stack(out), [s.adjacency for s in c.scenarios]

    a, ga = run(3)
    b, gb = run(3)
    np.testing.assert_array_equal(a, b)
    assert all(np.array_equal(x, y) for x, y in zip(ga, gb))
    c, _ = run([3, 4, 5, 6])  # an int seed s means [s, s+1, ...]
    np.testing.assert_array_equal(a, c)
    d, _ = run([3, 4, 5, 99])
    np.testing.assert_array_equal(a[:, :3], d[:, :3])
    assert not np.array_equal(a[:, 3], d[:, 3])
    e, _ = run(4)
    for k in range(4):  # every env differs from every env of the other batch but env k+1
        assert not np.array_equal(a[0, k], e[0, k])
    np.testing.assert_array_equal(a[:, 1:], e[:, :3])
    with pytest.raises(ValueError, match="3 seeds for 4"):
        BatchedCoopAttitude("paper2022", 4).reset(seed=[1, 2, 3])


def test_bad_actions_name_env_and_agent():
    core = BatchedCoopAttitude("paper2022", 3)
    core.reset(seed=0)
    a = np.zeros((3, 4, 3))
    a[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"env 2, agent 'follower_1'.*NaN"):
        core.step(a)
    a[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match=r"env 2, agent 'follower_1'"):
        core.step(a)
    with pytest.raises(ValueError, match=r"env 0, agent 'follower_0': expected shape \(3,\)"):
        core.step(np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match=r"env 0, agent 'follower_3': missing"):
        core.step(np.zeros((3, 3, 3)))
    with pytest.raises(ValueError, match=r"env 2: missing"):
        core.step(np.zeros((2, 4, 3)))
    rows = [np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3))]
    rows[1] = [[0, 0, 0]] * 2 + [[0, 0]] + [[0, 0, 0]]
    with pytest.raises(ValueError, match=r"env 1, agent 'follower_2': expected shape \(3,\)"):
        core.step(rows)
    dicts = [{f"follower_{i}": np.zeros(3) for i in range(4)} for _ in range(3)]
    del dicts[2]["follower_3"]
    with pytest.raises(ValueError, match=r"env 2, agent 'follower_3': missing"):
        core.step(dicts)
    dicts[2]["follower_3"] = [0.0, np.nan, 0.0]
    with pytest.raises(ValueError, match=r"env 2, agent 'follower_3'.*NaN"):
        core.step(dicts)
    dicts[2]["follower_3"] = np.zeros(3)
    core.step(dicts)  # per-env dicts are accepted
    venv = CoopAttitudeVectorEnv("paper2022", 2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"env 0, agent 'follower_3'"):
        venv.step(np.zeros((2, 11)))
    bad = np.zeros((2, 12))
    bad[1, 7] = np.nan
    with pytest.raises(ValueError, match=r"env 1, agent 'follower_2'.*NaN"):
        venv.step(bad)


def _assert_same_tree(x, y, path="infos"):
    if isinstance(x, dict):
        assert isinstance(y, dict) and set(x) == set(y), (path, sorted(x), sorted(y))
        for k in x:
            _assert_same_tree(x[k], y[k], f"{path}[{k!r}]")
    elif isinstance(x, np.ndarray) and x.dtype == object:
        assert y.dtype == object and x.shape == y.shape, path
        for a, b in zip(x, y):
            if a is None:
                assert b is None, path
            else:
                np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype, (path, x.dtype, y.dtype)
        np.testing.assert_array_equal(x, y, err_msg=path)


@pytest.mark.parametrize("mode", [gymnasium.vector.AutoresetMode.NEXT_STEP,
                                  gymnasium.vector.AutoresetMode.SAME_STEP])
def test_vector_env_matches_sync_vector_env(mode):
    B, ov = 3, {"horizon": 0.05, "max_rate": 0.5}
    ref = gymnasium.vector.SyncVectorEnv(
        [lambda: CoopAttitudeEnv("randomized", **ov) for _ in range(B)], autoreset_mode=mode)
    venv = CoopAttitudeVectorEnv("randomized", B, autoreset_mode=mode, **ov)
    single = CoopAttitudeEnv("randomized", **ov)
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space == ref.observation_space
    assert venv.action_space == ref.action_space
    assert venv.metadata["autoreset_mode"] == mode
    o1, i1 = ref.reset(seed=5)
    o2, i2 = venv.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    _assert_same_tree(i1, i2)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(12):
        a = rng.uniform(-2.5, 2.5, (B, 12)).astype(np.float32)
        r1, r2 = ref.step(a), venv.step(a)
        for x, y, name in zip(r1[:4], r2[:4], ("obs", "reward", "terminated", "truncated")):
            np.testing.assert_array_equal(x, y, err_msg=name)
            assert np.asarray(x).dtype == np.asarray(y).dtype, name
        _assert_same_tree(r1[4], r2[4])
        ends += int(np.sum(r1[2] | r1[3]))
    assert ends >= B
    assert venv.observation_space.contains(r2[0])


def test_sb3_vec_env_truncation_and_seeding():
    pytest.importorskip("stable_baselines3")
    from uav_attitude_env.agents.sb3.shared_vec_env import SharedPolicyVecEnv

    v = SharedPolicyVecEnv("paper2022", num_envs=2, horizon=0.03)
    assert v.num_envs == 8
    assert v.seed(5) == [5, 5, 5, 5, 6, 6, 6, 6]
    obs = v.reset()
    ref = BatchedCoopAttitude("paper2022", 2, horizon=0.03)
    o_ref, _ = ref.reset(seed=5)
    np.testing.assert_array_equal(obs, o_ref.reshape(8, 21))
    z = np.zeros((8, 3))
    for _ in range(3):
        obs, rew, dones, infos = v.step(z)
        r = ref.step(z.reshape(2, 4, 3))
        assert rew.shape == (8,) and dones.shape == (8,)
        np.testing.assert_array_equal(rew, r.reward.reshape(-1).astype(np.float32))
        np.testing.assert_array_equal(obs, r.obs.reshape(8, 21))
    assert dones.all()
    o_next = v.reset()  # seeds applied to one reset only: the generators continue
    assert not np.array_equal(o_next, o_ref.reshape(8, 21))
    for s in range(8):
        assert infos[s]["TimeLimit.truncated"] is True
        np.testing.assert_array_equal(infos[s]["terminal_observation"],
                                      r.final_obs[s // 4, s % 4])
    # a divergence is a termination, not a truncation
    d = SharedPolicyVecEnv("paper2022", num_envs=1, max_rate=0.05)
    d.seed(0)
    d.reset()
    for _ in range(100):
        _, _, dones, infos = d.step(np.ones((4, 3)))
        if dones.any():
            break
    assert dones.all() and infos[0]["TimeLimit.truncated"] is False
    assert "terminal_observation" in infos[3]
    with pytest.raises(ValueError, match=r"env 1, agent 'follower_2'"):
        bad = np.zeros((8, 3))
        bad[6, 1] = np.nan
        v.step(bad)


def test_sb3_ppo_learns_a_few_steps():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from uav_attitude_env.agents.sb3.shared_vec_env import SharedPolicyVecEnv

    venv = VecMonitor(SharedPolicyVecEnv("randomized", num_envs=2, horizon=0.2))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256


class _PD(Policy):
    """Deterministic quaternion PD on the observation (test-only batch reference)."""

    def act(self, observations):
        out = {}
        for a, o in observations.items():
            o = np.asarray(o, dtype=np.float64)
            out[a] = -40.0 * o[:3] * np.sign(o[3] + 1e-12) - 30.0 * o[4:7]
        return out


class _PDBatch(Policy):
    def reset_batch(self, nominals, seeds=None):
        pass

    def act_batch(self, obs):
        o = obs.astype(np.float64)
        return -40.0 * o[..., :3] * np.sign(o[..., 3:4] + 1e-12) - 30.0 * o[..., 4:7]


@pytest.mark.parametrize("policy", ["batch", "per-env"])
def test_rollout_batched_matches_run_episode(policy):
    """A vectorised policy and a single-env policy (one copy per env, the protocol's
    default) give the same episodes as B = 1 rollouts, and the max_rate=0.6 case ends
    episodes at different steps."""
    seeds = [0, 1, 2]
    ov = {"horizon": 0.3}
    pol = _PDBatch() if policy == "batch" else _PD()
    res = rollout_batched("randomized", pol, seeds, record=("attitude_error_deg", "torque",
                                                            "rewards"), **ov)
    for b, s in enumerate(seeds):
        tr = run_episode("randomized", _PD(), seed=s, **ov)
        assert res[b].num_steps == tr.num_steps and res[b].truncated == tr.truncated
        for k in ("attitude_error_deg", "torque", "rewards"):
            np.testing.assert_array_equal(getattr(res[b], k), getattr(tr, k), err_msg=k)
        assert res[b].observations is None  # not recorded


def test_rollout_batched_with_expert_matches_run_episode():
    seeds = [3, 4]
    res = rollout_batched("paper2022", make_policy("fntsmc"), seeds, max_steps=40)
    for b, s in enumerate(seeds):
        tr = run_episode("paper2022", make_policy("fntsmc"), seed=s, max_steps=40)
        for k in ("rewards", "attitude_error_deg", "observations", "torque"):
            np.testing.assert_array_equal(getattr(res[b], k), getattr(tr, k), err_msg=k)
        for k, v in tr.internals.items():
            np.testing.assert_array_equal(res[b].internals[k], v, err_msg=k)


def test_rollout_ends_each_episode_at_its_own_step():
    """Envs that diverge at different steps stop recording there (the others go on)."""
    ov = {"horizon": 0.3, "max_rate": 0.3}
    seeds = [0, 1, 2, 3]
    pol = _PDBatch()
    res = rollout_batched("randomized", pol, seeds, **ov)
    lengths = [tr.num_steps for tr in res]
    for tr, s in zip(res, seeds):
        ref = run_episode("randomized", _PDBatch(), seed=s, **ov)
        assert tr.num_steps == ref.num_steps and tr.terminated == ref.terminated
        np.testing.assert_array_equal(tr.attitude, ref.attitude)
    assert len(set(lengths)) > 1 or all(tr.truncated for tr in res)


def test_benchmark_numpy_reference_is_the_same_physics():
    from uav_attitude_env import dynamics as dyn
    from uav_attitude_env.benchmark import numpy_rk4_step

    rng = np.random.default_rng(3)
    M, K = 7, 3
    Q = rng.normal(size=(M, 4))
    Q /= np.linalg.norm(Q, axis=1, keepdims=True)
    W, U = rng.normal(size=(M, 3)), 10 * rng.normal(size=(M, 3))
    A = rng.normal(size=(M, 3, 3))
    J = A @ A.transpose(0, 2, 1) + 20 * np.eye(3)
    Ji = np.linalg.inv(J)
    t = rng.uniform(0, 30, M)
    amp, freq, ph = rng.normal(size=(M, 3, K)), rng.uniform(0, 1, (M, 3, K)), rng.normal(size=(M, 3, K))
    bias = rng.normal(size=(M, 3))
    Qn, Wn = numpy_rk4_step(Q, W, U, J, Ji, t, 0.005, 2, amp, freq, ph, bias)
    Qc, Wc = Q.copy(), W.copy()
    dyn.follower_rk4_rows(Qc, Wc, U, J, Ji, t, 0.005, 2, amp, freq, ph, bias)
    np.testing.assert_allclose(Qn, Qc, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Wn, Wc, rtol=0, atol=1e-12)


def test_benchmark_command_runs(capsys):
    from uav_attitude_env.cli import main

    assert main(["benchmark", "--batched", "--sizes", "2", "--seconds", "0.01",
                 "--repeats", "1"]) == 0
    assert "agent-steps/s" in capsys.readouterr().out
    assert main(["benchmark", "--seconds", "0.01", "--repeats", "1"]) == 0
    assert "µs/step" in capsys.readouterr().out


def test_benchmark_alternates_runs_and_pairs_their_ratio():
    """``time_alternating`` runs the callables round by round (after one warm-up and one
    sizing call each), and the paired ratio of a call that sleeps twice as long is about 2."""
    import time

    from uav_attitude_env.benchmark import time_alternating

    calls: list[str] = []

    def sleeper(tag, s):
        def f():
            calls.append(tag)
            time.sleep(s)
        return f

    timing, ratio = time_alternating({"a": sleeper("a", 0.002), "b": sleeper("b", 0.004)},
                                     seconds=0.01, repeats=4)
    rounds = [c for i, c in enumerate(calls) if i == 0 or calls[i - 1] != c]
    assert rounds == ["a", "b"] + ["a", "b"] * 4  # set-up, then four alternating rounds
    assert set(timing) == {"a", "b"} and set(ratio) == {"b"}
    assert 1.5 < ratio["b"] < 2.6, ratio
    assert timing["a"].best <= timing["a"].median and timing["b"].best >= 0.004


def test_benchmark_communication_prints_paired_ratios(capsys):
    from uav_attitude_env.cli import main

    assert main(["benchmark", "--communication", "--batched", "--sizes", "4", "--seconds",
                 "0.01", "--repeats", "2"]) == 0
    out = capsys.readouterr().out
    assert "single env on/off:" in out and out.count("on/off") >= 3
    assert out.count("paired") >= 3 and "B=4" in out


def test_make_vec_uses_the_batched_env():
    """``gymnasium.make_vec(id, vectorization_mode="vector_entry_point")`` gives the batched env,
    and its first step equals B single ``gymnasium.make`` envs."""
    import gymnasium as gym

    import uav_attitude_env  # noqa: F401  (registers the ids)
    venv = gym.make_vec("uav_attitude_env/CoopAttitude-v0", num_envs=3,
                        vectorization_mode="vector_entry_point")
    assert isinstance(venv, CoopAttitudeVectorEnv)
    obs, _ = venv.reset(seed=7)
    act = np.full((3, 12), 0.25, np.float32)
    obs1, rew, *_ = venv.step(act)
    for b in range(3):
        env = gym.make("uav_attitude_env/CoopAttitude-v0").unwrapped
        o0, _ = env.reset(seed=7 + b)
        np.testing.assert_array_equal(o0, obs[b])
        o1, r1, *_ = env.step(act[b])
        np.testing.assert_array_equal(o1, obs1[b])
        assert r1 == rew[b]
