"""Reproduce the corrected paper: ``uav-attitude reproduce paper2022 --out DIR``.

Runs the paper scenario (and ``paper2022-tv``) for seeds 0-4 at 1 ms and 10 ms control
with the expert (sat and faithful sgn) and the comparison controllers, then writes

* ``table.md`` / ``table.json``: the columns of docs/spec.md (c) (mean [min-max] over seeds) and a
  comparison against the reference numbers of docs/spec.md (c);
* PNG figures equivalent to the paper's Figs 1-6 (seed 0, 1 ms), plus the two figures that
  test the paper's unsupported claims (finite-time NDO; FNTSMC faster than RFC).

Every episode goes through :func:`uav_attitude_env.rollout.run_episode`, in parallel
through :func:`uav_attitude_env.parallel.run_jobs`.

Metric definitions (the columns of docs/spec.md (c)), all computed with the evaluation's
functions in :mod:`uav_attitude_env.metrics`; q̃ᵢ is the vector part of Q_d*⊙Qᵢ from the
true state.

* ``ts``: last time ‖q̃ᵢ‖ > 0.01 (interpolated crossing), max over agents; "never" if it
  is still above at the end (``settling_time(..., censor=False)``).
* ``ts2``: the same with threshold 0.02‖q̃ᵢ(0)‖.
* ``ss``: max ‖q̃ᵢ‖ over t ∈ [20, 30] s and agents (``steady_state_error``).
* ``peak``: max |u| over time, agents and axes (N·m); ``peak_norm`` uses ‖uᵢ‖.
* ``hf``: RMS (all agents and axes) of u minus its centred 0.1 s moving average, on [20, 30] s
  (``chatter_index``).
* ``tv``: total variation of u on [20, 30] s, per second and per channel (N·m/s).
* ``obs_raw`` / ``obs_avg``: RMS of ΔM_true − ΔM̂ for t > 2 s, raw and after a centred 0.1 s
  moving average (``observer_error``); ΔM_true is the ``lumped_disturbance`` info.
* ``reach``: last time ‖S‖ > 0.01 (all agents, 2-norm), law-(C) sliding variable;
  ``reach_bound``: the bound (23) on it from ‖S(0)‖ (law C only).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from uav_attitude_env.io import write_json
from uav_attitude_env.parallel import run_jobs

__all__ = ["metrics", "run_job", "reproduce", "SPEC_REFERENCE", "DEFAULT_CONTROLLERS",
           "EXTENDED_CONTROLLERS"]

#: controllers the issue requires, and extra rows of docs/spec.md (c)
DEFAULT_CONTROLLERS = ("fntsmc", "fntsmc-faithful", "rfc-a", "rfc-b", "pd")
EXTENDED_CONTROLLERS = ("fntsmc-d", "fntsmc-j", "fntsmc-o1", "fntsmc-o3", "rfc-c", "pd-ndo")
#: controllers whose seed-0, 1 ms traces feed the figures
_TRACED = ("fntsmc", "fntsmc-faithful", "rfc-a", "rfc-b", "pd", "fntsmc-o1", "fntsmc-o3")

_NAN = float("nan")
#: The reference numbers of docs/spec.md (c), keyed (scenario, controller, control_dt):
#: ts, ts2 (s), ss, peak (N·m), hf (N·m), tv (N·m/s), obs_raw, obs_avg (N·m).
SPEC_REFERENCE: dict[tuple[str, str, float], dict[str, float]] = {
    ("paper2022", "fntsmc-faithful", 0.001): dict(ts=4.67, ts2=4.58, ss=6.1e-7, peak=39.7, hf=0.525,
                                                  tv=913, obs_raw=0.099, obs_avg=0.0045),
    ("paper2022", "fntsmc", 0.001): dict(ts=4.67, ts2=4.58, ss=1.4e-7, peak=39.6, hf=0.004, tv=1,
                                         obs_raw=0.0063, obs_avg=0.0044),
    ("paper2022", "fntsmc-o1", 0.001): dict(ts=4.67, ts2=4.58, ss=1.4e-5, peak=39.6, hf=0.0, tv=0,
                                            obs_raw=0.0123, obs_avg=0.0122),
    ("paper2022", "fntsmc-o3", 0.001): dict(ts=4.67, ts2=4.58, ss=5.8e-9, peak=40.4, hf=0.005, tv=6,
                                            obs_raw=0.0037, obs_avg=0.0001),
    ("paper2022", "fntsmc-d", 0.001): dict(ts=4.63, ts2=4.54, ss=4.7e-8, peak=39.3, hf=0.003, tv=0,
                                           obs_raw=0.0061, obs_avg=0.0042),
    ("paper2022", "fntsmc-j", 0.001): dict(ts=4.67, ts2=4.58, ss=1.4e-7, peak=58.7, hf=0.005, tv=1,
                                           obs_raw=0.0064, obs_avg=_NAN),
    ("paper2022", "rfc-a", 0.001): dict(ts=4.72, ts2=4.63, ss=3.7e-3, peak=38.0, hf=0.288, tv=328),
    ("paper2022", "rfc-b", 0.001): dict(ts=4.67, ts2=4.58, ss=2.0e-5, peak=44.5, hf=7.19, tv=10820),
    ("paper2022", "rfc-c", 0.001): dict(ts=4.67, ts2=4.58, ss=1.3e-5, peak=38.6, hf=0.912, tv=1238),
    ("paper2022", "pd", 0.001): dict(ts=math.inf, ss=2.2e-2, peak=20.0, hf=0.0, tv=0),
    ("paper2022", "pd-ndo", 0.001): dict(ts=6.32, ts2=6.11, ss=6.1e-7, peak=21.3, hf=0.004, tv=1,
                                         obs_raw=0.0048),
    ("paper2022", "fntsmc-faithful", 0.01): dict(ts=4.67, ts2=4.58, ss=4.1e-6, peak=40.0, hf=0.54,
                                                 tv=93, obs_raw=0.111),
    ("paper2022", "fntsmc", 0.01): dict(ts=4.67, ts2=4.58, ss=1.4e-6, peak=39.9, hf=0.008, tv=1,
                                        obs_raw=0.0119),
    ("paper2022", "fntsmc-d", 0.01): dict(ts=4.63, ts2=4.54, ss=5.4e-7, peak=39.5, hf=0.005, tv=0,
                                          obs_raw=0.0116),
    ("paper2022-tv", "fntsmc-faithful", 0.001): dict(ts=4.68, ts2=4.60, ss=6.5e-7, peak=40.8,
                                                     hf=0.517, tv=885, obs_raw=0.099),
    ("paper2022-tv", "fntsmc", 0.001): dict(ts=4.69, ts2=4.60, ss=1.5e-7, peak=40.8, hf=0.004, tv=1,
                                            obs_raw=0.0063),
    ("paper2022-tv", "fntsmc-d", 0.001): dict(ts=4.65, ts2=4.56, ss=4.7e-8, peak=42.5, hf=0.003,
                                              tv=0, obs_raw=0.0061),
    ("paper2022-tv", "rfc-a", 0.001): dict(ts=4.74, ts2=4.65, ss=3.8e-3, peak=39.3, hf=0.301, tv=312),
    ("paper2022-tv", "fntsmc", 0.01): dict(ts=4.69, ts2=4.60, ss=1.4e-6, peak=41.0, hf=0.009, tv=1,
                                           obs_raw=0.0119),
}


# --------------------------------------------------------------------------------------
# Metrics: the evaluation's metric functions (uav_attitude_env.metrics) on 30 s runs
# --------------------------------------------------------------------------------------


def metrics(traj, window: float = 0.1, ss_from: float = 20.0, obs_from: float = 2.0) -> dict[str, float]:
    """The table's metrics of one :class:`~uav_attitude_env.rollout.Trajectory` (module
    docstring), computed with :mod:`uav_attitude_env.metrics`: settling times are not
    censored ("never" is ``inf``), the steady-state window is ``t ≥ ss_from``."""
    from uav_attitude_env import metrics as M
    from uav_attitude_env import quaternion as quat

    dt = traj.dt
    t = traj.t
    qe = quat.error(traj.leader_attitude[:, None, :], traj.attitude)
    nq = np.linalg.norm(qe[..., :3], axis=-1)  # (T+1, N)
    tail = float(t[-1] - ss_from)  # the final window [ss_from, t_end]
    res: dict[str, float] = {
        "ts": M.settling_time(t, nq, 0.01, censor=False),
        "ts2": M.settling_time(t, nq, 0.02 * nq[0], censor=False),
        "q0_min": float(qe[..., 3].min()),
        "terminated": float(traj.terminated),
        "saturated_frac": M.saturation_fraction(traj.saturated),
        "ss": M.steady_state_error(t, nq, tail) if tail > 0 else _NAN,
        "peak": M.peak_torque(traj.torque),
        "peak_norm": M.peak_torque(traj.torque, norm=True),
    }
    u = traj.torque
    tk = t[:-1]
    res["hf"] = M.chatter_index(u, dt, tail, window) if tail > 0 else _NAN
    res["tv"] = M.total_variation(u, dt, tail) if tail > 0 else _NAN
    dmh = traj.internals.get("dM_hat")
    mo = tk > obs_from
    if dmh is not None and mo.any():
        res["obs_raw"] = M.observer_error(tk, traj.lumped_disturbance, dmh, obs_from)
        res["obs_avg"] = M.observer_error(tk, traj.lumped_disturbance, dmh, obs_from, window)
        e = (traj.lumped_disturbance - dmh)[mo]
        res["obs_max"] = float(np.abs(e).max())
        res["obs_ss"] = M.observer_error(tk, traj.lumped_disturbance, dmh, ss_from - 1e-9)
    res["dM_rms"] = float(np.sqrt(np.mean(traj.lumped_disturbance[mo] ** 2))) if mo.any() else _NAN
    S = traj.internals.get("s")
    if S is not None:
        nS = np.linalg.norm(S.reshape(len(tk), -1), axis=1)
        res["reach"] = M.settling_time(tk, nS, 0.01, censor=False)
    # ‖ΔṀ‖∞ along the closed loop (erratum E12), by finite difference
    dM = traj.lumped_disturbance
    if len(tk) > 2:
        rate = np.abs(np.diff(dM, axis=0)).max(axis=(1, 2)) / dt
        late = tk[1:] > obs_from
        res["dMdot_max_late"] = float(rate[late].max()) if late.any() else _NAN
    return res


# --------------------------------------------------------------------------------------
# Jobs
# --------------------------------------------------------------------------------------


def run_job(_context: Any, job: dict[str, Any]) -> dict[str, Any]:
    """Run one episode ``{scenario, controller, seed, dt, trace, horizon}`` → metrics (+ traces)."""
    from uav_attitude_env import quaternion as quat
    from uav_attitude_env.registry import make_policy
    from uav_attitude_env.rollout import run_episode

    overrides: dict[str, Any] = {"control_dt": job["dt"]}
    if job.get("horizon") is not None:
        overrides["horizon"] = job["horizon"]
    pol = make_policy(job["controller"])
    traj = run_episode(job["scenario"], pol, seed=job["seed"], **overrides)
    out = {k: job[k] for k in ("scenario", "controller", "seed", "dt")}
    if getattr(pol, "observer", "none") is None:  # RFC / PD floor: ΔM̂ ≡ 0 is not an estimate
        traj.internals.pop("dM_hat", None)
    out["metrics"] = metrics(traj)
    S = traj.internals.get("s")
    gains = getattr(pol, "gains", None)
    if S is not None and gains is not None and getattr(pol, "law", None) == "C":
        # eq. (23): T_r ≤ 2/(μ₁(1−r)) ln((μ₁V₀^{(1−r)/2} + μ₂)/μ₂), μ₁ = 2λ_min(Z),
        # μ₂ = 2^{(r+1)/2} λ_min(α), V₀ = ½‖S(0)‖² (valid when β dominates, errata E26/E27)
        r = gains.r
        mu1, mu2 = 2 * float(np.min(gains.z)), 2 ** ((r + 1) / 2) * float(np.min(gains.alpha))
        V0 = 0.5 * float(np.sum(S[0] ** 2))
        out["metrics"]["reach_bound"] = 2 / (mu1 * (1 - r)) * math.log(
            (mu1 * V0 ** ((1 - r) / 2) + mu2) / mu2)
    if job.get("trace"):
        qe = quat.error(traj.leader_attitude[:, None, :], traj.attitude)
        out["trace"] = {
            "t": traj.t, "qe": qe, "we": traj.observations[:, :, 4:7].astype(np.float64),
            "u": traj.torque, "dM": traj.lumped_disturbance,
            "dM_hat": traj.internals.get("dM_hat"),
        }
    return out


def _jobs(scenarios, controllers, seeds, dts, horizon) -> list[dict[str, Any]]:
    jobs = []
    for sc in scenarios:
        for c in controllers:
            for dt in dts:
                for s in seeds:
                    jobs.append({"scenario": sc, "controller": c, "seed": int(s), "dt": float(dt),
                                 "horizon": horizon,
                                 "trace": s == seeds[0] and abs(dt - min(dts)) < 1e-12 and c in _TRACED})
    # longest first (1 ms before 10 ms) for better load balance
    jobs.sort(key=lambda j: j["dt"])
    return jobs


def reproduce(scenarios: list[str], out: Path, seeds: list[int], dts: list[float],
              controllers: list[str], jobs: int = 2, horizon: float | None = None,
              figures: bool = True, progress: bool = True, backend: str = "local",
              address: str | None = None) -> dict[str, Any]:
    """Run all episodes (in ``jobs`` workers of :func:`uav_attitude_env.parallel.run_jobs`),
    then write the tables and figures to ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    todo = _jobs(scenarios, controllers, seeds, dts, horizon)
    results = run_jobs(run_job, todo, None, workers=jobs, progress=progress, desc="episodes",
                        unit="ep", describe=lambda j: f"{j['scenario']}/{j['controller']} seed "
                        f"{j['seed']} dt {j['dt']}", backend=backend, address=address)
    traces = {(r["scenario"], r["controller"]): r.pop("trace") for r in results if "trace" in r}
    summary = summarise(results)
    write_json(out / "table.json",
               {"settings": {"scenarios": scenarios, "seeds": seeds, "dts": dts, "horizon": horizon},
                "rows": summary, "episodes": results})
    (out / "table.md").write_text(markdown_table(summary))
    if figures:
        for sc in scenarios:
            make_figures({c: tr for (s, c), tr in traces.items() if s == sc}, out, sc)
    return {"rows": summary, "episodes": results}


