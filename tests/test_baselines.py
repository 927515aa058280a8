"""Baseline registry, the comparison controllers and the policy interface they share."""

from __future__ import annotations

import json

import numpy as np
import pytest
from uav_attitude_env.baselines import BASELINES
from uav_attitude_env.baselines.fntsmc import FNTSMC
from uav_attitude_env.baselines.pd import QuaternionPD

from uav_attitude_env import policy as upolicy
from uav_attitude_env import quaternion as quat
from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import run_episode

REQUIRED = {"fntsmc", "fntsmc-faithful", "fntsmc-d", "fntsmc-j", "rfc-a", "rfc-b", "rfc-c",
            "pd", "pd-ndo", "zero", "random"}


def test_registry_has_required_names_and_rejects_unknown():
    assert REQUIRED <= set(BASELINES)
    with pytest.raises(ValueError, match="registered policies are") as e:
        make_policy("fntsmcx")
    assert "fntsmc" in str(e.value) and "rfc-a" in str(e.value)
    assert make_policy("zero").__class__ is upolicy.ZeroPolicy
    assert make_policy("random").__class__ is upolicy.RandomPolicy
    with pytest.raises(ValueError, match="no options"):
        make_policy("zero", beta=1.0)


def test_configurations_match_spec_b8():
    cfg = {n: make_policy(n).config() for n in ("fntsmc", "fntsmc-faithful", "fntsmc-d",
                                                  "fntsmc-j", "rfc-a", "rfc-b", "rfc-c")}
    assert (cfg["fntsmc"]["law"], cfg["fntsmc"]["switching"], cfg["fntsmc"]["observer"]) == ("C", "sat", "O2")
    assert cfg["fntsmc"]["gains"]["phi"] == 0.05
    assert cfg["fntsmc-faithful"]["switching"] == "sgn"
    assert cfg["fntsmc-d"]["law"] == "D" and cfg["fntsmc-j"]["law"] == "J"
    for n, law, beta in (("rfc-a", "C", 0.2), ("rfc-b", "C", 3.0), ("rfc-c", "D", 1.0)):
        assert cfg[n]["observer"] is None and cfg[n]["law"] == law
        assert cfg[n]["gains"]["beta"] == [beta] * 3
    g = cfg["fntsmc"]["gains"]  # paper gains, docs/spec.md §B.9
    assert (g["k1"], g["k2"], g["r"], g["n1"], g["n2"], g["n3"], g["nm"], g["g"]) == (
        1.0, 0.3, 0.6, 20.0, 0.5, 0.5, 0.4, 0.01)
    assert g["z"] == [2.0] * 3 and g["alpha"] == [2.0] * 3
    for n in BASELINES:
        json.dumps(make_policy(n).config())
    with pytest.raises(ValueError, match="observer"):
        make_policy("rfc-a", observer="O2")


@pytest.mark.parametrize("name", sorted(REQUIRED | {"fntsmc-o1", "fntsmc-o3"}))
def test_every_baseline_runs_an_episode(name):
    traj = run_episode("paper2022", make_policy(name), seed=0, max_steps=50)
    assert traj.torque.shape == (50, 4, 3)
    assert np.all(np.isfinite(traj.torque))


def test_pd_is_the_closed_form_and_ndo_variant_compensates():
    env = CoopAttitudeParallelEnv("paper2022")
    obs, _ = env.reset(seed=4)
    pd = make_policy("pd")
    pd.reset(4, env.nominal_model)
    u = pd.act(obs)
    for a, o in obs.items():
        o = o.astype(np.float64)
        np.testing.assert_allclose(u[a], -40.0 * o[0:3] - 40.0 * o[4:7], rtol=1e-12)
    # PD alone keeps a disturbance-driven error (docs/spec.md (c): ss 2.2e-2); PD + O2 removes it
    t_pd = run_episode("paper2022", make_policy("pd"), seed=0, horizon=25.0)
    t_nd = run_episode("paper2022", make_policy("pd-ndo"), seed=0, horizon=25.0)

    def ss(t):
        qe = quat.error(t.leader_attitude[:, None], t.attitude)
        return np.linalg.norm(qe[..., :3], axis=-1)[t.t >= 20].max()

    assert ss(t_pd) > 5e-3
    assert ss(t_nd) < 1e-4
    with pytest.raises(ValueError, match="kp"):
        QuaternionPD(kp=-1.0)


