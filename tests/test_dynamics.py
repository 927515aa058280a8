"""Numerical oracles for the truth dynamics, the leader kinematics and the disturbance models.

References are independent of the code under test: conservation laws, closed forms, SciPy's
``solve_ivp`` and docs/spec.md §B.1 / §B.5 formulas written out here.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uav_attitude_env import dynamics as dyn
from uav_attitude_env import quaternion as quat
from uav_attitude_env import simulator as sim
from uav_attitude_env.disturbances import (
    DisturbanceModel,
    constant_disturbance,
    no_disturbance,
    paper_disturbance,
    random_sinusoid_disturbance,
)
from uav_attitude_env.scenario import LeaderReference, list_scenarios, make_scenario
from uav_attitude_env.task import DEFAULT_TASK

ZERO = dyn.SinusoidParams(np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)), np.zeros(3))
# Full, non-diagonal symmetric inertia: the paper's J_1 of eq. (28) (kg·m²)
J_FULL = np.array([[20, 2, 0.5], [2, 22, 0.9], [0.5, 0.9, 30]], float)
Q0 = quat.normalize(np.array([0.1, 0.2, -0.3, 0.9]))


def _params(model: DisturbanceModel) -> dyn.SinusoidParams:
    return dyn.SinusoidParams(*model.scaled())


def _params1(model: DisturbanceModel) -> dyn.SinusoidParams:
    """Parameters of follower 0 alone, for an unbatched single body."""
    return dyn.SinusoidParams(*(a[0] for a in model.scaled()))


def _spec_paper_d(t):
    """docs/spec.md §B.1, d_1..d_4 (N·m) at times t: shape (len(t), 4, 3)."""
    t = np.asarray(t, float)[:, None]
    s10, c10 = np.sin(np.pi * t / 10), np.cos(np.pi * t / 10)
    c5 = np.cos(np.pi * t / 5)
    s6, c6 = np.sin(np.pi * t / 6), np.cos(np.pi * t / 6)
    d1 = np.concatenate([0.5 * s10, -0.6 * c5, 0.8 * s6], 1)
    d2 = np.concatenate([0.5 * c10, -0.6 * c5, -0.8 * s6], 1)
    d3 = np.concatenate([0.5 * s10, -0.6 * c5, 0.8 * c6], 1)
    d4 = np.concatenate([0.5 * c10, -0.6 * c5, 0.8 * s6], 1)
    return np.stack([d1, d2, d3, d4], 1)


# ------------------------------------------------------------------ conservation laws
def test_torque_free_conserves_inertial_momentum_and_energy():
    """Torque-free tumble of a full, non-diagonal inertia: 300 s at h = 0.01 s (30 000 RK4 steps).

    Reached on this machine: relative drift of the inertial angular momentum ≈ 8e-11 and of
    the kinetic energy ≈ 1e-12; asserted with margin at 1e-9 and 1e-10.
    """
    w0 = np.array([0.6, -0.4, 0.9])  # not a principal axis: a genuine tumble
    assert np.linalg.norm(np.cross(w0, J_FULL @ w0)) > 1.0
    H0 = dyn.angular_momentum_inertial(Q0, w0, J_FULL)
    E0 = dyn.kinetic_energy(w0, J_FULL)
    q, w = Q0, w0
    dH = dE = 0.0
    moved = 0.0
    for _ in range(300):
        q, w = dyn.follower_step(q, w, np.zeros(3), J_FULL, 0.0, 1.0, 100, ZERO)
        dH = max(dH, np.linalg.norm(dyn.angular_momentum_inertial(q, w, J_FULL) - H0)
                 / np.linalg.norm(H0))
        dE = max(dE, abs(dyn.kinetic_energy(w, J_FULL) - E0) / E0)
        moved = max(moved, np.linalg.norm(w - w0))
        assert abs(np.linalg.norm(q) - 1.0) < 1e-14  # renormalised every step
    assert moved > 0.1  # the body rate really does change (not a trivial spin)
    assert dH < 1e-9, f"angular momentum drift {dH:.2e}"
    assert dE < 1e-10, f"kinetic energy drift {dE:.2e}"
    # the body-frame momentum is not conserved, only the inertial one: check the test is sharp
    assert np.linalg.norm(J_FULL @ w - J_FULL @ w0) > 0.1


def test_angular_momentum_helper_matches_scipy():
    from scipy.spatial.transform import Rotation

    w = np.array([0.3, -0.2, 0.5])
    ref = Rotation.from_quat(Q0).apply(J_FULL @ w)
    np.testing.assert_allclose(dyn.angular_momentum_inertial(Q0, w, J_FULL), ref, atol=1e-13)
    assert dyn.kinetic_energy(w, J_FULL) == pytest.approx(0.5 * w @ J_FULL @ w, rel=1e-15)


# ------------------------------------------------------------------ RK4 order
def test_rk4_order_of_convergence():
    """Global error at T = 2 s with h, h/2, h/4, h/8 against h/256: slope ≈ 4."""
    dist = _params1(paper_disturbance(1, scale=20.0))  # time-dependent forcing inside the stages
    w0 = np.array([1.5, -1.0, 2.0])
    u = np.array([3.0, -2.0, 1.0])
    T = 2.0

    def run(n):
        return dyn.follower_step(Q0, w0, u, J_FULL, 0.0, T, n, dist)

    qr, wr = run(20 * 256)
    errs = []
    for n in (20, 40, 80, 160):
        q, w = run(n)
        errs.append(np.linalg.norm(q - qr) + np.linalg.norm(w - wr))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] > 1e-13  # still above round-off, so the slopes mean something
    assert np.all((orders > 3.7) & (orders < 4.3)), f"errors {errs}, orders {orders}"


# ------------------------------------------------------------------ closed forms
@pytest.mark.parametrize("axis", [np.array([0.0, 0, 1]), np.array([1.0, 2, -2]) / 3])
def test_constant_rate_unit_inertia_any_axis(axis):
    """J = I: ω × Jω = 0, so ω is constant and Q(t) = Q0 ⊙ exp(ω t / 2) for any axis."""
    w = 0.7 * axis
    q, wt = Q0, w
    for k in range(1, 501):
        q, wt = dyn.follower_step(q, wt, np.zeros(3), np.eye(3), 0.0, 0.01, 1, ZERO)
        if k % 100 == 0:
            ref = quat.multiply(Q0, quat.exp_rotvec(w * 0.01 * k))
            assert quat.error_angle(ref, q) < 1e-11
    np.testing.assert_allclose(wt, w, atol=1e-15)


def test_constant_rate_symmetric_body_and_principal_axis_spin():
    # symmetric body, spin about its symmetry axis
    Jsym = np.diag([10.0, 10.0, 25.0])
    w = np.array([0.0, 0.0, 1.3])
    q, wt = dyn.follower_step(Q0, w, np.zeros(3), Jsym, 0.0, 20.0, 2000, ZERO)
    # RK4 truncation for ω·h = 0.013 over 2000 steps: ≈ 4e-10 rad reached
    assert quat.error_angle(quat.multiply(Q0, quat.exp_rotvec(w * 20.0)), q) < 2e-9
    np.testing.assert_allclose(wt, w, atol=1e-13)
    # full non-diagonal inertia, spin about a principal axis (eigenvector)
    lam, V = np.linalg.eigh(J_FULL)
    for k in range(3):
        w = 0.8 * V[:, k]
        q, wt = dyn.follower_step(Q0, w, np.zeros(3), J_FULL, 0.0, 10.0, 1000, ZERO)
        assert quat.error_angle(quat.multiply(Q0, quat.exp_rotvec(w * 10.0)), q) < 1e-9
        np.testing.assert_allclose(wt, w, atol=1e-10)


def test_constant_torque_from_rest_about_principal_axis():
    """u along a principal axis from rest: ω = (u/λ) t, angle = u t² / (2λ)."""
    lam, V = np.linalg.eigh(J_FULL)
    u = 2.0 * V[:, 1]
    q, w = dyn.follower_step(Q0, np.zeros(3), u, J_FULL, 0.0, 3.0, 300, ZERO)
    np.testing.assert_allclose(w, u / lam[1] * 3.0, atol=1e-12)
    ref = quat.multiply(Q0, quat.exp_rotvec(u / lam[1] * 9.0 / 2))
    assert quat.error_angle(ref, q) < 1e-12


def test_follower_step_batches_and_does_not_modify_inputs():
    rng = np.random.default_rng(0)
    Q = quat.normalize(rng.normal(size=(2, 3, 4)))
    W = rng.normal(size=(2, 3, 3))
    U = rng.normal(size=(2, 3, 3))
    Qc, Wc = Q.copy(), W.copy()
    qb, wb = dyn.follower_step(Q, W, U, J_FULL, 0.5, 0.1, 3, ZERO)
    np.testing.assert_array_equal(Q, Qc)
    np.testing.assert_array_equal(W, Wc)
    for i in range(2):
        for j in range(3):
            q1, w1 = dyn.follower_step(Q[i, j], W[i, j], U[i, j], J_FULL, 0.5, 0.1, 3, ZERO)
            np.testing.assert_allclose(qb[i, j], q1, atol=1e-15)
            np.testing.assert_allclose(wb[i, j], w1, atol=1e-15)


# ------------------------------------------------------------------ default substeps
def _episode(scen, Q0_, W0_, policy):
    p = sim.episode_params([scen])
    s = sim.initial_state([scen], Q0_[None], W0_[None])
    lim = scen.torque_limit
    Jn = np.mean(np.linalg.eigvalsh(scen.nominal_inertia))
    wn = 2.0 if scen.name != "quadrotor" else 25.0  # closed-loop bandwidth, rad/s
    max_w = 0.0
    for _ in range(scen.num_steps):
        if policy == "pd":  # simple quaternion PD on the leader error, held over the step
            wd, _ = sim.leader_rates(p, s.t)
            e = quat.error(s.Qd[0], s.Q[0])
            we = s.W[0] - quat.rotate(e, wd[0])
            u = -Jn * (2 * wn**2 * e[:, :3] + 1.4 * wn * we)
        else:  # fixed open-loop sinusoidal torques at 3 % of the limit
            f = np.array([0.7, 1.1, 1.3]) * (10.0 if "quadrotor" in scen.name else 1.0)
            u = 0.03 * lim * np.sin(f * s.t[0] + np.arange(scen.num_followers)[:, None])
        s, _ = sim.step(p, s, np.clip(u, -lim, lim)[None])
        max_w = max(max_w, np.abs(s.W).max())
    return s, max_w


@pytest.mark.parametrize("name", list_scenarios())
@pytest.mark.parametrize("policy", ["pd", "sinusoid"])
def test_default_substeps_within_1e6_rad_of_10x_finer(name, policy):
    """Issue 2 §1: over a whole episode the default physics_substeps agree with 10× finer
    steps to < 1e-6 rad in attitude.

    Reached: ≤ 1e-10 rad for every scenario here (PD ≈ 1e-13, sinusoids 1e-12 to 5e-10).
    Caveat (not asserted): a body tumbling close to ``max_rate`` (10 rad/s) for the whole
    30 s of paper2022 accumulates ≈ 1.5e-5 rad at substeps = 1 (≈ 9e-7 at 2).
    """
    rng = np.random.default_rng(0)
    scen = make_scenario(name).sample(rng)
    Q0_, W0_ = scen.initial_state.sample(rng, scen.num_followers)
    a, max_w = _episode(scen, Q0_, W0_, policy)
    fine = scen.replace(physics_substeps=10 * scen.physics_substeps)
    b, _ = _episode(fine, Q0_, W0_, policy)
    assert max_w < scen.max_rate  # a valid (non-diverged) episode
    assert a.k[0] == scen.num_steps and a.t[0] == pytest.approx(scen.horizon)
    err = quat.error_angle(a.Q[0], b.Q[0]).max()
    assert err < 1e-6, f"{name}/{policy}: substeps={scen.physics_substeps} differs by {err:.2e} rad"


# ------------------------------------------------------------------ leader
def test_leader_rk4_matches_solve_ivp():
    lead = LeaderReference.paper_time_varying()
    rate = lead.params()

    def rhs(t, q):
        wd, _ = dyn.leader_rates(rate, t)
        return 0.5 * quat.multiply(q, np.concatenate([wd, [0.0]]))

    ts = np.arange(0, 3001) * 0.01
    ref = solve_ivp(rhs, (0, 30), lead.initial_attitude, method="DOP853", t_eval=ts[::100],
                    rtol=1e-12, atol=1e-13).y.T
    q = lead.initial_attitude
    worst = 0.0
    for k in range(3000):
        q = dyn.leader_step(q, ts[k], 0.01, 1, rate)
        if (k + 1) % 100 == 0:
            worst = max(worst, quat.error_angle(ref[(k + 1) // 100], q))
    assert worst < 1e-10, worst  # reached ≈ 1.5e-12 rad over 30 s at h = 0.01 s
    assert quat.error_angle(lead.initial_attitude, q) > 0.5  # the leader did move
    # the analytic ω̇_d is the derivative of ω_d
    t = np.linspace(0, 30, 13)
    h = 1e-5
    fd = (dyn.leader_rates(rate, t + h)[0] - dyn.leader_rates(rate, t - h)[0]) / (2 * h)
    np.testing.assert_allclose(dyn.leader_rates(rate, t)[1], fd, atol=1e-9)


def test_constant_leader_stays_put():
    lead = LeaderReference.constant(quat.exp_rotvec([0.3, -0.2, 0.1]))
    q = dyn.leader_step(lead.initial_attitude, 0.0, 30.0, 3000, lead.params())
    np.testing.assert_allclose(q, lead.initial_attitude, atol=1e-15)


# ------------------------------------------------------------------ lumped disturbance
def test_lumped_disturbance_is_d_when_model_is_exact():
    rng = np.random.default_rng(1)
    w, u, d = rng.normal(size=(3, 5, 3))
    J = np.broadcast_to(J_FULL, (5, 3, 3))
    np.testing.assert_allclose(dyn.lumped_disturbance(w, u, d, J, J), d, atol=1e-13)


def test_lumped_disturbance_identity_along_trajectory():
    """docs/spec.md §B.5: J* ω̃̇ = f + u + ΔM with f = −ω×J*ω + J*[ω̃×(Rω_d) − Rω̇_d], checked by a
    central finite difference of ω̃ along the true (J ≠ J*) trajectory, time-varying leader."""
    Js = 20.0 * np.eye(3)
    lead = LeaderReference.paper_time_varying().params()
    dist = _params1(paper_disturbance(1))
    u = np.array([2.0, -3.0, 1.5])
    q, w = Q0, np.array([0.4, -0.3, 0.2])
    qd = quat.IDENTITY.copy()
    h = 1e-3

    def w_tilde(q_, w_, qd_, t_):
        wd, _ = dyn.leader_rates(lead, t_)
        return w_ - quat.rotate(quat.error(qd_, q_), wd)

    worst = 0.0
    t = 0.0
    for _ in range(5):
        qp, wp = dyn.follower_step(q, w, u, J_FULL, t, h, 1, dist)
        qm, wm = dyn.follower_step(q, w, u, J_FULL, t, -h, 1, dist)
        qdp = dyn.leader_step(qd, t, h, 1, lead)
        qdm = dyn.leader_step(qd, t, -h, 1, lead)
        dwt = (w_tilde(qp, wp, qdp, t + h) - w_tilde(qm, wm, qdm, t - h)) / (2 * h)
        e = quat.error(qd, q)
        R = quat.rotation_matrix(e)
        wd, wdd = dyn.leader_rates(lead, t)
        wt = w - R @ wd
        f = -np.cross(w, Js @ w) + Js @ (np.cross(wt, R @ wd) - R @ wdd)
        d = dyn.disturbance_torque(dist, t)
        dM = dyn.lumped_disturbance(w, u, d, J_FULL, Js)
        worst = max(worst, np.max(np.abs(Js @ dwt - (f + u + dM))))
        # the paper's eq. (13) misses −ΔJ ω̃̇ (erratum E20): the exact ΔM is not just d
        assert np.max(np.abs(dM - d)) > 0.1
        q, w = dyn.follower_step(q, w, u, J_FULL, t, 0.5, 50, dist)
        qd = dyn.leader_step(qd, t, 0.5, 50, lead)
        t += 0.5
    # O(h²) finite-difference error on a signal of scale ~10; reached ≈ 4e-7 N·m
    assert worst < 1e-5, worst


# ------------------------------------------------------------------ disturbance models
def test_paper_disturbance_matches_spec_formulas():
    t = np.linspace(0, 30, 61)
    d = dyn.disturbance_torque(_params(paper_disturbance(4)), t[:, None])
    assert d.shape == (61, 4, 3)
    np.testing.assert_allclose(d, _spec_paper_d(t), atol=1e-14)


def test_paper_disturbance_repeats_cyclically_and_scales():
    t = np.linspace(0, 10, 11)[:, None]
    d4 = dyn.disturbance_torque(_params(paper_disturbance(4)), t)
    d6 = dyn.disturbance_torque(_params(paper_disturbance(6)), t)
    np.testing.assert_allclose(d6[:, :4], d4, atol=0)
    np.testing.assert_allclose(d6[:, 4:], d4[:, :2], atol=0)
    d4s = dyn.disturbance_torque(_params(paper_disturbance(4, scale=2.5)), t)
    np.testing.assert_allclose(d4s, 2.5 * d4, atol=1e-14)
    dz = dyn.disturbance_torque(_params(paper_disturbance(4, scale=0.0)), t)
    np.testing.assert_array_equal(dz, 0.0)


def test_constant_and_none_disturbance():
    b = np.array([[0.1, -0.2, 0.3], [1.0, 0.0, -1.0]])
    t = np.linspace(0, 5, 6)[:, None]
    d = dyn.disturbance_torque(_params(constant_disturbance(b, scale=3.0)), t)
    np.testing.assert_allclose(d, np.broadcast_to(3.0 * b, (6, 2, 3)), atol=1e-15)
    d0 = dyn.disturbance_torque(_params(no_disturbance(5)), t)
    assert d0.shape == (6, 5, 3)
    np.testing.assert_array_equal(d0, 0.0)
    with pytest.raises(ValueError, match="bias"):
        constant_disturbance(np.zeros(3))


@pytest.mark.parametrize("n", [1, 4, 9])
def test_random_disturbance_seeded_reproducible_any_n(n):
    m1 = random_sinusoid_disturbance(np.random.default_rng(3), n, n_terms=4, max_amplitude=0.8,
                                     frequency_range=(0.2, 2.0), max_bias=0.1)
    m2 = random_sinusoid_disturbance(np.random.default_rng(3), n, n_terms=4, max_amplitude=0.8,
                                     frequency_range=(0.2, 2.0), max_bias=0.1)
    m3 = random_sinusoid_disturbance(np.random.default_rng(4), n, n_terms=4, max_amplitude=0.8,
                                     frequency_range=(0.2, 2.0), max_bias=0.1)
    assert m1.num_followers == n and m1.amplitude.shape == (n, 3, 4)
    for f in ("amplitude", "frequency", "phase", "bias"):
        np.testing.assert_array_equal(getattr(m1, f), getattr(m2, f))
    assert not np.array_equal(m1.amplitude, m3.amplitude)
    assert np.all(np.abs(m1.amplitude) <= 0.8 / 2 + 1e-15)  # U(−a, a)/√K with K = 4
    assert np.all((m1.frequency >= 0.2) & (m1.frequency <= 2.0))
    assert np.all(np.abs(m1.bias) <= 0.1)
    # evaluated torque: independent sum of sinusoids
    t = np.linspace(0, 20, 41)
    d = dyn.disturbance_torque(_params(m1), t[:, None])
    ref = m1.bias[None] + np.sum(
        m1.amplitude[None] * np.sin(m1.frequency[None] * t[:, None, None, None] + m1.phase[None]),
        axis=-1)
    np.testing.assert_allclose(d, ref, atol=1e-14)
    # scale multiplies amplitudes and bias
    ms = DisturbanceModel(**{**m1.to_dict(), "scale": 0.5})
    np.testing.assert_allclose(dyn.disturbance_torque(_params(ms), t[:, None]), 0.5 * d,
                               atol=1e-14)


def test_disturbance_model_validation():
    z = np.zeros((2, 3, 1))
    with pytest.raises(ValueError, match="amplitude"):
        DisturbanceModel("x", np.zeros((2, 2, 1)), np.zeros((2, 2, 1)), np.zeros((2, 2, 1)),
                         np.zeros((2, 3)))
    with pytest.raises(ValueError, match="frequency"):
        DisturbanceModel("x", z, np.zeros((2, 3, 2)), z, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="bias"):
        DisturbanceModel("x", z, z, z, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="phase"):
        DisturbanceModel("x", z, z, np.full((2, 3, 1), np.nan), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="scale"):
        DisturbanceModel("x", z, z, z, np.zeros((2, 3)), scale=-1.0)
    with pytest.raises(ValueError, match="noise_std"):
        DisturbanceModel("x", z, z, z, np.zeros((2, 3)), noise_std=float("inf"))
    with pytest.raises(ValueError, match="n_terms"):
        random_sinusoid_disturbance(np.random.default_rng(0), 2, n_terms=0)
    with pytest.raises(ValueError, match="frequency_range"):
        random_sinusoid_disturbance(np.random.default_rng(0), 2, frequency_range=(0.0, 1.0))
    m = paper_disturbance(4)
    back = DisturbanceModel.from_dict(m.to_dict())
    np.testing.assert_array_equal(back.phase, m.phase)


# ------------------------------------------------------------------ batched simulator
def test_simulator_batch_equals_separate_episodes():
    """B episodes of one family (different inertia, graph, disturbance, leader) in one batch
    give bit-for-bit the results of B separate runs."""
    rng = np.random.default_rng(0)
    fam = make_scenario("randomized")
    scs = [fam.sample(rng) for _ in range(3)] + [
        make_scenario("paper2022"), make_scenario("paper2022-tv")]  # leader K padding
    ics = [s.initial_state.sample(rng, 4) for s in scs]
    Q0 = np.stack([q for q, _ in ics])
    W0 = np.stack([w for _, w in ics])
    U = np.random.default_rng(1).uniform(-50, 50, (60, len(scs), 4, 3))
    p = sim.episode_params(scs)
    s = sim.initial_state(scs, Q0, W0)
    for k in range(60):
        s, r = sim.step(p, s, U[k])
    for b, sc in enumerate(scs):
        pb = sim.episode_params([sc])
        sb = sim.initial_state([sc], Q0[b:b + 1], W0[b:b + 1])
        for k in range(60):
            sb, rb = sim.step(pb, sb, U[k, b:b + 1])
        np.testing.assert_array_equal(sb.Q[0], s.Q[b])
        np.testing.assert_array_equal(sb.W[0], s.W[b])
        np.testing.assert_array_equal(sb.Qd[0], s.Qd[b])
        np.testing.assert_array_equal(rb.obs[0], r.obs[b])
        np.testing.assert_array_equal(rb.lumped[0], r.lumped[b])
    with pytest.raises(ValueError, match="cannot share a batch"):
        sim.episode_params([make_scenario("paper2022"), make_scenario("quadrotor")])


def _public_step(p, s, U):
    """``(Q, W, Q_d)`` after one step of ``p`` from ``s`` by the public, memo-free
    ``dynamics.follower_step`` and ``dynamics.leader_step``."""
    B, N = p.B, p.N
    K = p.amp.shape[-1]
    dist = dyn.SinusoidParams(p.amp.reshape(B, N, 3, K), p.freq.reshape(B, N, 3, K),
                              p.phase.reshape(B, N, 3, K), p.bias.reshape(B, N, 3))
    Q, W = dyn.follower_step(s.Q, s.W, U, p.J.reshape(B, N, 3, 3), s.t[:, None], p.control_dt,
                             p.substeps, dist, p.Jinv.reshape(B, N, 3, 3))
    rate = dyn.SinusoidParams(p.leader_amp, p.leader_freq, p.leader_phase, p.leader_offset)
    return Q, W, dyn.leader_step(s.Qd, s.t, p.control_dt, p.substeps, rate)


@pytest.mark.parametrize("substeps", [1, 2, 3])
def test_sine_memo_never_changes_a_result(substeps):
    """The sine memo of ``EpisodeParams`` (``dynamics.follower_step_rows``,
    ``dynamics.leader_step_rows``) gives bit for bit the steps computed with an empty memo,
    where every sine comes from ``np.sin``, and the states of the public ``follower_step``
    and ``leader_step``, which have no memo; also when ``replace_episodes`` swaps the
    constants of some rows while their time goes on (the memo of those rows is stale)."""
    rng = np.random.default_rng(3)
    fam = make_scenario("randomized", physics_substeps=substeps)
    scs = [fam.sample(rng) for _ in range(5)]
    new = [fam.sample(rng) for _ in range(2)]
    ics = [s.initial_state.sample(rng, 4) for s in scs]
    Q0, W0 = np.stack([q for q, _ in ics]), np.stack([w for _, w in ics])
    U = rng.uniform(-50, 50, (90, len(scs), 4, 3))
    memo, cold = sim.episode_params(scs), sim.episode_params(scs)
    s_m, s_c = sim.initial_state(scs, Q0, W0), sim.initial_state(scs, Q0, W0)
    eff = [t.name for t in DEFAULT_TASK.step_terms].index("effort")  # the env writes it
    hits, swapped = 0, False
    idx = np.array([1, 3])
    for k in range(90):
        hit = memo.memo[0] == np.repeat(s_m.t, 4)
        hits += int(hit.sum())
        if k >= 40 and not swapped and hit.reshape(-1, 4)[idx].all():
            # rows 1 and 3 get other constants mid-episode, t unchanged, where their memo
            # holds sines at this very t
            for p in (memo, cold):
                sim.replace_episodes(p, idx, new, scs[:1] + new[:1] + scs[2:3] + new[1:])
            swapped = True
        cold.memo[0][:] = cold.leader_memo[0][:] = np.nan
        ref = _public_step(memo, s_m, U[k])
        s_m, r_m = sim.step(memo, s_m, U[k])
        s_c, r_c = sim.step(cold, s_c, U[k])
        for a, b in zip((s_m.Q, s_m.W, s_m.Qd), ref):  # no memo there
            np.testing.assert_array_equal(a, b)
        for a, b in ((s_m.Q, s_c.Q), (s_m.W, s_c.W), (s_m.Qd, s_c.Qd), (r_m.obs, r_c.obs),
                     (np.delete(r_m.terms, eff, -1), np.delete(r_c.terms, eff, -1)),
                     (r_m.disturbance, r_c.disturbance),
                     (r_m.lumped, r_c.lumped)):
            np.testing.assert_array_equal(a, b)
    assert swapped and hits > 0  # the memo was used (k·dt equals (k − 1)·dt + dt on most steps)
    assert np.all(memo.leader_memo[0] == s_m.t)  # the leader's sines at the last time