def summarise(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Group episodes by (scenario, controller, dt): mean, min, max of every metric."""
    groups: dict[tuple, list[dict[str, float]]] = {}
    for r in results:
        groups.setdefault((r["scenario"], r["controller"], r["dt"]), []).append(r["metrics"])
    rows = []
    for (sc, c, dt), ms in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][2], kv[0][1])):
        row: dict[str, Any] = {"scenario": sc, "controller": c, "dt": dt, "n_seeds": len(ms)}
        for k in ms[0]:
            v = np.array([m.get(k, _NAN) for m in ms], dtype=float)
            row[k] = {"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v))}
        ref = SPEC_REFERENCE.get((sc, c, dt))
        if ref is not None:
            row["spec"] = ref
        rows.append(row)
    return rows


def _fmt(v: float, kind: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if math.isinf(v):
        return "never"
    if kind == "t":
        return f"{v:.2f}"
    if kind == "e":
        return f"{v:.1e}"
    if kind == "g":
        return f"{v:.3g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.1e}"
    return f"{v:.1f}"


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """docs/spec.md (c) table (mean [min–max] over seeds) and a comparison with SPEC's numbers."""
    lines = ["# Reproduction of docs/spec.md (c)", "",
             "Mean [min–max] over seeds. Columns as in docs/spec.md (c); definitions in "
             "`uav_attitude_env/reproduction.py`.", ""]
    hdr = ("| scenario | controller | dt s | ts s | ts 2% s | ss max‖q̃‖ | peak \\|u\\| N·m | "
           "HF N·m | TV N·m/s | obs RMS raw / avg | reach ‖S‖<0.01 s |")
    lines += [hdr, "|" + "---|" * 11]
    for r in rows:
        def g(k, kind, stat="mean", r=r):
            return _fmt(r[k][stat], kind) if k in r else "—"
        ts = f"{g('ts', 't')} [{g('ts', 't', 'min')}–{g('ts', 't', 'max')}]"
        pk = f"{g('peak', 'f')} [{g('peak', 'f', 'min')}–{g('peak', 'f', 'max')}]"
        obs = f"{g('obs_raw', 'g')} / {g('obs_avg', 'g')}" if "obs_raw" in r else "—"
        lines.append(f"| {r['scenario']} | {r['controller']} | {r['dt']:g} | {ts} | {g('ts2', 't')} | "
                     f"{g('ss', 'e')} | {pk} | {g('hf', 'g')} | {g('tv', 'g')} | {obs} | "
                     f"{g('reach', 't')} |")
    lines += ["", "## Against docs/spec.md (c)", "",
              "Ratio ours / reference for times (target within 2 %), and both values for the rest.", "",
              "| scenario | controller | dt s | ts ours / ref (Δ%) | ts2 ours / ref (Δ%) | ss ours / ref | "
              "peak ours / ref | HF ours / ref | TV ours / ref | obs raw ours / ref | obs avg ours / ref |",
              "|" + "---|" * 11]
    for r in rows:
        ref = r.get("spec")
        if ref is None:
            continue

        def cmp_t(k, r=r, ref=ref):
            if k not in ref:
                return "—"
            a, b = r[k]["mean"], ref[k]
            if math.isinf(a) or math.isinf(b):
                return f"{_fmt(a, 't')} / {_fmt(b, 't')}"
            return f"{a:.2f} / {b:.2f} ({100 * (a / b - 1):+.1f}%)"

        def cmp(k, kind, r=r, ref=ref):
            if k not in ref or k not in r:
                return "—"
            return f"{_fmt(r[k]['mean'], kind)} / {_fmt(ref[k], kind)}"

        lines.append(f"| {r['scenario']} | {r['controller']} | {r['dt']:g} | {cmp_t('ts')} | "
                     f"{cmp_t('ts2')} | {cmp('ss', 'e')} | {cmp('peak', 'f')} | {cmp('hf', 'g')} | "
                     f"{cmp('tv', 'g')} | {cmp('obs_raw', 'g')} | {cmp('obs_avg', 'g')} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------


def make_figures(traces: dict[str, dict[str, np.ndarray]], out: Path, scenario: str) -> list[Path]:
    """PNG equivalents of the paper's Figs 1-6 and the two claim checks (seed 0, finest dt)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uav_attitude_env import metrics as M

    paths: list[Path] = []
    tag = scenario

    def save(fig, name):
        p = out / f"{tag}_{name}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=80)
        plt.close(fig)
        paths.append(p)

    expert = traces.get("fntsmc-faithful") or traces.get("fntsmc")
    if expert is not None:
        n = expert["qe"].shape[1]
        t = expert["t"]
        # Fig. 1: quaternion errors; Fig. 2: rate errors
        for name, key, comps, ylab in (("fig1_quaternion_errors", "qe", 4, "Q̃ᵢ"),
                                       ("fig2_rate_errors", "we", 3, "ω̃ᵢ [rad/s]")):
            fig, axs = plt.subplots(n, 1, figsize=(7, 1.8 * n), sharex=True)
            for i in range(n):
                for k in range(comps):
                    axs[i].plot(t, expert[key][:, i, k], lw=0.8,
                                label=["x", "y", "z", "0"][k] if key == "qe" else "xyz"[k])
                axs[i].set_ylabel(f"UAV {i + 1}")
            axs[0].legend(ncol=4, fontsize=7)
            axs[0].set_title(f"{scenario}: FNTSMC (C, sgn, O2), {ylab}, seed 0")
            axs[-1].set_xlabel("t [s]")
            save(fig, name)
    # Figs. 3/4: attitude and rates, RFC vs FNTSMC
    for name, ctrl in (("fig3_rfc_attitude_rates", "rfc-a"), ("fig4_fntsmc_attitude_rates",
                                                               "fntsmc-faithful")):
        tr = traces.get(ctrl)
        if tr is None:
            continue
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for i in range(tr["qe"].shape[1]):
            axs[0].semilogy(tr["t"], np.linalg.norm(tr["qe"][:, i, :3], axis=-1), lw=0.8,
                            label=f"UAV {i + 1}")
            axs[1].semilogy(tr["t"], np.linalg.norm(tr["we"][:, i], axis=-1), lw=0.8)
        axs[0].set_ylabel("‖q̃ᵢ‖")
        axs[1].set_ylabel("‖ω̃ᵢ‖ [rad/s]")
        axs[0].legend(fontsize=7, ncol=4)
        axs[0].set_title(f"{scenario}: {ctrl}, seed 0")
        axs[1].set_xlabel("t [s]")
        save(fig, name)
    # claim 2: "FNTSMC converges faster than RFC" — overlay max-agent ‖q̃‖
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for ctrl, tr in traces.items():
        if ctrl in ("fntsmc-o1", "fntsmc-o3"):
            continue
        ax.semilogy(tr["t"], np.linalg.norm(tr["qe"][..., :3], axis=-1).max(axis=1), lw=0.9,
                    label=ctrl)
    ax.axhline(0.01, color="k", lw=0.5, ls="--")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("maxᵢ ‖q̃ᵢ‖")
    ax.set_title(f"{scenario}: same settling with and without the NDO (seed 0)")
    ax.legend(fontsize=7)
    save(fig, "claim_fntsmc_vs_rfc")
    # Fig. 5: true vs estimated lumped disturbance (sat expert: with sgn, ΔM itself chatters
    # because it contains u, erratum E20)
    tr = traces.get("fntsmc") or traces.get("fntsmc-faithful")
    if tr is not None and tr.get("dM_hat") is not None:
        n = tr["dM"].shape[1]
        tk = tr["t"][:-1]
        fig, axs = plt.subplots(n, 1, figsize=(7, 1.8 * n), sharex=True)
        for i in range(n):
            for k in range(3):
                axs[i].plot(tk, tr["dM"][:, i, k], lw=1.2, color=f"C{k}", label=f"ΔM {'xyz'[k]}")
                axs[i].plot(tk, tr["dM_hat"][:, i, k], lw=0.6, ls="--", color="k" if k == 0 else f"C{k}",
                            label=f"ΔM̂ {'xyz'[k]}")
            axs[i].set_ylabel(f"UAV {i + 1} [N·m]")
            axs[i].set_ylim(np.percentile(tr["dM"][:, i], [0.5, 99.5]) * np.array([1.3, 1.3]))
        axs[0].legend(ncol=6, fontsize=6)
        axs[0].set_title(f"{scenario}: true (solid) vs estimated (dashed) lumped disturbance, C/sat/O2")
        axs[-1].set_xlabel("t [s]")
        save(fig, "fig5_lumped_disturbance")
    # claim 1: "finite-time NDO" — observer error on a log scale
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for ctrl, lab in (("fntsmc", "O2 (paper, sat)"), ("fntsmc-faithful", "O2 (paper, sgn)"),
                      ("fntsmc-o1", "O1 Chen"), ("fntsmc-o3", "O3 super-twisting")):
        tr = traces.get(ctrl)
        if tr is None or tr.get("dM_hat") is None:
            continue
        e = np.abs(tr["dM"] - tr["dM_hat"]).max(axis=(1, 2))
        m = M.window_samples(0.1, float(tr["t"][1] - tr["t"][0]))
        avg, valid = M.moving_average((tr["dM"] - tr["dM_hat"]).reshape(len(e), -1), m)
        ax.semilogy(tr["t"][:-1][valid], np.abs(avg).max(axis=1), lw=0.9,
                    label=f"{lab}, 0.1 s avg")
        if ctrl == "fntsmc":
            ax.semilogy(tr["t"][:-1], e, lw=0.4, alpha=0.5, label=f"{lab}, raw")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("maxᵢ,ₖ |ΔM − ΔM̂| [N·m]")
    ax.set_title(f"{scenario}: observer error does not vanish in finite time")
    ax.legend(fontsize=7)
    save(fig, "claim_observer_not_finite_time")
    # Fig. 6: control torques, sgn vs sat
    cols = [c for c in ("fntsmc-faithful", "fntsmc") if c in traces]
    if cols:
        n = traces[cols[0]]["u"].shape[1]
        fig, axs = plt.subplots(n, len(cols), figsize=(5 * len(cols), 1.8 * n), sharex=True,
                                squeeze=False)
        for j, c in enumerate(cols):
            tr = traces[c]
            for i in range(n):
                for k in range(3):
                    axs[i, j].plot(tr["t"][:-1], tr["u"][:, i, k], lw=0.5, label="xyz"[k])
                axs[i, j].set_ylim(-5, 5)
                axs[i, j].set_ylabel(f"UAV {i + 1} u [N·m]")
            axs[0, j].set_title(f"{c} (clipped view ±5 N·m)")
            axs[-1, j].set_xlabel("t [s]")
        axs[0, 0].legend(ncol=3, fontsize=7)
        save(fig, "fig6_control_torques")
    return paths


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------