def test_rfc_without_observer_is_less_precise_than_expert():
    """docs/spec.md (c): RFC-A ss ≈ 3.7e-3 vs FNTSMC ≈ 1e-6 (10 ms), same settling."""
    def ss(name):
        t = run_episode("paper2022", make_policy(name), seed=1, horizon=25.0)
        qe = quat.error(t.leader_attitude[:, None], t.attitude)
        return np.linalg.norm(qe[..., :3], axis=-1)[t.t >= 20].max()

    assert ss("rfc-a") > 100 * ss("fntsmc")


def test_saturation_is_reported_by_env_and_command_is_unclipped():
    traj = run_episode("paper2022", make_policy("fntsmc"), seed=0, max_steps=100,
                       torque_limit=np.full(3, 5.0))
    assert traj.saturated[:10].any()
    assert np.abs(traj.torque).max() <= 5.0 + 1e-9
    # the env's actions are the controller's unclipped command / limit
    assert np.abs(traj.actions).max() > 1.0


def test_predict_adapter_and_internals_shapes():
    env = CoopAttitudeParallelEnv("paper2022")
    obs, _ = env.reset(seed=0)
    pol = FNTSMC()
    pol.reset(0, env.nominal_model)
    stacked = np.stack([obs[a] for a in env.possible_agents])
    act, state = pol.predict(stacked)
    assert act.shape == (4, 3) and state is None
    it = pol.internals()
    assert set(it) == {"s", "sigma", "dM_hat"} and all(v.shape == (4, 3) for v in it.values())
    traj = run_episode("paper2022", FNTSMC(), seed=0, max_steps=20)
    assert traj.internals["s"].shape == (20, 4, 3)


def test_random_policy_is_seeded():
    env = CoopAttitudeParallelEnv("paper2022")
    obs, _ = env.reset(seed=0)
    a, b = make_policy("random"), make_policy("random")
    a.reset(7, env.nominal_model)
    b.reset(7, env.nominal_model)
    ua, ub = a.act(obs), b.act(obs)
    assert all(np.array_equal(ua[k], ub[k]) for k in ua)
    assert all(np.all(np.abs(ua[k]) <= env.nominal_model.torque_limit) for k in ua)


def test_reset_envs_restarts_only_masked_episodes():
    env = CoopAttitudeParallelEnv("paper2022")
    obs, _ = env.reset(seed=0)
    O = np.repeat(np.stack([obs[a] for a in env.possible_agents])[None], 2, axis=0)
    pol = FNTSMC()
    pol.reset_batch([env.nominal_model] * 2)
    for _ in range(5):
        pol.act_batch(O)
    pol.reset_envs(np.array([True, False]))
    pol.act_batch(O)
    dmh = pol.internals_batch()["dM_hat"]
    assert np.all(dmh[0] == 0.0) and np.any(dmh[1] != 0.0)
    # a restarted env can get a new nominal model (a randomized family's next graph)
    other = CoopAttitudeParallelEnv("randomized")
    other.reset(seed=3)
    before = pol.internals_batch()["dM_hat"][1].copy()
    pol.reset_envs(np.array([True, False]), [other.nominal_model])
    u = pol.act_batch(O)
    fresh = FNTSMC()
    fresh.reset_batch([other.nominal_model])
    np.testing.assert_array_equal(u[0], fresh.act_batch(O[:1])[0])
    assert np.any(pol.internals_batch()["dM_hat"][1] != before)  # env 1 went on


def test_benchmark_runs():
    from uav_attitude_env.baselines.expert_speed import time_act

    assert time_act(4, reps=200) < 5000.0  # µs; the target (≤100 µs) is reported, not asserted


