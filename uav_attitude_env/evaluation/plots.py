"""The leaderboard's plots (matplotlib, imported only here and only when a board draws):
bars per metric and scenario, robustness curves over the sweep entries, and the Pareto
view of cost or ITAE against control energy with the expert's gain sweep as a front.

Every submitted string goes through :func:`plain_text`, so none is parsed as mathtext.
"""

from __future__ import annotations

from pathlib import Path

from uav_attitude_env.evaluation.scoring import cost, entry_mean, entry_meta, sweeps
from uav_attitude_env.evaluation.tables import is_number
from uav_attitude_env.metrics import METRIC_INFO

__all__ = ["write_plots", "draw_plots", "pareto_plots", "pareto_points", "plain_text"]


def write_plots(results: list[dict], out: Path, fronts: list[dict] | None = None
           ) -> list[tuple[str, str]]:
    """Write the PNGs; return ``[(file name, alt text)]``. Every submitted string (ids,
    entry and axis names) goes through :func:`plain_text` and TeX is off, so none is
    parsed as mathtext."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.rc_context({"text.usetex": False}):
        return draw_plots(results, out, plt) + pareto_plots(results, fronts or [], out, plt)


def plain_text(s: str) -> str:
    """``s`` as matplotlib shows it literally: every ``$`` escaped, so mathtext never
    starts (a backslash outside mathtext is already literal)."""
    return str(s).replace("$", r"\$")


def pareto_points(results: list[dict], fronts: list[dict], entry: str, y: str
                  ) -> tuple[list[tuple[str, float, float]], dict[str, list[tuple[float, float, float]]]]:
    """The Pareto view of one entry: ``([(policy, energy, y)], {expert: [(m, energy, y)]})``
    with ``y`` either ``"cost"`` (:func:`~uav_attitude_env.evaluation.scoring.cost`) or a
    metric; energy = mean control energy (N²·m²·s); fronts sorted by energy. Points that
    lack a value are left out."""
    def yval(r):
        return cost(r, entry) if y == "cost" else entry_mean(r, entry, y)

    pts = []
    for r in results:
        x, v = entry_mean(r, entry, "control_energy"), yval(r)
        if x is not None and v is not None and x > 0 and v > 0:
            pts.append((r["policy"]["policy_id"], x, v))
    lines: dict[str, list[tuple[float, float, float]]] = {}
    for r in fronts:
        g = r["policy"].get("gain_sweep") or {}
        x, v = entry_mean(r, entry, "control_energy"), yval(r)
        if isinstance(g, dict) and is_number(g.get("multiplier")) and isinstance(
                g.get("expert"), str) and x is not None and v is not None and x > 0 and v > 0:
            lines.setdefault(g["expert"], []).append((float(g["multiplier"]), x, v))
    return pts, {k: sorted(v, key=lambda p: p[1]) for k, v in lines.items()}


def pareto_plots(results: list[dict], fronts: list[dict], out: Path, plt
                  ) -> list[tuple[str, str]]:
    core = [m["name"] for m in entry_meta(results) if m["core"]]
    files = []
    for y, label in (("cost", "cost J [rad²·s]"), ("itae", "ITAE [deg·s²]")):
        data = {en: pareto_points(results, fronts, en, y) for en in core}
        if not any(p for p, _ in data.values()):
            continue
        cols = 4
        rows = -(-len(core) // cols)
        fig, axs = plt.subplots(rows, cols, figsize=(16, 3.6 * rows), squeeze=False)
        pids = [r["policy"]["policy_id"] for r in results]
        marks = "osD^v<>ph*XP"
        style = {pid: (f"C{i % 10}", marks[i // 10 % len(marks)]) for i, pid in enumerate(pids)}
        for ax, en in zip(axs.flat, core):
            pts, lines = data[en]
            for expert, line in lines.items():
                ax.plot([p[1] for p in line], [p[2] for p in line], "-", color="0.4", lw=1.2,
                        zorder=1, label=plain_text(f"{expert} gain sweep"))
                for m, x, v in line:
                    ax.annotate(f"×{m:g}", (x, v), fontsize=6, color="0.35",
                                xytext=(3, 3), textcoords="offset points")
            for pid, x, v in pts:
                c, mk = style[pid]
                ax.scatter([x], [v], color=c, marker=mk, s=28, zorder=2, label=plain_text(pid))
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_title(plain_text(en), fontsize=9)
            ax.set_xlabel("control energy [N²·m²·s]", fontsize=8)
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in list(axs.flat)[len(core):]:
            ax.axis("off")
        handles: dict[str, object] = {}
        for ax in axs.flat:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(lab, h)
        fig.legend(list(handles.values()), list(handles), fontsize=7, loc="center left",
                   bbox_to_anchor=(1.0, 0.5))
        fig.suptitle(f"Pareto view: {label.split(' [')[0]} against control energy per core "
                     "scenario (mean over test seeds; lower-left is better)")
        fig.tight_layout()
        name = f"pareto_{y}.png"
        fig.savefig(out / name, dpi=80, bbox_inches="tight")
        plt.close(fig)
        files.append((name, f"Scatter plots, one per core scenario: {label.split(' [')[0]} "
                            "against control energy of each policy (log axes), with the "
                            "expert's gain sweep drawn as a line"))
    return files


def draw_plots(results: list[dict], out: Path, plt) -> list[tuple[str, str]]:
    import numpy as np

    files = []
    meta = [m for m in entry_meta(results) if m["core"]]
    pids = [r["policy"]["policy_id"] for r in results]
    for metric, log in (("itae", True), ("success", False), ("steady_state_error_deg", True)):
        fig, ax = plt.subplots(figsize=(12, 4))
        w = 0.8 / max(1, len(results))
        x = np.arange(len(meta))
        for j, r in enumerate(results):
            mean, lo, hi = [], [], []
            for m in meta:
                v = r["entries"].get(m["name"], {}).get("metrics", {}).get(metric)
                mean.append(v["mean"] if v else np.nan)
                lo.append(v["mean"] - v["ci95"][0] if v else 0)
                hi.append(v["ci95"][1] - v["mean"] if v else 0)
            ax.bar(x + j * w - 0.4 + w / 2, mean, w, yerr=[lo, hi], label=plain_text(pids[j]), capsize=2)
        ax.set_xticks(x, [plain_text(m["name"]) for m in meta], rotation=20, ha="right", fontsize=8)
        ax.set_ylabel(f"{metric} [{METRIC_INFO[metric][0]}]")
        if log:
            ax.set_yscale("log")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_title(f"{metric} per scenario (mean, 95 % bootstrap CI over test seeds)")
        fig.tight_layout()
        name = f"bars_{metric}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        files.append((name, f"Bar chart: {metric.replace('_', ' ')} of each policy on each "
                            f"core scenario{' (log scale)' if log else ''}, with 95 % "
                            "confidence intervals"))
    for axis, pts in sweeps(results).items():
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
        for r in results:
            xs = [v for v, en in pts if en in r["entries"]]
            ens = [en for v, en in pts if en in r["entries"]]
            axs[0].plot(xs, [entry_mean(r, en, "success") for en in ens], "o-",
                        label=plain_text(r["policy"]["policy_id"]))
            axs[1].plot(xs, [entry_mean(r, en, "itae") for en in ens], "o-")
        axs[0].set_ylabel("success rate")
        axs[0].set_ylim(-0.05, 1.05)
        axs[1].set_ylabel("ITAE [deg·s²]")
        axs[1].set_yscale("log")
        for a in axs:
            a.set_xlabel(plain_text(axis.replace("_", " ")))
        axs[0].legend(fontsize=7)
        fig.suptitle(plain_text(f"robustness against {axis.replace('_', ' ')}"))
        fig.tight_layout()
        name = f"robustness_{axis}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        label = axis.replace("_", " ")
        files.append((name, f"Line charts: success rate and ITAE of each policy against the "
                            f"{label}"))
    return files
