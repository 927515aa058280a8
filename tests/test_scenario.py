"""Scenarios: named table, validation errors that name the field, paper values, seeding, I/O."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from uav_attitude_env import graph
from uav_attitude_env.catalogue import PAPER_INERTIA
from uav_attitude_env.dynamics import leader_rates
from uav_attitude_env.scenario import (
    NominalModel,
    Scenario,
    list_scenarios,
    make_scenario,
)

NAMES = ["paper2022", "paper2022-tv", "randomized", "quadrotor"]

# docs/spec.md §B.9, seed 0
SPEC_Q0 = np.array([
    [0.01381, -0.27370, -0.41415, 0.86797],
    [-0.53489, 0.06356, 0.48869, 0.68632],
    [0.09732, 0.24123, 0.01758, 0.96541],
    [0.50609, 0.04594, -0.54651, 0.66565],
])
SPEC_W0 = np.array([
    [0.07148, -0.09328, 0.04593],
    [-0.06487, 0.07264, 0.00829],
    [-0.04006, -0.01546, -0.09434],
    [-0.07514, 0.03412, 0.02944],
])
# erratum E7: eigenvalues of the symmetrised (28)
SPEC_J_EIG = np.array([[18.76, 23.08, 30.15], [21.40, 24.50, 26.09],
                       [19.92, 21.79, 24.29], [24.00, 25.64, 28.36]])


def test_list_and_make_every_scenario():
    assert set(NAMES) <= set(list_scenarios())
    for name in list_scenarios():
        s = make_scenario(name)
        assert isinstance(s, Scenario)
        assert s.num_followers == (1 if name == "ladder-1" else 4)
        assert s.num_steps == round(s.horizon / s.control_dt)


def test_ladder_rungs_add_one_difficulty_each():
    """ladder-1 → 2 adds followers and the paper's initial states, 2 → 3 the disturbance,
    3 → paper2022 only the horizon."""
    l1, l2, l3, p = (make_scenario(n) for n in ("ladder-1", "ladder-2", "ladder-3", "paper2022"))
    assert (l1.num_followers, l2.num_followers) == (1, 4)
    assert l1.initial_state.max_euler_deg < l2.initial_state.max_euler_deg
    assert l1.disturbance.kind == l2.disturbance.kind == "none"
    assert l3.disturbance.to_dict() == p.disturbance.to_dict()
    assert l3.to_dict() == p.replace(name="ladder-3", horizon=l3.horizon).to_dict()
    assert l1.horizon == l2.horizon == l3.horizon == 12.0


def test_unknown_name_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown scenario") as e:
        make_scenario("paper2023")
    for name in NAMES:
        assert name in str(e.value)


def test_unknown_override_key_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown key") as e:
        make_scenario("paper2022", contrl_dt=0.001)
    msg = str(e.value)
    assert "contrl_dt" in msg
    for valid in ("control_dt", "physics_substeps", "horizon", "torque_limit", "inertia",
                  "num_followers"):
        assert valid in msg
    with pytest.raises(ValueError, match="unknown key"):
        make_scenario("paper2022").replace(bogus=1)


def _bad(**overrides):
    return make_scenario("paper2022", **overrides)


J4 = make_scenario("paper2022").inertia


@pytest.mark.parametrize(
    "overrides, field_name, extra",
    [
        (dict(inertia=np.broadcast_to(20 * np.eye(3), (3, 3, 3))), "inertia", "shape"),
        (dict(inertia=PAPER_INERTIA), "inertia", "not symmetric"),
        (dict(inertia=np.broadcast_to(np.diag([20.0, 20, -1]), (4, 3, 3))), "inertia",
         "positive definite"),
        (dict(nominal_inertia=np.broadcast_to(np.diag([20.0, 20, -1]), (4, 3, 3))),
         "nominal_inertia", "positive definite"),
        (dict(nominal_inertia=np.broadcast_to(20 * np.eye(2), (4, 2, 2))), "nominal_inertia",
         "shape"),
        (dict(nominal_inertia=2.0 * J4), "nominal_inertia", "2J"),
        (dict(nominal_inertia=np.broadcast_to(40.0 * np.eye(3), (4, 3, 3))), "nominal_inertia",
         "2J"),
        (dict(inertia=np.full((4, 3, 3), np.nan)), "inertia", "NaN"),
        (dict(adjacency=np.zeros((3, 3))), "adjacency", "shape"),
        (dict(pinning=np.zeros(4)), "unreachable", "follower_0"),
        (dict(pinning=np.ones(3)), "pinning", "shape"),
        (dict(control_dt=0.0), "control_dt", "> 0"),
        (dict(control_dt=-0.01), "control_dt", "> 0"),
        (dict(control_dt=float("nan")), "control_dt", "finite"),
        (dict(control_dt=True), "control_dt", "must be a number, got True"),
        (dict(control_dt=1e-9), "horizon / control_dt", "exceeds the bound"),
        (dict(horizon=0.0), "horizon", "> 0"),
        (dict(horizon=-1.0), "horizon", "> 0"),
        (dict(horizon=0.001), "horizon", "shorter than control_dt"),
        (dict(max_rate=0.0), "max_rate", "> 0"),
        (dict(physics_substeps=0), "physics_substeps", "in [1, 1000]"),
        (dict(physics_substeps=10**9), "physics_substeps", "in [1, 1000]"),
        (dict(physics_substeps=1.5), "physics_substeps", "must be an integer"),
        (dict(physics_substeps=True), "physics_substeps", "must be an integer"),
        (dict(num_followers=2.5), "num_followers", "must be an integer"),
        (dict(num_followers=10**6), "num_followers", "in [1, 1024]"),
        (dict(torque_limit=[1.0, 2.0]), "torque_limit", "a number or 3 numbers"),
        (dict(torque_limit=1e100), "torque_limit", "<= 1e+09"),
        (dict(max_rate=1e300), "max_rate", "<= 10000"),
        (dict(sensor_noise={"rate_std": 1e30}), "sensor_noise.rate_std", "<= 10000"),
        (dict(disturbance={"scale": float("inf")}), "DisturbanceModel.scale", "finite"),

        (dict(torque_limit=np.array([100.0, -1.0, 100.0])), "torque_limit", "> 0"),
        (dict(torque_limit=0.0), "torque_limit", "> 0"),
        (dict(torque_limit=np.array([100.0, np.nan, 100.0])), "torque_limit", "> 0"),
        (dict(torque_limit=np.inf), "torque_limit", "finite"),
    ],
)
def test_validation_errors_name_the_field(overrides, field_name, extra):
    with pytest.raises(ValueError) as e:
        _bad(**overrides)
    msg = str(e.value)
    assert field_name in msg and extra in msg, msg


def test_randomization_and_name_overrides():
    with pytest.raises(ValueError, match="disturbance_terms: must be an integer"):
        make_scenario("randomized", randomization={"disturbance_terms": 2.5})
    assert make_scenario("paper2022", name="mine").name == "mine"  # name is a field too
    with pytest.raises(ValueError, match="name: must be a non-empty string"):
        make_scenario("paper2022", name="")


def test_other_validation_errors():
    s = make_scenario("paper2022")
    with pytest.raises(ValueError, match="num_followers"):
        make_scenario("paper2022", num_followers=0)
    with pytest.raises(ValueError, match="disturbance: model is for 3 followers, scenario has 4"):
        s.replace(disturbance=make_scenario("paper2022", num_followers=3).disturbance)
    with pytest.raises(ValueError, match="disturbance: expected a DisturbanceModel"):
        s.replace(disturbance=None)
    with pytest.raises(ValueError, match="leader"):
        s.replace(leader="constant")
    with pytest.raises(ValueError, match="reward_weights"):
        dataclasses.replace(s.reward_weights, attitude=-1.0)
    with pytest.raises(ValueError, match="sensor_noise"):
        dataclasses.replace(s.sensor_noise, rate_std=float("nan"))
    with pytest.raises(ValueError, match="initial_state.max_euler_deg"):
        dataclasses.replace(s.initial_state, max_euler_deg=200.0)
    with pytest.raises(ValueError, match="inertia_uncertainty"):
        dataclasses.replace(make_scenario("randomized").randomization, inertia_uncertainty=0.5)


def test_paper2022_values():
    s = make_scenario("paper2022")
    # erratum E7: symmetrised (28)
    J = 0.5 * (PAPER_INERTIA + np.swapaxes(PAPER_INERTIA, 1, 2))
    np.testing.assert_array_equal(s.inertia, J)
    np.testing.assert_allclose(np.linalg.eigvalsh(s.inertia), SPEC_J_EIG, atol=0.006)
    np.testing.assert_array_equal(s.nominal_inertia, np.broadcast_to(20 * np.eye(3), (4, 3, 3)))
    # erratum E6 / A1
    np.testing.assert_array_equal(
        s.laplacian, [[1, 0, 0, -1], [-1, 1, 0, 0], [0, -1, 1, 0], [0, 0, -1, 1]])
    np.testing.assert_array_equal(s.pinning, [1, 0, 0, 0])
    np.testing.assert_array_equal(s.leader.initial_attitude, [0, 0, 0, 1])
    wd, wdd = leader_rates(s.leader.params(), np.linspace(0, 30, 7))
    np.testing.assert_array_equal(wd, 0.0)
    np.testing.assert_array_equal(wdd, 0.0)
    assert s.horizon == 30.0 and s.control_dt == 0.01 and s.num_steps == 3000
    assert s.disturbance.kind == "paper2022"
    # erratum E13: eig(J* J⁻¹ − I) in [−0.34, +0.066]
    lam = np.concatenate([np.linalg.eigvals(s.nominal_inertia[i] @ np.linalg.inv(s.inertia[i]))
                          for i in range(4)]).real - 1
    assert lam.min() == pytest.approx(-0.34, abs=0.005)
    assert lam.max() == pytest.approx(0.066, abs=0.001)


def test_paper2022_tv_leader():
    s = make_scenario("paper2022-tv")
    t = np.linspace(0, 30, 31)
    wd, wdd = leader_rates(s.leader.params(), t)
    ref = 0.1 * np.stack([np.sin(0.2 * t), np.cos(0.2 * t), np.sin(0.1 * t)], -1)
    dref = 0.1 * np.stack([0.2 * np.cos(0.2 * t), -0.2 * np.sin(0.2 * t),
                           0.1 * np.cos(0.1 * t)], -1)
    np.testing.assert_allclose(wd, ref, atol=1e-15)
    np.testing.assert_allclose(wdd, dref, atol=1e-15)
    base = make_scenario("paper2022")
    np.testing.assert_array_equal(s.inertia, base.inertia)
    np.testing.assert_array_equal(s.adjacency, base.adjacency)


def test_seed0_initial_state_matches_spec_table():
    s = make_scenario("paper2022")
    Q, W = s.initial_state.sample(np.random.default_rng(0), 4)
    np.testing.assert_allclose(Q, SPEC_Q0, atol=5e-6)
    np.testing.assert_allclose(W, SPEC_W0, atol=5e-6)
    np.testing.assert_array_equal(np.round(Q, 5), SPEC_Q0)
    np.testing.assert_array_equal(np.round(W, 5), SPEC_W0)
    # independent recomputation of docs/spec.md §B.9's generator (scipy for the Euler map)
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    ang = np.array([rng.uniform(-60, 60, 3) for _ in range(4)])
    qref = Rotation.from_euler("ZYX", np.deg2rad(ang[:, ::-1])).as_quat()
    qref *= np.sign(qref[:, 3:])
    np.testing.assert_allclose(Q, qref, atol=1e-12)
    np.testing.assert_allclose(W, rng.uniform(-0.1, 0.1, (4, 3)), atol=0)


def test_seed0_through_env_reset():
    import uav_attitude_env

    env = uav_attitude_env.parallel_env("paper2022")
    _, infos = env.reset(seed=0)
    Q = np.array([infos[f"follower_{i}"]["attitude"] for i in range(4)])
    W = np.array([infos[f"follower_{i}"]["angular_velocity"] for i in range(4)])
    np.testing.assert_array_equal(np.round(Q, 5), SPEC_Q0)
    np.testing.assert_array_equal(np.round(W, 5), SPEC_W0)


def _check_concrete(c: Scenario, family: Scenario):
    u = family.randomization.inertia_uncertainty
    for i in range(c.num_followers):
        J, Js = c.inertia[i], c.nominal_inertia[i]
        np.testing.assert_array_equal(J, J.T)
        assert np.linalg.eigvalsh(J)[0] > 0
        assert np.linalg.eigvalsh(2 * J - Js)[0] > 0  # 0 < J* < 2J (erratum E13)
        # generalized eigenvalues of (J, J*) lie in [1 − u, 1 + u]
        g = np.linalg.eigvals(np.linalg.solve(Js, J)).real
        assert g.min() >= 1 - u - 1e-9 and g.max() <= 1 + u + 1e-9
    graph.validate_graph(c.adjacency, c.pinning)
    assert c.randomization is None
    assert c.disturbance.kind == "random"


@pytest.mark.parametrize("n", [1, 4, 7])
def test_randomized_sampling_reproducible_and_valid(n):
    fam = make_scenario("randomized", num_followers=n)
    draws = []
    for seed in range(25):
        a = fam.sample(np.random.default_rng(seed))
        b = fam.sample(np.random.default_rng(seed))
        _check_concrete(a, fam)
        for f in ("inertia", "adjacency", "pinning"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        np.testing.assert_array_equal(a.disturbance.amplitude, b.disturbance.amplitude)
        np.testing.assert_array_equal(a.disturbance.frequency, b.disturbance.frequency)
        draws.append(a.inertia.tobytes())
    assert len(set(draws)) == 25  # different seeds, different inertias


def test_non_randomized_sample_is_identity():
    s = make_scenario("paper2022")
    assert s.sample(np.random.default_rng(0)) is s


def _assert_same(a: Scenario, b: Scenario):
    for f in dataclasses.fields(Scenario):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb, err_msg=f.name)
        elif hasattr(va, "to_dict"):
            assert json.dumps(va.to_dict()) == json.dumps(vb.to_dict()), f.name
        else:
            assert va == vb, f.name


@pytest.mark.parametrize("name", NAMES)
def test_to_dict_from_dict_json_round_trip(name):
    s = make_scenario(name)
    if name == "randomized":
        s_concrete = s.sample(np.random.default_rng(3))
        back = Scenario.from_dict(json.loads(json.dumps(s_concrete.to_dict())))
        _assert_same(s_concrete, back)
    back = Scenario.from_dict(json.loads(json.dumps(s.to_dict())))
    _assert_same(s, back)
    with pytest.raises(ValueError, match="unknown key"):
        Scenario.from_dict({**s.to_dict(), "extra": 1})


def test_control_dt_override_works():
    import uav_attitude_env

    s = make_scenario("paper2022", control_dt=0.001)
    assert s.control_dt == 0.001 and s.num_steps == 30000
    env = uav_attitude_env.parallel_env("paper2022", control_dt=0.001)
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, infos = env.step({a: np.zeros(3, np.float32) for a in env.agents})
    assert infos["follower_0"]["t"] == pytest.approx(0.005)


def test_num_followers_override_and_quadrotor_scale():
    for name in NAMES:
        s = make_scenario(name, num_followers=6)
        assert s.num_followers == 6 and s.inertia.shape == (6, 3, 3)
        graph.validate_graph(s.adjacency, s.pinning)
    q = make_scenario("quadrotor")
    lam = np.linalg.eigvalsh(q.inertia)
    assert np.all((lam > 1e-6) & (lam < 1e-4))  # Crazyflie class, ~1e-5 kg·m²
    assert np.all(q.torque_limit < 0.1) and np.all(q.torque_limit > 1e-3)


def test_nominal_model_hides_truth():
    s = make_scenario("paper2022")
    nm = s.nominal()
    assert isinstance(nm, NominalModel)
    names = {f.name for f in dataclasses.fields(nm)}
    assert "inertia" not in names and "disturbance" not in names
    np.testing.assert_array_equal(nm.nominal_inertia, s.nominal_inertia)


def test_scenario_arrays_are_read_only():
    s = make_scenario("paper2022")
    with pytest.raises(ValueError):
        s.inertia[0, 0, 0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.control_dt = 0.1