def test_reproduction_metrics_on_closed_forms():
    """docs/spec.md (c) metrics on a synthetic trajectory with known answers."""
    from types import SimpleNamespace

    from uav_attitude_env.reproduction import metrics

    dt, T = 1e-3, 30.0
    t = np.arange(int(round(T / dt)) + 1) * dt
    n = 2
    a0 = np.array([0.4, 0.2])  # ‖q̃ᵢ(0)‖, decaying as a0·e^{−t}
    qv = a0[None, :] * np.exp(-t)[:, None]
    att = np.zeros((len(t), n, 4))
    att[..., 0] = qv
    att[..., 3] = np.sqrt(1 - qv**2)
    tk = t[:-1]
    A, f = 0.3, 5 / (101 * dt)  # chatter: 5 whole periods per 101-sample (odd) average
    u = np.zeros((len(tk), n, 3))
    u[..., 0] = (A * np.sin(2 * np.pi * f * tk))[:, None] + 2.0
    dM = np.ones((len(tk), n, 3))
    traj = SimpleNamespace(
        dt=dt, t=t, attitude=att, leader_attitude=np.tile([0.0, 0, 0, 1], (len(t), 1)),
        torque=u, lumped_disturbance=dM, internals={"dM_hat": dM - 0.01},
        terminated=False, saturated=np.zeros((len(tk), n), bool))
    m = metrics(traj)
    assert m["ts"] == pytest.approx(np.log(0.4 / 0.01), abs=2 * dt)
    assert m["ts2"] == pytest.approx(np.log(1 / 0.02), abs=2 * dt)
    assert m["ss"] == pytest.approx(0.4 * np.exp(-20.0), rel=1e-6)
    assert m["peak"] == pytest.approx(2.3, rel=1e-4)  # the sampled sine misses its crest
    # 2 of 6 channels chatter: RMS = (A/√2)·√(2/6); TV = 4Af per chattering channel
    assert m["hf"] == pytest.approx(A / np.sqrt(2) * np.sqrt(2 / 6), rel=2e-3)
    assert m["tv"] == pytest.approx(4 * A * f * 2 / 6, rel=1e-2)  # sampled at ~20 per period
    assert m["obs_raw"] == pytest.approx(0.01) and m["obs_avg"] == pytest.approx(0.01)


def test_reproduce_command_writes_table_and_figures(tmp_path):
    from uav_attitude_env.cli import main

    rc = main(["reproduce", "paper2022", "--out", str(tmp_path), "--seeds", "0", "--dts", "0.01",
               "--controllers", "fntsmc,fntsmc-faithful,rfc-a", "--horizon", "6", "--jobs", "1"])
    assert rc == 0
    data = json.loads((tmp_path / "table.json").read_text())
    assert {r["controller"] for r in data["rows"]} == {"fntsmc", "fntsmc-faithful", "rfc-a"}
    assert "| paper2022 | fntsmc |" in (tmp_path / "table.md").read_text()
    for fig in ("fig1_quaternion_errors", "fig5_lumped_disturbance", "fig6_control_torques",
                "claim_fntsmc_vs_rfc", "claim_observer_not_finite_time"):
        assert (tmp_path / f"paper2022_{fig}.png").stat().st_size > 1000


@pytest.mark.slow
def test_reproduction_matches_spec_table():
    """Full-length docs/spec.md (c) rows at 1 ms: times within 2 %, errors within 10x, peak within 2 %."""
    from uav_attitude_env.reproduction import SPEC_REFERENCE, run_job, summarise

    ctrls = ("fntsmc", "fntsmc-faithful", "rfc-a", "rfc-b")
    res = [run_job({"scenario": "paper2022", "controller": c, "seed": s, "dt": 0.001})
           for c in ctrls for s in range(5)]
    for row in summarise(res):
        ref = SPEC_REFERENCE[("paper2022", row["controller"], 0.001)]
        assert row["ts"]["mean"] == pytest.approx(ref["ts"], rel=0.02)
        assert row["ts2"]["mean"] == pytest.approx(ref["ts2"], rel=0.02)
        assert 0.1 < row["ss"]["mean"] / ref["ss"] < 10
        assert row["peak"]["mean"] == pytest.approx(ref["peak"], rel=0.02)
