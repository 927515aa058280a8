"""Behaviour of the environments beyond the API checkers (test_env_api.py): reset
options, bad inputs, episode end, sensor and disturbance noise, rendering, and that every
info entry and reward term means what the manual says.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # headless: "human" rendering must not open a window in tests

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from env_helpers import (  # noqa: E402
    RESET_INFO_KEYS,
    REWARD_TERMS,
    STEP_INFO_KEYS,
    assert_equal_tree,
    noisy,
    zeros,
)
from scipy.spatial.transform import Rotation  # noqa: E402

import uav_attitude_env as U  # noqa: E402
from uav_attitude_env import dynamics as dyn  # noqa: E402
from uav_attitude_env import quaternion as quat  # noqa: E402
from uav_attitude_env.catalogue import PAPER_INERTIA  # noqa: E402
from uav_attitude_env.scenario import (  # noqa: E402
    SensorNoise,
)


# ====================================================================== reset options
def test_reset_options_override_and_validation():
    env = U.parallel_env("paper2022")
    Q = quat.exp_rotvec(np.array([[0.1, 0, 0], [0, 0.2, 0], [0, 0, -0.3], [0.1, 0.1, 0.1]]))
    W = np.array([[0.01, 0, 0], [0, 0.02, 0], [0, 0, 0.03], [0.1, -0.1, 0.05]])
    obs, infos = env.reset(seed=0, options={"attitude": Q, "angular_velocity": W})
    for i, a in enumerate(env.agents):
        np.testing.assert_allclose(infos[a]["attitude"], Q[i], atol=1e-15)
        np.testing.assert_allclose(infos[a]["angular_velocity"], W[i], atol=0)
        np.testing.assert_allclose(obs[a][0:4], Q[i], atol=1e-7)  # Q_d = identity
    # the hemisphere is chosen so that Q̃_0 ≥ 0 (docs/spec.md §B.2 A4): −Q is the same attitude
    _, infos = env.reset(seed=0, options={"attitude": -Q})
    np.testing.assert_allclose(infos["follower_0"]["attitude"], Q[0], atol=1e-15)
    # only one of the two keys
    _, infos = env.reset(seed=0, options={"angular_velocity": W})
    np.testing.assert_allclose(infos["follower_3"]["angular_velocity"], W[3])
    bad = [
        ({"attitude": Q[:3]}, r"options\['attitude'\]: expected shape \(4, 4\)"),
        ({"attitude": 2 * Q}, r"options\['attitude'\]: agent 'follower_0': not a unit quaternion"),
        ({"attitude": "up"}, r"options\['attitude'\]: not a numeric array"),
        ({"attitude": np.full((4, 4), np.nan)}, r"options\['attitude'\]: contains NaN"),
        ({"angular_velocity": W[:, :2]}, r"options\['angular_velocity'\]: expected shape"),
        ({"angular_velocity": np.full((4, 3), np.inf)}, r"options\['angular_velocity'\].*inf"),
    ]
    for opts, match in bad:
        with pytest.raises(ValueError, match=match):
            env.reset(seed=0, options=opts)
    with pytest.warns(UserWarning, match=r"ignoring unknown key\(s\) \['atitude'\]"):
        env.reset(seed=0, options={"atitude": Q})
    with pytest.raises(TypeError, match="reset options: expected a dict or None, got list"):
        env.reset(seed=0, options=[Q])


# ====================================================================== bad actions
def test_bad_actions_raise_naming_the_agent():
    env = U.parallel_env("paper2022")
    env.reset(seed=0)
    good = zeros(env)
    cases = [
        ({**good, "follower_2": np.array([np.nan, 0, 0])}, r"agent 'follower_2'.*NaN"),
        ({**good, "follower_1": np.array([0, np.inf, 0])}, r"agent 'follower_1'.*inf"),
        ({**good, "follower_3": np.zeros(4)}, r"agent 'follower_3': expected shape \(3,\)"),
        ({**good, "follower_0": np.zeros((1, 3))}, r"agent 'follower_0': expected shape"),
        ({**good, "follower_0": "up"}, r"agent 'follower_0': not a numeric"),
        ({**good, "follower_9": np.zeros(3)}, r"unknown agent 'follower_9'"),
        ({**good, "leader": np.zeros(3)}, r"unknown agent 'leader'"),
        ({a: v for a, v in good.items() if a != "follower_1"},
         r"agent 'follower_1': missing action"),
        ([np.zeros(3)] * 4, r"actions: expected a dict"),
    ]
    for acts, match in cases:
        with pytest.raises(ValueError, match=match):
            env.step(acts)
    # none of the rejected calls advanced the episode
    _, _, _, _, infos = env.step(good)
    assert infos["follower_0"]["t"] == pytest.approx(0.01)
    with pytest.raises(ValueError, match="unknown agent 'follower_7'"):
        env.action_space("follower_7")
    with pytest.raises(ValueError, match="unknown agent"):
        env.observation_space("nobody")


def test_constructor_rejects_bad_arguments():
    with pytest.raises(ValueError, match="render_mode"):
        U.parallel_env("paper2022", render_mode="ansi")
    with pytest.raises(ValueError, match="action_mode"):
        U.raw_env("paper2022", action_mode="rpm")
    with pytest.raises(ValueError, match="unknown scenario"):
        U.parallel_env("nope")
    with pytest.raises(ValueError, match="unknown key"):
        U.parallel_env("paper2022", horizn=3.0)


# ====================================================================== episode end
def test_truncation_at_horizon():
    env = U.parallel_env("paper2022", horizon=0.05)
    env.reset(seed=0)
    for k in range(1, 6):
        _, _, term, trunc, infos = env.step(zeros(env) if env.agents else {})
        assert not any(term.values())
        assert all(trunc.values()) == (k == 5), k
        assert infos["follower_0"]["t"] == pytest.approx(0.01 * k)
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    # the default paper2022 episode is 3000 control steps (30 s at 10 ms)
    assert U.parallel_env("paper2022").family.num_steps == 3000


def test_termination_on_divergence():
    env = U.parallel_env("paper2022")
    W = np.zeros((4, 3))
    W[2] = [0.0, 12.0, 0.0]  # above max_rate = 10 rad/s
    env.reset(seed=0, options={"angular_velocity": W})
    _, _, term, trunc, _ = env.step(zeros(env))
    assert all(term.values()) and not any(trunc.values()) and env.agents == []
    # a tiny max_rate: the paper's ±0.1 rad/s initial rates already exceed it
    env = U.parallel_env("paper2022", max_rate=1e-3)
    env.reset(seed=0)
    _, _, term, trunc, _ = env.step(zeros(env))
    assert all(term.values()) and not any(trunc.values())
    # within the limit: no termination
    env = U.parallel_env("paper2022")
    env.reset(seed=0)
    _, _, term, _, _ = env.step(zeros(env))
    assert not any(term.values())


def test_divergence_is_charged_the_rest_of_the_horizon():
    """On the diverging step each follower pays w_div·π²·(horizon − t), t the start of that
    step, instead of the step's costs: ending early can never beat staying at a 180° error
    (closed form), and the reward is finite whatever the state."""
    from uav_attitude_env.scenario import RewardWeights

    W = np.zeros((4, 3))
    W[2] = [0.0, 12.0, 0.0]  # above max_rate = 10 rad/s
    for wdiv in (1.0, 0.0, 2.5):
        w = RewardWeights(divergence=wdiv)
        env = U.parallel_env("paper2022", reward_weights=w, horizon=5.0)
        env.reset(seed=0, options={"angular_velocity": W})
        for _ in range(3):  # two ordinary steps, then push follower 2 over the limit
            acts = zeros(env)
            acts["follower_2"] = np.array([0.0, 1.0, 0.0])
            _, rew, term, _, infos = env.step(acts)
            if all(term.values()):
                break
        assert all(term.values())
        t_start = infos["follower_0"]["t"] - env.scenario.control_dt
        charge = np.pi**2 * (5.0 - t_start)
        for a in env.possible_agents:
            assert infos[a]["reward/divergence"] == pytest.approx(charge, rel=1e-12)
            assert rew[a] == pytest.approx(-wdiv * charge, rel=1e-12, abs=0)
    # no charge on an ordinary step
    env = U.parallel_env("paper2022")
    env.reset(seed=0)
    _, _, _, _, infos = env.step(zeros(env))
    assert all(infos[a]["reward/divergence"] == 0.0 for a in env.possible_agents)


def test_termination_on_non_finite_state():
    """A state that overflows float64 terminates the episode with a finite reward and
    finite observations (the divergence charge replaces the non-finite step costs)."""
    env = U.parallel_env("paper2022", torque_limit=1e9, action_mode="torque", max_rate=1e4,
                         inertia=np.broadcast_to(1e-9 * np.eye(3), (4, 3, 3)),
                         nominal_inertia=np.broadcast_to(1e-9 * np.eye(3), (4, 3, 3)))
    env.reset(seed=0)
    for _ in range(50):
        obs, rew, term, _, infos = env.step({a: np.full(3, 1e9) for a in env.agents})
        if all(term.values()):
            break
    assert all(term.values())
    assert all(np.isfinite(r) for r in rew.values())
    assert all(np.all(np.isfinite(o)) for o in obs.values())
    for a in env.possible_agents:
        assert all(np.isfinite(infos[a][f"reward/{k}"]) for k in REWARD_TERMS)


# ====================================================================== sensor noise
def test_sensor_noise_changes_obs_not_truth():
    clean = U.parallel_env("paper2022")
    noisy = U.parallel_env("paper2022", sensor_noise=SensorNoise(attitude_std=0.01, rate_std=0.02))
    oc, ic = clean.reset(seed=3)
    on, inn = noisy.reset(seed=3)
    diffs = []
    for _ in range(200):
        for a in clean.agents:
            np.testing.assert_array_equal(ic[a]["attitude"], inn[a]["attitude"])
            np.testing.assert_array_equal(ic[a]["angular_velocity"], inn[a]["angular_velocity"])
            assert not np.array_equal(oc[a], on[a])
            diffs.append(on[a][4:7] - oc[a][4:7])  # constant leader: rate error = ω
        acts = {a: np.full(3, 0.01, np.float32) for a in clean.agents}
        oc, rc, _, _, ic = clean.step(acts)
        on, rn, _, _, inn = noisy.step(acts)
        assert rc == rn  # rewards use the true state
    std = np.std(np.array(diffs), axis=0)
    np.testing.assert_allclose(std, 0.02, rtol=0.1)  # measured rate noise ≈ rate_std


def test_disturbance_noise_is_held_and_seeded():
    scen = noisy("paper2022").replace(sensor_noise=SensorNoise())
    env = U.parallel_env(scen)
    env.reset(seed=0)
    dev = []
    for _ in range(300):
        _, _, _, _, infos = env.step(zeros(env))
        t = infos["follower_0"]["t"] - 0.01
        d_det = dyn.disturbance_torque(dyn.SinusoidParams(*scen.disturbance.scaled()), t)
        dev.append(np.array([infos[a]["disturbance"] for a in env.possible_agents]) - d_det)
    dev = np.array(dev)
    np.testing.assert_allclose(dev.std(), 0.05, rtol=0.1)


# ====================================================================== rendering
def test_render_rgb_array_and_human():
    env = U.parallel_env("paper2022", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(3):
        env.step(zeros(env))
    img = env.render()
    assert isinstance(img, np.ndarray) and img.ndim == 3 and img.shape[2] == 3
    assert img.dtype == np.uint8 and img.shape[0] > 100 and img.shape[1] > 100
    assert img.std() > 0  # something was drawn
    env.close()
    henv = U.parallel_env("paper2022", render_mode="human")
    henv.reset(seed=0)
    assert henv.render() is None
    henv.close()
    nenv = U.parallel_env("paper2022")
    nenv.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert nenv.render() is None
    genv = gym.make("uav_attitude_env/CoopAttitude-v0", render_mode="rgb_array")
    genv.reset(seed=0)
    assert genv.render().dtype == np.uint8
    genv.close()


# ====================================================================== infos and rewards
def _spec_d(t):
    """docs/spec.md §B.1, d_1..d_4 at time t, (4, 3) N·m."""
    s10, c10 = np.sin(np.pi * t / 10), np.cos(np.pi * t / 10)
    c5, s6, c6 = np.cos(np.pi * t / 5), np.sin(np.pi * t / 6), np.cos(np.pi * t / 6)
    return np.array([[0.5 * s10, -0.6 * c5, 0.8 * s6], [0.5 * c10, -0.6 * c5, -0.8 * s6],
                     [0.5 * s10, -0.6 * c5, 0.8 * c6], [0.5 * c10, -0.6 * c5, 0.8 * s6]])


def test_infos_carry_documented_ground_truth():
    env = U.parallel_env("paper2022")
    obs, infos = env.reset(seed=0)
    for a in env.agents:
        assert set(infos[a]) == RESET_INFO_KEYS
    J = 0.5 * (PAPER_INERTIA + np.swapaxes(PAPER_INERTIA, 1, 2))  # erratum E7, independently
    Js = 20.0 * np.eye(3)
    w = env.family.reward_weights
    lim = env.family.torque_limit
    rng = np.random.default_rng(0)
    prev_w = np.array([infos[a]["angular_velocity"] for a in env.agents])
    for k in range(1, 51):
        acts = {a: rng.uniform(-0.5, 0.5, 3).astype(np.float32) for a in env.agents}
        obs, rew, _, _, infos = env.step(acts)
        t0 = 0.01 * (k - 1)
        d_ref = _spec_d(t0)
        for i, a in enumerate(env.agents):
            inf = infos[a]
            assert set(inf) == STEP_INFO_KEYS
            assert inf["t"] == pytest.approx(0.01 * k)
            np.testing.assert_allclose(inf["torque"], acts[a].astype(float) * lim, rtol=1e-15)
            np.testing.assert_allclose(inf["disturbance"], d_ref[i], atol=1e-14)
            # exact ΔM (docs/spec.md §B.5) at the start of the step, from the pre-step rate
            wi, ui = prev_w[i], inf["torque"]
            dM = (Js @ np.linalg.inv(J[i]) - np.eye(3)) @ ui + Js @ np.linalg.inv(J[i]) @ (
                d_ref[i] - np.cross(wi, J[i] @ wi)) + np.cross(wi, Js @ wi)
            np.testing.assert_allclose(inf["lumped_disturbance"], dM, atol=1e-12)
            q = inf["attitude"]
            assert abs(np.linalg.norm(q) - 1) < 1e-14
            ang = Rotation.from_quat(q).magnitude()  # Q_d = identity
            assert inf["attitude_error_deg"] == pytest.approx(np.rad2deg(ang), abs=1e-9)
            # reward = −dt Σ w_k c_k from the echoed terms; the terms are as documented
            rt = {k: inf[f"reward/{k}"] for k in REWARD_TERMS}
            assert rt["attitude"] == pytest.approx(ang**2, abs=1e-12)
            assert rt["rate"] == pytest.approx(float(np.sum(inf["angular_velocity"] ** 2)),
                                               rel=1e-12)
            assert rt["effort"] == pytest.approx(float(np.sum((ui / lim) ** 2)), rel=1e-12)
            assert rt["attitude_abs"] == pytest.approx(ang, abs=1e-12)
            r = -0.01 * (w.attitude * rt["attitude"] + w.rate * rt["rate"]
                         + w.effort * rt["effort"] + w.disagreement * rt["disagreement"]
                         + w.attitude_abs * rt["attitude_abs"])
            assert rew[a] == pytest.approx(r, rel=1e-12, abs=1e-15)
        prev_w = np.array([infos[a]["angular_velocity"] for a in env.agents])


def test_torque_clipping_and_saturated_flag():
    env = U.parallel_env("paper2022")
    env.reset(seed=0)
    acts = {"follower_0": np.array([2.0, -3.0, 0.5], np.float32),
            "follower_1": np.array([0.5, 0.5, -0.5], np.float32),
            "follower_2": np.array([1.0, -1.0, 0.0], np.float32),
            "follower_3": np.zeros(3, np.float32)}
    _, _, _, _, infos = env.step(acts)
    np.testing.assert_array_equal(infos["follower_0"]["torque"], [100.0, -100.0, 50.0])
    np.testing.assert_array_equal(infos["follower_1"]["torque"], [50.0, 50.0, -50.0])
    np.testing.assert_array_equal(infos["follower_2"]["torque"], [100.0, -100.0, 0.0])
    assert [infos[a]["saturated"] for a in env.agents] == [True, False, False, False]
    assert infos["follower_0"]["reward/effort"] == pytest.approx(2.25)


def test_action_kernels_match_numpy():
    """``inputs.actions_rows`` / ``actions_msg_rows`` (the batched env's action pass)
    against numpy: the clipped torque, the saturated flag (clipped by more than 1e-9
    relative), the clipped message, and the flat index of the first NaN or ±inf."""
    from uav_attitude_env.inputs import actions_msg_rows, actions_rows

    rng = np.random.default_rng(0)
    M, bound = 500, 0.7
    lim = rng.uniform(0.5, 100.0, (M, 3))
    lim[0] = 0.0
    raw = rng.uniform(-1.5, 1.5, (M, 7))
    raw[1, :3], raw[2, :3] = 1.0, -1.0  # at the limit
    raw[3, :3], raw[4, :3] = [1 + 5e-10, 0.2, 0.2], [0.3, -(1 + 2e-9), 0.1]  # within/beyond
    raw[5, 3:] = [2.0, -2.0, 0.5, -0.0]
    for normalized in (True, False):
        x = raw if normalized else raw * 50.0
        v = x[:, :3] * lim if normalized else x[:, :3]
        want, want_sat = np.clip(v, -lim, lim), (np.abs(v) > lim * (1 + 1e-9)).any(axis=1)
        want_msg = np.clip(x[:, 3:] * (bound if normalized else 1.0), -bound, bound)
        torque, msg, sat = np.empty((M, 3)), np.empty((M, 4)), np.empty(M, bool)
        assert actions_rows(np.ascontiguousarray(x[:, :3]), lim, normalized, torque, sat) == -1
        np.testing.assert_array_equal(torque, want)
        np.testing.assert_array_equal(sat, want_sat)
        torque[:], sat[:] = np.nan, False
        assert actions_msg_rows(x, lim, normalized, bound, torque, msg, sat) == -1
        np.testing.assert_array_equal(torque, want)
        np.testing.assert_array_equal(sat, want_sat)
        np.testing.assert_array_equal(msg, want_msg)
        if normalized:
            assert want_sat[1:5].tolist() == [False, False, False, True]
    for bad in (np.nan, np.inf, -np.inf):
        x = raw.copy()
        x[7, 5], x[9, 1] = bad, np.nan
        assert actions_msg_rows(x, lim, True, bound, torque, msg, sat) == 7 * 7 + 5
        x3 = np.ascontiguousarray(raw[:, :3])
        x3[4, 2], x3[300, 0] = bad, np.nan
        assert actions_rows(x3, lim, True, torque, sat) == 4 * 3 + 2


def test_action_mode_torque():
    env = U.parallel_env("quadrotor", action_mode="torque")
    lim = env.family.torque_limit
    sp = env.action_space("follower_0")
    np.testing.assert_allclose(sp.high, lim.astype(np.float32))
    np.testing.assert_allclose(sp.low, -lim.astype(np.float32))
    env.reset(seed=0)
    u_in = 0.5 * lim
    acts = {a: u_in for a in env.agents}
    acts["follower_1"] = np.array([1.0, -0.002, -1.0])  # N·m: axes 0 and 2 beyond the limit
    _, _, _, _, infos = env.step(acts)
    np.testing.assert_allclose(infos["follower_0"]["torque"], u_in, rtol=1e-15)
    np.testing.assert_allclose(infos["follower_1"]["torque"], [lim[0], -0.002, -lim[2]],
                               rtol=1e-15)
    assert infos["follower_1"]["saturated"] and not infos["follower_0"]["saturated"]
    # the same physical torque in both modes gives the same trajectory
    a_env, b_env = U.parallel_env("quadrotor"), U.parallel_env("quadrotor", action_mode="torque")
    a_env.reset(seed=1)
    b_env.reset(seed=1)
    oa = a_env.step({a: np.array([0.5, -0.25, 0.125]) for a in a_env.agents})
    ob = b_env.step({a: np.array([0.5, -0.25, 0.125]) * lim for a in b_env.agents})
    assert_equal_tree(oa[0], ob[0])


# ====================================================================== observation meaning
def _rot_body(qe, v):
    """R(Q̃) v with SciPy only: the inverse rotation of v."""
    return Rotation.from_quat(qe).inv().apply(v)


@pytest.mark.parametrize("name", ["paper2022", "paper2022-tv"])
def test_observation_entries_match_the_manual(name):
    env = U.parallel_env(name, num_followers=4)
    A, b = env.family.adjacency, env.family.pinning
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(2)
    for k in range(0, 301):
        if k:
            acts = {a: rng.uniform(-0.2, 0.2, 3).astype(np.float32) for a in env.agents}
            obs, _, _, _, infos = env.step(acts)
        t = 0.01 * k
        st = env.state().astype(np.float64)
        Qd = st[28:32]
        if name == "paper2022":
            wd = wdd = np.zeros(3)
            np.testing.assert_allclose(Qd, [0, 0, 0, 1], atol=1e-7)
        else:
            wd = 0.1 * np.array([np.sin(0.2 * t), np.cos(0.2 * t), np.sin(0.1 * t)])
            wdd = 0.1 * np.array([0.2 * np.cos(0.2 * t), -0.2 * np.sin(0.2 * t),
                                  0.1 * np.cos(0.1 * t)])
            np.testing.assert_allclose(st[32:35], wd, atol=1e-7)
        np.testing.assert_allclose(st[35], t / env.family.horizon, atol=1e-7)
        Q = np.array([infos[a]["attitude"] for a in env.possible_agents])
        W = np.array([infos[a]["angular_velocity"] for a in env.possible_agents])
        np.testing.assert_allclose(st[:16], Q.ravel(), atol=1e-7)
        np.testing.assert_allclose(st[16:28], W.ravel(), atol=1e-7)
        for i, a in enumerate(env.possible_agents):
            o = obs[a].astype(np.float64)
            qe = quat.error(Qd, Q[i])
            np.testing.assert_allclose(o[0:4], qe, atol=2e-7)
            np.testing.assert_allclose(o[7:10], _rot_body(qe, wd), atol=1e-7)
            np.testing.assert_allclose(o[4:7], W[i] - _rot_body(qe, wd), atol=2e-7)
            np.testing.assert_allclose(o[10:13], _rot_body(qe, wdd), atol=1e-7)
            nq, nw = np.zeros(3), np.zeros(3)
            for j in range(4):
                if A[i, j] > 0:
                    qij = (Rotation.from_quat(Q[j]).inv() * Rotation.from_quat(Q[i])).as_quat()
                    qij *= np.sign(qij[3])
                    nq += A[i, j] * qij[:3]
                    nw += A[i, j] * (W[i] - _rot_body(qij, W[j]))
            np.testing.assert_allclose(o[13:16], nq, atol=2e-7)
            np.testing.assert_allclose(o[16:19], nw, atol=2e-7)
            assert o[19] == b[i] and o[20] == A[i].sum()
    if name == "paper2022-tv":
        # the broadcast Q_d(t) is the leader kinematics integrated independently (SciPy)
        from scipy.integrate import solve_ivp

        def rhs(tt, q):
            w_ = 0.1 * np.array([np.sin(0.2 * tt), np.cos(0.2 * tt), np.sin(0.1 * tt)])
            return 0.5 * _qdot(q, w_)

        ref = solve_ivp(rhs, (0, 3.0), [0, 0, 0, 1.0], rtol=1e-12, atol=1e-13).y[:, -1]
        np.testing.assert_allclose(Qd, ref, atol=1e-7)


def _qdot(q, w):
    """Q ⊙ [ω; 0] written out (eq. 3), for the independent leader reference."""
    x, y, z, s = q
    return np.array([s * w[0] + y * w[2] - z * w[1], s * w[1] + z * w[0] - x * w[2],
                     s * w[2] + x * w[1] - y * w[0], -(x * w[0] + y * w[1] + z * w[2])])
