"""Learning curves and result tables for ``docs/agents.md`` (no torch needed).

* :func:`read_progress` – a run's CSV logs (all resume segments) as column arrays.
* :func:`plot_learning_curves` – per-follower episode return against joint control
  steps for RL runs, and the BC loss, in one PNG.
* :func:`results_table` – a Markdown table of selected metrics from evaluation result
  files (``uav-attitude evaluate ... --out FILE``), one row per policy.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["read_progress", "plot_learning_curves", "results_table", "TABLE_METRICS"]

#: (metric key, column title, format)
TABLE_METRICS: tuple[tuple[str, str, str], ...] = (
    ("success", "success", "{:.2f}"),
    ("settling_time", "t_s [s]", "{:.2f}"),
    ("itae", "ITAE", "{:.1f}"),
    ("steady_state_error_deg", "ss err [deg]", "{:.2e}"),
    ("control_energy", "energy", "{:.0f}"),
    ("chatter", "chatter [N·m]", "{:.3g}"),
    ("peak_torque", "peak u [N·m]", "{:.1f}"),
)


def read_progress(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Columns of ``run_dir/logs/*/progress.csv`` concatenated in step order (NaN = empty)."""
    rows: list[dict[str, str]] = []
    for p in sorted((Path(run_dir) / "logs").glob("*/progress.csv")):
        with open(p, newline="") as f:
            rows.extend(csv.DictReader(f))
    keys = sorted({k for r in rows for k in r})
    out: dict[str, np.ndarray] = {}
    for k in keys:
        vals = []
        for r in rows:
            v = r.get(k, "")
            try:
                vals.append(float(v) if v not in ("", None) else np.nan)
            except ValueError:
                vals.append(np.nan)
        out[k] = np.array(vals)
    if "time/total_timesteps" in out:
        order = np.argsort(out["time/total_timesteps"], kind="stable")
        out = {k: v[order] for k, v in out.items()}
    return out


def _run_scale(cfg: dict[str, Any], n: int) -> tuple[float, float]:
    """(steps per joint control step, followers summed in the logged return)."""
    shared = cfg.get("layout") == "shared"
    return (float(n) if shared else 1.0), (1.0 if shared else float(n))


