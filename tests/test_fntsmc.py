"""FNTSMC+NDO expert: unit oracles, closed-loop behaviour and structural checks.

References are closed forms (h's C¹ matching, (L+B)⁻¹ by numpy.linalg.solve), physics
(finite differences of the simulated state against J*ṡ* = x + u + ΔM), the similarity law
of rigid-body dynamics, and docs/spec.md (c)'s independent reference numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
from uav_attitude_env.baselines.common import h_fun, h_prime, sliding_terms
from uav_attitude_env.baselines.fntsmc import FNTSMC, FNTSMCGains

from uav_attitude_env import quaternion as quat
from uav_attitude_env import simulator as sim
from uav_attitude_env.disturbances import paper_disturbance
from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.graph import jacobi_spectral_radius, laplacian
from uav_attitude_env.rollout import run_episode
from uav_attitude_env.scenario import make_scenario
from uav_attitude_env.task import features


def _qerr_norm(traj) -> np.ndarray:
    """‖q̃ᵢ(t)‖ from the true state, (T+1, N)."""
    qe = quat.error(traj.leader_attitude[:, None, :], traj.attitude)
    return np.linalg.norm(qe[..., :3], axis=-1)


def _settling_time(traj, thr: float = 0.01) -> float:
    """Last time ‖q̃ᵢ‖ > thr, max over agents (the reproduction's 'ts', the one definition
    in uav_attitude_env.metrics)."""
    from uav_attitude_env.metrics import settling_time

    return settling_time(traj.t, _qerr_norm(traj), thr, censor=False)


def _np_sigma(obs: np.ndarray, Js: np.ndarray, k1=1.0, k2=0.3, r=0.6, g=0.01) -> np.ndarray:
    """Independent numpy σᵢ = J*(ω̃ + k₁q̃ + k₂h(q̃)) with h written from docs/spec.md §B.4."""
    q, we = obs[..., 0:3].astype(np.float64), obs[..., 4:7].astype(np.float64)
    d1, d2 = (2 - r) * g ** (r - 1), (r - 1) * g ** (r - 2)
    h = np.where(np.abs(q) > g, np.sign(q) * np.abs(q) ** r, d1 * q + d2 * np.sign(q) * q**2)
    return np.einsum("...ij,...j->...i", Js, we + k1 * q + k2 * h)


# ------------------------------------------------------------------------- h (erratum E16)
@pytest.mark.parametrize("r,g", [(0.6, 0.01), (0.3, 0.05), (0.8, 0.2)])
def test_h_is_c1_at_g(r, g):
    eps = 1e-9
    for x0 in (g, -g):
        lo, hi = h_fun(np.array([x0 - eps, x0 + eps]), r, g)
        assert abs(hi - lo) < 10 * eps  # continuous
        dlo, dhi = h_prime(np.array([x0 - eps, x0 + eps]), r, g)
        assert abs(dhi - dlo) < 1e-5 * abs(dhi)  # continuous slope
    # value g^r and slope r g^{r-1} at |q| = g (closed form)
    assert h_fun(np.array([g]), r, g)[0] == pytest.approx(g**r, rel=1e-12)
    assert h_prime(np.array([g * (1 - 1e-12)]), r, g)[0] == pytest.approx(r * g ** (r - 1), rel=1e-9)
    # h′ is the derivative of h everywhere (central differences), h is odd, sig^r outside
    x = np.linspace(-1, 1, 2001)
    x = x[np.abs(np.abs(x) - g) > 1e-4]
    dx = 1e-7
    fd = (h_fun(x + dx, r, g) - h_fun(x - dx, r, g)) / (2 * dx)
    np.testing.assert_allclose(fd, h_prime(x, r, g), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(h_fun(-x, r, g), -h_fun(x, r, g), atol=0)
    out = np.abs(x) > g
    np.testing.assert_allclose(h_fun(x[out], r, g), np.sign(x[out]) * np.abs(x[out]) ** r, rtol=1e-14)
    assert np.all(h_prime(x, r, g) > 0)
    assert np.all(h_prime(x, r, g) <= (2 - r) * g ** (r - 1) * (1 + 1e-12))


# ------------------------------------------------------------------------- S = (L+B)Σ
@pytest.mark.parametrize("scen,n", [("paper2022", 4), ("randomized", 6)])
def test_S_equals_LB_sigma(scen, n):
    env = CoopAttitudeParallelEnv(scen, num_followers=n) if scen == "randomized" else CoopAttitudeParallelEnv(scen)
    obs, _ = env.reset(seed=3)
    nom = env.nominal_model
    pol = FNTSMC()
    pol.reset(3, nom)
    M = laplacian(nom.adjacency) + np.diag(nom.pinning)
    for _ in range(5):
        u = pol.act(obs)
        it = pol.internals()
        O = np.stack([obs[a] for a in env.possible_agents])
        np.testing.assert_allclose(it["sigma"], _np_sigma(O, nom.nominal_inertia), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(it["s"], M @ it["sigma"], rtol=1e-12, atol=1e-12)
        obs, *_ = env.step({a: v / nom.torque_limit for a, v in u.items()})


# ------------------------------------------------------------------------- x_i (eq. (12))
def _fd_residual(dt: float) -> tuple[float, float]:
    """max |Δσ/dt − (x + u + ΔM)| and signal scale along a TV-leader trajectory."""
    traj = run_episode("paper2022-tv", FNTSMC(), seed=1, control_dt=dt, horizon=1.0)
    scen = traj.scenario
    p = sim.episode_params([scen])
    T1 = traj.t.shape[0]
    out = np.empty((T1, 6))
    from uav_attitude_env import dynamics as dyn

    dyn.sinusoid_rows(np.repeat(p.leader_amp, T1, 0), np.repeat(p.leader_freq, T1, 0),
                       np.repeat(p.leader_phase, T1, 0), np.repeat(p.leader_offset, T1, 0), traj.t, out, True)
    n = scen.num_followers
    obs64, _ = features(traj.attitude, traj.angular_velocity, traj.leader_attitude,
                        out[:, :3].copy(), out[:, 3:].copy(), np.repeat(p.A, T1, 0),
                        np.repeat(p.b, T1, 0))
    terms = sliding_terms(obs64, scen.nominal_inertia)
    lhs = np.diff(terms["sigma"], axis=0) / dt  # J* ṡ*, forward difference
    rhs = terms["x"][:-1] + traj.torque + traj.lumped_disturbance
    assert lhs.shape == (T1 - 1, n, 3)
    return float(np.abs(lhs - rhs).max()), float(np.abs(rhs).max())


def test_x_matches_finite_difference_of_sliding_variable():
    e1, scale = _fd_residual(1e-3)
    e2, _ = _fd_residual(2.5e-4)
    assert scale > 10.0
    assert e1 < 0.05 and e1 / scale < 2e-3  # erratum E19: 0.0085 at 1 ms, scale 35
    assert 2.5 < e1 / e2 < 6.0  # first order in dt (ratio 4 for dt / 4)


# ------------------------------------------------------------------------- law J → law C
def test_jacobi_iteration_converges_to_centralised_law():
    env = CoopAttitudeParallelEnv("randomized", num_followers=6)
    obs, _ = env.reset(seed=5)
    nom = env.nominal_model
    O = np.stack([obs[a] for a in env.possible_agents])[None]
    pc = FNTSMC(law="C", observer=None)
    pj = FNTSMC(law="J", observer=None)
    pc.reset_batch([nom])
    pj.reset_batch([nom])
    uc = pc.act_batch(O)[0]
    # independent law (C): U = −X + solve(L+B, w), w from numpy on S = (L+B)Σ
    t = sliding_terms(O, nom.nominal_inertia)
    M = laplacian(nom.adjacency) + np.diag(nom.pinning)
    S = M @ t["sigma"][0]
    w = -2.0 * S - 0.2 * np.clip(S / 0.05, -1, 1) - 2.0 * np.sign(S) * np.abs(S) ** 0.6
    np.testing.assert_allclose(uc, -t["x"][0] + np.linalg.solve(M, w), rtol=1e-10, atol=1e-10)
    rho = jacobi_spectral_radius(nom.adjacency, nom.pinning)
    assert rho < 1
    errs = [np.abs(pj.act_batch(O)[0] - uc).max() for _ in range(400)]
    assert errs[-1] < 1e-9 * max(1.0, np.abs(uc).max())
    k = int(np.argmax(np.array(errs) < 1e-6))  # rate no faster/slower than ρ permits
    assert errs[k] / errs[k - 20] < (rho + 0.05) ** 20 * 10


# ------------------------------------------------------------------------- behaviour
@pytest.mark.parametrize("scen", ["paper2022", "paper2022-tv"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expert_converges_paper(scen, seed):
    traj = run_episode(scen, FNTSMC(), seed=seed, control_dt=0.01, horizon=12.0)
    assert not traj.terminated
    n = _qerr_norm(traj)
    # docs/spec.md (c): ts < 5.1 s, then exponential at ~1.8 /s inside |q̃| ≤ g (erratum E28)
    assert n[traj.t >= 10.0].max() < 2e-5
    assert _settling_time(traj) < 5.6


@pytest.mark.parametrize("n", [3, 6, 10])
def test_expert_converges_randomized(n):
    for seed in (0, 1):
        traj = run_episode("randomized", FNTSMC(), seed=seed, num_followers=n, horizon=15.0)
        A = traj.scenario.adjacency
        assert not traj.terminated
        assert _qerr_norm(traj)[traj.t >= 12.0].max() < 1e-4, (n, seed, A)


def test_observer_tracks_lumped_disturbance():
    """O2 RMS of ΔM − ΔM̂ after 2 s ≤ 0.02 N·m at 1 ms (docs/spec.md (c): 0.0063; RMS ΔM ≈ 0.47)."""
    traj = run_episode("paper2022", FNTSMC(), seed=0, control_dt=0.001, horizon=6.0)
    e = traj.lumped_disturbance - traj.internals["dM_hat"]
    late = traj.t[:-1] > 2.0
    rms = np.sqrt(np.mean(e[late] ** 2))
    assert rms < 0.02
    assert np.sqrt(np.mean(traj.lumped_disturbance[late] ** 2)) > 20 * rms


@pytest.mark.parametrize("obs_kind,bound", [("O1", 0.03), ("O3", 0.06)])
def test_other_observers_track(obs_kind, bound):
    traj = run_episode("paper2022", FNTSMC(observer=obs_kind), seed=0, horizon=10.0)
    e = traj.lumped_disturbance - traj.internals["dM_hat"]
    assert np.sqrt(np.mean(e[traj.t[:-1] > 2.0] ** 2)) < bound


def test_settling_time_matches_spec():
    """Law C, sat, O2, 1 ms: docs/spec.md (c) 5-seed ts = 4.67 s [4.36–5.09], within 2 %."""
    ts = np.array([_settling_time(run_episode("paper2022", FNTSMC(), seed=s, control_dt=0.001,
                                              horizon=7.0)) for s in range(5)])
    assert ts.mean() == pytest.approx(4.67, rel=0.02)
    assert ts.min() == pytest.approx(4.36, rel=0.02)
    assert ts.max() == pytest.approx(5.09, rel=0.02)
    assert ts[0] == pytest.approx(5.09, rel=0.02)  # seed 0 is the reference's slowest seed


def test_expert_converges_on_quadrotor_with_time_scale():
    from uav_attitude_env.registry import make_policy

    for seed in (0, 1):
        traj = run_episode("quadrotor", make_policy("fntsmc-quadrotor"), seed=seed)
        assert not traj.terminated
        assert _qerr_norm(traj)[-1].max() < 1e-4
        assert not traj.saturated.any()


def test_similarity_scaling_of_gains():
    """Scaling J, J*, d and the torque limit by c leaves q̃(t) unchanged (gains auto-scaled)."""
    c = 1e-3
    base = make_scenario("paper2022")
    scaled = base.replace(inertia=base.inertia * c, nominal_inertia=base.nominal_inertia * c,
                          disturbance=paper_disturbance(4, scale=c), torque_limit=base.torque_limit * c)
    a = run_episode(base, FNTSMC(), seed=2, horizon=8.0)
    b = run_episode(scaled, FNTSMC(), seed=2, horizon=8.0)
    # equal up to the float32 rounding of actions (relative 6e-8), which the observer's
    # sgn term can amplify to ~1e-6; unscaled gains would change q̃ at order 1
    np.testing.assert_allclose(b.attitude, a.attitude, atol=1e-5)
    np.testing.assert_allclose(b.torque, a.torque * c, atol=1e-4 * c * np.abs(a.torque).max())
    unscaled = run_episode(scaled, FNTSMC(reference_inertia=None), seed=2, horizon=8.0)
    assert np.abs(unscaled.attitude - a.attitude).max() > 1e-2


# ------------------------------------------------------------------------- structure
def test_output_does_not_depend_on_truth():
    """Same observations + same nominal model ⇒ same torques, whatever the true J and d."""
    base = make_scenario("paper2022")
    other = base.replace(inertia=base.inertia * 1.3, disturbance=paper_disturbance(4, scale=0.0))
    na, nb = base.nominal(), other.nominal()
    assert not hasattr(na, "inertia") and not hasattr(na, "disturbance")
    traj = run_episode(other, FNTSMC(), seed=0, horizon=1.0)
    for law in ("C", "D", "J"):
        pa, pb = FNTSMC(law=law), FNTSMC(law=law)
        pa.reset(0, na)
        pb.reset(0, nb)
        for o in traj.observations[:300]:
            obs = {f"follower_{i}": o[i] for i in range(4)}
            ua, ub = pa.act(obs), pb.act(obs)
            for k in ua:
                assert np.array_equal(ua[k], ub[k])
    for v in vars(pa).values():
        assert type(v).__name__ != "Scenario"


def test_observer_uses_clipped_torque():
    """One O2 Euler step from the same observation: ΔM̂₁ = −n₁dt(f + clip(u₀)) (docs/spec.md §B.6)."""
    env = CoopAttitudeParallelEnv("paper2022", control_dt=0.001, torque_limit=np.full(3, 2.0))
    obs, _ = env.reset(seed=0)
    nom = env.nominal_model
    pol = FNTSMC()
    pol.reset(0, nom)
    O = np.stack([obs[a] for a in env.possible_agents])[None]
    u0 = pol.act_batch(O)[0]
    assert np.abs(u0).max() > 2.0  # saturates
    assert np.all(pol.internals()["dM_hat"] == 0.0)  # ΔM̂(0) = 0
    pol.act_batch(O)
    f = sliding_terms(O, nom.nominal_inertia)["f"][0]
    expect = -20.0 * 1e-3 * (f + np.clip(u0, -2.0, 2.0))
    np.testing.assert_allclose(pol.internals()["dM_hat"], expect, rtol=1e-9, atol=1e-12)


def test_batch_equals_single_environment_runs():
    scen = make_scenario("randomized", num_followers=5)
    envs = [CoopAttitudeParallelEnv(scen) for _ in range(3)]
    obs = [e.reset(seed=s)[0] for s, e in enumerate(envs)]
    batch = FNTSMC(law="J")
    batch.reset_batch([e.nominal_model for e in envs])
    singles = [FNTSMC(law="J") for _ in envs]
    for s, (p, e) in enumerate(zip(singles, envs)):
        p.reset(s, e.nominal_model)
    for _ in range(50):
        O = np.stack([np.stack([o[a] for a in envs[0].possible_agents]) for o in obs])
        U = batch.act_batch(O)
        for k, (p, e) in enumerate(zip(singles, envs)):
            u = p.act(obs[k])
            np.testing.assert_array_equal(U[k], np.stack([u[a] for a in e.possible_agents]))
            obs[k] = e.step({a: u[a] / e.nominal_model.torque_limit for a in u})[0]


# ------------------------------------------------------------------------- bad config
@pytest.mark.parametrize("kw,name", [
    ({"k1": -1.0}, "k1"), ({"k2": 0.0}, "k2"), ({"r": 1.5}, "'r'"), ({"phi": 0.0}, "phi"),
    ({"phi": -0.05}, "phi"), ({"beta": [0.2, 0.2]}, "beta"), ({"alpha": -2.0}, "alpha"),
    ({"z": np.ones((3, 3))}, "'z'"), ({"n1": -20.0}, "n1"), ({"n3": -0.5}, "n3"),
    ({"nm": 1.0}, "nm"), ({"g": 0.0}, "'g'"), ({"k1": "abc"}, "k1"), ({"time_scale": 0}, "time_scale"),
])
def test_bad_gains_raise_naming_the_gain(kw, name):
    with pytest.raises(ValueError, match=name):
        FNTSMC(**kw)


def test_bad_law_observer_and_unknown_gain():
    with pytest.raises(ValueError, match="law"):
        FNTSMC(law="X")
    with pytest.raises(ValueError, match="observer"):
        FNTSMC(observer="O9")
    with pytest.raises(ValueError, match="unknown gain"):
        FNTSMC(kappa=1.0)
    with pytest.raises(ValueError, match="phi"):
        FNTSMCGains(phi=0.0)
    with pytest.raises(ValueError, match="nominal"):
        FNTSMC().reset(0)
    with pytest.raises(RuntimeError):
        FNTSMC().act_batch(np.zeros((1, 4, 21)))
