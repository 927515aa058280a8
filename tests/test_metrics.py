"""Metrics against synthetic trajectories with closed-form answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uav_attitude_env import metrics as M
from uav_attitude_env.rollout import Trajectory
from uav_attitude_env.scenario import make_scenario


def _quat_about_z(theta_deg):
    """Scalar-last unit quaternions of rotations by theta about z (any shape)."""
    h = np.deg2rad(np.asarray(theta_deg, dtype=float)) / 2
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)


def synthetic_traj(theta, dt, torque=None, saturated=None, dm_true=None, dm_hat=None,
                   terminated=False, horizon=None):
    """A Trajectory whose follower i is rotated by theta[:, i] (deg) about z, leader identity."""
    theta = np.asarray(theta, dtype=float)
    K, n = theta.shape
    T = K - 1
    scen = make_scenario("paper2022", num_followers=n, control_dt=dt,
                         horizon=horizon if horizon is not None else T * dt)
    z3 = np.zeros((T, n, 3))
    return Trajectory(
        seed=0, scenario=scen, t=np.arange(K) * dt, attitude=_quat_about_z(theta),
        angular_velocity=np.zeros((K, n, 3)), attitude_error_deg=theta,
        observations=np.zeros((K, n, 21), np.float32), actions=np.zeros((T, n, 3), np.float32),
        torque=z3 if torque is None else torque, rewards=np.zeros((T, n)),
        lumped_disturbance=z3 if dm_true is None else dm_true, disturbance=z3,
        saturated=np.zeros((T, n), bool) if saturated is None else saturated,
        terms={}, terminated=terminated, truncated=not terminated,
        leader_attitude=np.tile([0.0, 0, 0, 1], (K, 1)),
        internals={} if dm_hat is None else {"dM_hat": dm_hat},
    )


TH0, LAM, DT, TEND = 60.0, 1.5, 1e-3, 10.0


@pytest.fixture(scope="module")
def decay():
    t = np.arange(round(TEND / DT) + 1) * DT
    theta = TH0 * np.exp(-LAM * t)
    return t, theta


def test_settling_time_exponential_decay(decay):
    t, theta = decay
    # θ0 e^{-λ t} = thr  ⇔  t = ln(θ0/thr)/λ
    assert M.settling_time(t, theta[:, None], 1.0) == pytest.approx(np.log(TH0) / LAM, abs=1e-6)
    # on ‖q̃‖ = sin(θ/2): threshold 0.01 ⇔ θ* = 2 asin(0.01)
    qn = np.sin(np.deg2rad(theta) / 2)
    th_star = np.rad2deg(2 * np.arcsin(0.01))
    assert M.settling_time(t, qn, 0.01) == pytest.approx(np.log(TH0 / th_star) / LAM, abs=1e-5)


def test_settling_time_all_followers_and_censoring(decay):
    t, _ = decay
    lams = np.array([1.0, 2.0, 3.0])
    theta = TH0 * np.exp(-np.outer(t, lams))
    assert M.settling_time(t, theta, 1.0) == pytest.approx(np.log(TH0) / lams.min(), abs=1e-6)
    assert M.settling_time(t, np.full((len(t), 2), 0.5), 1.0) == 0.0
    assert M.settling_time(t, np.full((len(t), 2), 2.0), 1.0) == pytest.approx(t[-1])


def test_iae_itae_closed_form(decay):
    t, theta = decay
    e = np.exp(-LAM * TEND)
    iae = TH0 / LAM * (1 - e)
    itae = TH0 / LAM**2 * (1 - e * (1 + LAM * TEND))
    two = np.stack([theta, 2 * theta], axis=1)  # mean over followers: 1.5×
    assert M.iae(t, theta[:, None]) == pytest.approx(iae, rel=1e-6)
    assert M.itae(t, theta[:, None]) == pytest.approx(itae, rel=1e-6)
    assert M.iae(t, two) == pytest.approx(1.5 * iae, rel=1e-6)
    assert M.itae(t, two) == pytest.approx(1.5 * itae, rel=1e-6)


def test_episode_metrics_on_decay(decay):
    t, theta = decay
    traj = synthetic_traj(theta[:, None], DT)
    m = M.episode_metrics(traj)
    th_star = np.rad2deg(2 * np.arcsin(0.01))
    assert m["settling_time"] == pytest.approx(np.log(TH0 / th_star) / LAM, abs=1e-5)
    assert m["settling_time_deg"] == pytest.approx(np.log(TH0) / LAM, abs=1e-5)
    assert m["iae"] == pytest.approx(TH0 / LAM * (1 - np.exp(-LAM * TEND)), rel=1e-6)
    # steady window: last min(10, 10/2) = 5 s → max at t = 5 s
    assert m["steady_state_error_deg"] == pytest.approx(TH0 * np.exp(-LAM * 5.0), rel=1e-6)
    assert m["steady_state_error_q"] == pytest.approx(
        np.sin(np.deg2rad(TH0 * np.exp(-LAM * 5.0)) / 2), rel=1e-6)
    # success window 5 s: error at 5 s is 60 e^{-7.5} ≈ 0.033° < 1°
    assert m["success"] == 1.0 and m["settled"] == 1.0 and m["diverged"] == 0.0
    assert m["final_error_deg"] == pytest.approx(TH0 * np.exp(-LAM * TEND))
    assert "observer_error" not in m


def test_success_fails_on_late_excursion(decay):
    t, theta = decay
    th = theta.copy()
    th[np.searchsorted(t, TEND - 1.0)] = 1.5
    assert M.success(t, th[:, None], diverged=False) == 0.0
    assert M.success(t, theta[:, None], diverged=True) == 0.0
    # an excursion before the final window does not matter
    th = theta.copy()
    th[np.searchsorted(t, 4.0)] = 5.0
    assert M.success(t, th[:, None], diverged=False) == 1.0


def test_final_window():
    t = np.arange(0, 30.001, 0.5)
    assert t[M.final_window(t, 10.0)].min() == pytest.approx(20.0)
    t = np.arange(0, 4.001, 0.5)  # shorter than 2·window: last half
    assert t[M.final_window(t, 10.0)].min() == pytest.approx(2.0)


def test_torque_metrics_constant():
    T, n, dt = 500, 3, 0.01
    c = np.array([3.0, -4.0, 12.0])  # ‖c‖ = 13
    u = np.broadcast_to(c, (T, n, 3)).copy()
    u[:, 1] *= 0.5
    assert M.peak_torque(u) == pytest.approx(12.0)  # largest |component|
    # mean over followers of Σ‖u‖²Δt = T Δt (169 + 169/4 + 169)/3
    assert M.control_energy(u, dt) == pytest.approx(T * dt * 169 * 2.25 / 3)
    assert M.chatter_index(u, dt) == pytest.approx(0.0, abs=1e-12)


def test_chatter_index_sinusoid_and_ramp():
    dt, A = 1e-3, 0.7
    m = 101  # round(0.1/1e-3) = 100 → odd: 101 samples
    T = 30_000
    tk = np.arange(T) * dt
    sig = A * np.sin(2 * np.pi * tk / (m * dt))  # its m-sample average is exactly 0
    u = np.zeros((T, 2, 3))
    u[:, 0, 0] = sig
    u[:, 1, 2] = sig
    # RMS over all axes and followers: only 2 of 6 channels carry A/√2
    expected = A / np.sqrt(2) * np.sqrt(2 / 6)
    assert M.chatter_index(u, dt, window=10.0, average=0.1) == pytest.approx(expected, rel=2e-3)
    ramp = np.broadcast_to((1.0 + 2.0 * tk)[:, None, None], (T, 2, 3))
    assert M.chatter_index(ramp, dt) == pytest.approx(0.0, abs=1e-9)


def test_saturation_fraction():
    s = np.zeros((100, 4), bool)
    s[:10, 0] = True
    s[:30, 3] = True
    assert M.saturation_fraction(s) == pytest.approx(40 / 400)


def test_relative_angle_matches_scipy():
    rng = np.random.default_rng(0)
    a = Rotation.random(200, random_state=1)
    b = Rotation.random(200, random_state=2)
    qa, qb = a.as_quat(), b.as_quat()
    qb[rng.random(200) < 0.5] *= -1  # double cover must not matter
    ref = np.rad2deg((a.inv() * b).magnitude())
    assert np.allclose(M.relative_angle_deg(qa, qb), ref, atol=1e-9)
    # well conditioned near zero
    tiny = Rotation.from_rotvec([1e-7, 0, 0])
    assert M.relative_angle_deg(a[0].as_quat(), (a[0] * tiny).as_quat()) == pytest.approx(
        np.rad2deg(1e-7), rel=1e-6)


def test_consensus_error_constant_offsets():
    angles = np.array([10.0, 20.0, 50.0])  # same axis: pairwise |a_i − a_j| = 10, 40, 30
    K = 11
    Q = _quat_about_z(np.broadcast_to(angles, (K, 3)))
    t = np.arange(K) * 0.1
    assert M.consensus_error(t, Q) == pytest.approx((10 + 40 + 30) / 3, rel=1e-9)
    assert M.consensus_error(t, Q[:, :1]) == 0.0


def _consensus_naive(t, Q):
    """The definition pair by pair: θ_ij of every i < j from relative_angle_deg, NaN → 180°
    (pairs stacked pair-major, as consensus_error lays them out, so that the mean over
    pairs adds in the same order and the two agree to the bit)."""
    n = Q.shape[1]
    th = np.stack([M.relative_angle_deg(Q[:, i], Q[:, j])
                   for i in range(n) for j in range(i + 1, n)], axis=0).T
    pair = np.where(np.isfinite(th), th, 180.0).mean(axis=1)
    return float(np.trapezoid(pair, t) / (t[-1] - t[0]))


@pytest.mark.parametrize("n", [2, 3, 7, 16])
def test_consensus_error_matches_pairwise_loop_bit_for_bit(n):
    rng = np.random.default_rng(n)
    K = 301
    Q = Rotation.random(K * n, random_state=n).as_quat().reshape(K, n, 4)
    Q[rng.random((K, n)) < 0.5] *= -1  # both hemispheres
    Q[K // 2:] = Q[K // 2:, :1] * (1 + 1e-12 * rng.standard_normal((K - K // 2, n, 4)))  # near 0
    Q[7, 0] = np.nan  # a non-finite sample counts as 180°
    t = np.arange(K) * 0.01
    assert M.consensus_error(t, Q) == _consensus_naive(t, Q)
    # a non-contiguous view gives the same
    assert M.consensus_error(t[::2], Q[::2]) == _consensus_naive(t[::2], Q[::2])
    # and the plain broadcast form over all pairs at once (what results/ were made with)
    i, j = np.triu_indices(n, k=1)
    pair = M._clean_angle(M.relative_angle_deg(Q[:, i], Q[:, j])).mean(axis=1)
    assert M.consensus_error(t, Q) == float(np.trapezoid(pair, t) / (t[-1] - t[0]))


def test_observer_error_after_transient():
    T, n, dt = 1000, 2, 0.01
    tk = np.arange(T) * dt
    true = np.ones((T, n, 3))
    est = true - 0.05
    est[tk <= 2.0] = 100.0  # transient excluded
    assert M.observer_error(tk, true, est, after=2.0) == pytest.approx(0.05)
    theta = np.full((T + 1, n), 0.1)
    m = M.episode_metrics(synthetic_traj(theta, dt, dm_true=true, dm_hat=est))
    assert m["observer_error"] == pytest.approx(0.05)


def test_divergence_is_charged_to_the_horizon():
    dt, H, c = 0.01, 10.0, 30.0
    K = 401  # terminated at t = 4 s
    theta = np.full((K, 2), c)
    traj = synthetic_traj(theta, dt, terminated=True, horizon=H)
    m = M.episode_metrics(traj)
    te = (K - 1) * dt
    assert m["iae"] == pytest.approx(c * te + 180 * (H - te), rel=1e-9)
    assert m["itae"] == pytest.approx(c * te**2 / 2 + 180 * (H**2 - te**2) / 2, rel=1e-9)
    assert m["success"] == 0.0 and m["diverged"] == 1.0 and m["settling_time"] == H


def test_unknown_metric_param_is_named():
    theta = np.zeros((11, 1))
    with pytest.raises(ValueError, match="bogus"):
        M.episode_metrics(synthetic_traj(theta, 0.1), {"bogus": 1.0})


# ---------------------------------------------------------------------- control quality
@pytest.mark.parametrize("f0", [0.5, 3.0, 12.5])
def test_smoothness_of_a_pure_sinusoid_is_its_frequency(f0):
    dt, T = 0.01, 400  # 4 s: whole periods of every f0
    t = np.arange(T) * dt
    u = np.zeros((T, 2, 3))
    u[:, 0, 1] = 7.0 * np.sin(2 * np.pi * f0 * t + 0.3)
    u[:, 1, 2] = 0.2 * np.cos(2 * np.pi * f0 * t)
    assert M.smoothness(u, dt) == pytest.approx(f0, rel=1e-9)


def test_smoothness_of_a_constant_is_zero_and_a_mix_is_amplitude_weighted():
    dt, T = 0.01, 400
    t = np.arange(T) * dt
    assert M.smoothness(np.full((T, 3, 3), 4.2), dt) == pytest.approx(0.0, abs=1e-12)
    assert M.smoothness(np.zeros((T, 1, 3)), dt) == 0.0
    u = np.zeros((T, 1, 3))
    u[:, 0, 0] = 3.0 * np.sin(2 * np.pi * 1.0 * t) + 1.0 * np.sin(2 * np.pi * 10.0 * t)
    # rfft amplitudes are A·T/2 at each bin: weighted mean (3·1 + 1·10) / (3 + 1)
    assert M.smoothness(u, dt) == pytest.approx(13.0 / 4.0, rel=1e-9)
    # the limit: a ±1 alternation at the Nyquist frequency f_s / 2
    u[:, 0, 0] = np.where(np.arange(T) % 2 == 0, 1.0, -1.0)
    assert M.smoothness(u, dt) == pytest.approx(50.0)


def test_torque_variation_closed_forms():
    T = 50
    u = np.zeros((T, 2, 3))
    u[:, 0, 0] = np.where((np.arange(T) // 10) % 2 == 0, 2.0, -2.0)  # switches 4 times
    # follower 1: a ramp on two axes, ‖Δu‖ = √2·0.1 per step
    u[:, 1, 1] = u[:, 1, 2] = 0.1 * np.arange(T)
    assert M.torque_variation(u) == pytest.approx((4 * 4.0 + (T - 1) * 0.1 * np.sqrt(2)) / 2)
    assert M.torque_variation(np.full((T, 3, 3), 9.0)) == 0.0


def test_state_and_effort_cost_closed_forms():
    dt, T = 0.01, 1000
    t = np.arange(T + 1) * dt
    theta = np.column_stack([np.full(T + 1, 10.0), 20.0 * np.exp(-t)])  # deg
    a, b = np.deg2rad(10.0), np.deg2rad(20.0)
    exact = (a**2 * 10.0 + b**2 * (1 - np.exp(-20.0)) / 2) / 2
    assert M.state_cost(t, theta) == pytest.approx(exact, rel=1e-5)
    # diverged at t = 10 s of a 15 s horizon: π² per remaining second
    assert M.state_cost(t, theta, horizon=15.0) == pytest.approx(exact + 5 * np.pi**2, rel=1e-5)
    u = np.zeros((T, 2, 3))
    u[:, 0, 0] = 50.0  # half of the 100 N·m limit on one axis, 10 s
    u[:, 1, :] = [10.0, 20.0, 5.0]  # a 20 N·m limit on axis 1
    lim = np.array([100.0, 20.0, 100.0])
    want = (0.25 * 10.0 + (0.01 + 1.0 + 0.0025) * 10.0) / 2
    assert M.effort_cost(u, dt, lim) == pytest.approx(want)


def test_episode_metrics_have_the_control_quality_fields():
    dt, T = 0.01, 200
    th = np.tile(np.linspace(30, 0, T + 1)[:, None], (1, 2))
    u = np.zeros((T, 2, 3))
    u[:, :, 0] = 5.0 * np.sin(2 * np.pi * 2.0 * np.arange(T) * dt)[:, None]
    m = M.episode_metrics(synthetic_traj(th, dt, torque=u))
    assert m["smoothness"] == pytest.approx(2.0)
    assert m["effort_cost"] == pytest.approx(M.control_energy(u, dt) / 100.0**2)
    assert m["state_cost"] == pytest.approx(M.state_cost(np.arange(T + 1) * dt, th))
    assert set(m) <= set(M.METRIC_INFO)