def plot_learning_curves(runs: dict[str, str | Path], out_png: str | Path,
                         references: dict[str, float] | None = None, num_followers: int = 4,
                         title: str = "") -> Path:
    """One PNG: RL runs' per-follower return vs joint steps (left), BC loss (right).

    Args:
        runs: ``{label: run directory}``.
        out_png: output path.
        references: horizontal lines ``{label: per-follower return}`` (expert, zero).
        num_followers: N of the training scenario.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, zx, bx) = plt.subplots(1, 3, figsize=(17, 4.8))
    for label, d in runs.items():
        cfg = json.loads((Path(d) / "config.json").read_text())
        prog = read_progress(d)
        if cfg["mode"] == "bc":
            for key, ls in (("bc/loss", "-"), ("bc/val_loss", "--")):
                if key in prog:
                    m = np.isfinite(prog[key])
                    bx.semilogy(prog["time/total_timesteps"][m], prog[key][m], ls,
                                label=f"{label} {key.split('/')[1]}")
            continue
        if "rollout/ep_rew_mean" not in prog:
            continue
        per, summed = _run_scale(cfg, num_followers)
        m = np.isfinite(prog["rollout/ep_rew_mean"])
        x = prog["time/total_timesteps"][m] / per
        y = prog["rollout/ep_rew_mean"][m] / summed
        ax.plot(x, y, label=label)
        if cfg["mode"] in ("residual", "gains"):
            zx.plot(x, y, label=label)
    for label, v in (references or {}).items():
        for a in (ax, zx):
            a.axhline(v, ls=":", color="k" if "expert" in label else "grey", label=label)
    for a in (ax, zx):
        a.set_xlabel("joint control steps (all followers advance together)")
        a.set_ylabel("episode return per follower (training episodes)")
        a.legend(fontsize=7)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_title(title or "RL learning curves")
    exp = [v for k, v in (references or {}).items() if "expert" in k]
    if exp:
        zx.set_ylim(exp[0] * 1.25, exp[0] * 0.55)
    zx.set_title("expert-based agents (zoom, linear)")
    bx.set_xlabel("gradient steps")
    bx.set_ylabel("MSE of normalised torque")
    bx.set_title("behaviour cloning (+ DAgger data at the phase ends)")
    if bx.lines:
        bx.legend(fontsize=7)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png


def results_table(files: dict[str, str | Path], entries: list[str],
                  metrics: tuple[tuple[str, str, str], ...] = TABLE_METRICS) -> str:
    """Markdown: one block per entry, one row per policy, mean [95 % CI] of each metric."""
    loaded = {k: json.loads(Path(v).read_text()) for k, v in files.items()}
    lines: list[str] = []
    for entry in entries:
        lines.append(f"\n**{entry}**\n")
        lines.append("| policy | " + " | ".join(t for _, t, _ in metrics) + " |")
        lines.append("|---|" + "---|" * len(metrics))
        for name, res in loaded.items():
            e = res["entries"].get(entry)
            if e is None:
                lines.append(f"| {name} | " + " | ".join("–" for _ in metrics) + " |")
                continue
            cells = []
            for key, _, fmt in metrics:
                m = e["metrics"].get(key)
                cells.append("–" if m is None else fmt.format(m["mean"]))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def paired_comparison(make_a: Any, make_b: Any, entry: str = "paper2022", suite: str = "v1",
                      split: str = "test", metrics: tuple[str, ...] = ("settling_time", "itae",
                                                                       "control_energy", "chatter",
                                                                       "steady_state_error_deg"),
                      ) -> dict[str, dict[str, float]]:
    """Per-seed paired differences ``a − b`` of episode metrics on one suite entry.

    ``make_a``/``make_b`` build fresh policies. Returns ``{metric: {"mean_a", "mean_b",
    "mean_diff", "wins_a", "n"}}`` where ``wins_a`` counts seeds with ``a < b`` (all these
    metrics are lower-is-better).
    """
    from uav_attitude_env.env import CoopAttitudeParallelEnv
    from uav_attitude_env.metrics import episode_metrics
    from uav_attitude_env.rollout import run_episode
    from uav_attitude_env.suites import get_suite

    s = get_suite(suite)
    e = s.entry(entry)
    scen = e.build()
    rows = []
    for seed in s.seeds(entry, split=split):
        ma = episode_metrics(run_episode(CoopAttitudeParallelEnv(scen), make_a(), seed=seed),
                             dict(s.metric_params))
        mb = episode_metrics(run_episode(CoopAttitudeParallelEnv(scen), make_b(), seed=seed),
                             dict(s.metric_params))
        rows.append((ma, mb))
    out: dict[str, dict[str, float]] = {}
    for m in metrics:
        a = np.array([r[0][m] for r in rows])
        b = np.array([r[1][m] for r in rows])
        out[m] = {"mean_a": float(a.mean()), "mean_b": float(b.mean()),
                  "mean_diff": float((a - b).mean()), "wins_a": int((a < b).sum()), "n": len(a)}
    return out


def plot_metric_bars(files: dict[str, str | Path], entries: list[str], metrics: list[str],
                     out_png: str | Path, log: tuple[str, ...] = ()) -> Path:
    """Grouped bars (mean with 95 % CI) of ``metrics`` per suite entry, one bar per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    loaded = {k: json.loads(Path(v).read_text()) for k, v in files.items()}
    fig, axs = plt.subplots(len(metrics), 1, figsize=(12, 2.8 * len(metrics)), squeeze=False)
    w = 0.8 / max(1, len(loaded))
    x = np.arange(len(entries))
    for ax, metric in zip(axs[:, 0], metrics):
        for j, (name, res) in enumerate(loaded.items()):
            mean, lo, hi = [], [], []
            for e in entries:
                m = res["entries"].get(e, {}).get("metrics", {}).get(metric)
                mean.append(np.nan if m is None else m["mean"])
                lo.append(np.nan if m is None else m["mean"] - m["ci95"][0])
                hi.append(np.nan if m is None else m["ci95"][1] - m["mean"])
            ax.bar(x + (j - (len(loaded) - 1) / 2) * w, mean, w, yerr=[lo, hi], label=name,
                   capsize=2)
        ax.set_xticks(x, entries, fontsize=8)
        ax.set_ylabel(metric)
        if metric in log:
            ax.set_yscale("log")
    axs[0, 0].legend(fontsize=7, ncol=len(loaded), loc="lower right", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return out_png
