"""Learning curves and tables of the learning study (:mod:`~uav_attitude_env.agents.study`).

Inputs are files only (no torch): a run directory's ``config.json``, ``selection.csv``
(model selection on training seeds, written during training) and ``logs/*/progress.csv``,
and evaluation result files (``uav-attitude evaluate ... --out FILE``).

* :func:`read_progress`, :func:`read_selection` — a run's logs as column arrays.
* :func:`plot_learning_curves` — per recipe, success and steady-state error on the training
  seeds against environment steps and against wall-clock, one line per seed.
* :func:`plot_training_returns` — the training-episode return of every recipe against env
  steps and wall-clock.
* :func:`seed_summary` — mean and spread across training seeds of each metric per entry.
* :func:`paired_comparison` — per-seed paired differences between two result files.
* :func:`paired_seed_comparison` — the same across training seeds: two recipes' result
  files (one per training seed each), test-seed differences of the training-seed means,
  with a bootstrap CI and an exact sign test.
* :func:`sign_test` — the exact two-sided sign test (binomial, ties dropped).
* :func:`seed_stats`, :func:`seed_cell` — one metric on one entry across training seeds'
  result files (mean ± sample std, or "refused"), for the study's tables.
* :func:`expert_value` — an entry's expert (``SuiteEntry.expert``) on it, from its
  packaged reference result.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from uav_attitude_env.evaluation.leaderboard import format_number as fmt

__all__ = ["read_progress", "read_selection", "plot_learning_curves", "plot_training_returns",
           "seed_summary",
           "paired_comparison", "paired_seed_comparison", "sign_test", "run_info", "fmt",
           "seed_stats", "seed_cell", "expert_value"]


def _columns(rows: list[dict[str, str]]) -> dict[str, np.ndarray]:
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
    return out


def read_progress(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Columns of ``run_dir/logs/*/progress.csv`` (all resume segments, in order; NaN =
    empty). SB3 runs log ``time/total_timesteps``, ``rollout/ep_rew_mean``, ``time/fps``…;
    RLlib runs ``timesteps``, ``episode_return_mean``, ``env_steps_per_s``."""
    rows: list[dict[str, str]] = []
    files = sorted((Path(run_dir) / "logs").glob("*/progress.csv"))
    files += sorted((Path(run_dir) / "logs").glob("progress.csv"))
    for p in files:
        with open(p, newline="") as f:
            rows.extend(csv.DictReader(f))
    return _columns(rows)


def read_selection(run_dir: str | Path) -> dict[str, np.ndarray]:
    """``selection.csv`` of a run: timesteps, wall_s, success, steady_state_error_deg,
    itae, best (empty dict if the run did no model selection)."""
    p = Path(run_dir) / "selection.csv"
    if not p.is_file():
        return {}
    with open(p, newline="") as f:
        return _columns(list(csv.DictReader(f)))


def run_info(run_dir: str | Path) -> dict[str, Any]:
    """Recipe, seed, method, layout, algorithm, steps, wall-clock (s), throughput (env
    steps/s) of a finished run (a run from before method/layout is read in today's names)."""
    from uav_attitude_env.agents.constants import upgrade_settings

    cfg = upgrade_settings(json.loads((Path(run_dir) / "config.json").read_text()), warn=False)
    return {"recipe": cfg.get("recipe") or cfg.get("policy_id"), "seed": cfg["seed"],
            "method": cfg["method"], "layout": cfg.get("layout"), "algo": cfg["algo"],
            "steps": cfg.get("num_timesteps"),
            "wall_s": cfg.get("wall_time_s"), "steps_per_s": cfg.get("steps_per_s"),
            "status": cfg.get("status")}


def _save(fig: Any, out_png: str | Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png


def plot_learning_curves(runs: dict[str, list[str | Path]], out_png: str | Path,
                         expert: dict[str, float] | None = None) -> Path:
    """One row of four panels per recipe: success and steady-state error (deg, log) on
    the training seeds against env steps and against wall-clock; a line per seed.

    Args:
        runs: ``{recipe: [run directories]}`` (runs without ``selection.csv`` are skipped).
        out_png: output path.
        expert: horizontal reference lines, e.g. ``{"steady_state_error_deg": 1e-5}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sels = {k: [(d, sel) for d in v if (sel := read_selection(d))] for k, v in runs.items()}
    sels = {k: v for k, v in sels.items() if v}
    n = max(1, len(sels))
    fig, axs = plt.subplots(n, 4, figsize=(17, 3.0 * n), squeeze=False)
    for row, (recipe, dirs) in enumerate(sels.items()):
        for d, sel in dirs:
            seed = run_info(d)["seed"]
            for j, (key, xkey) in enumerate((("success", "timesteps"), ("success", "wall_s"),
                                             ("steady_state_error_deg", "timesteps"),
                                             ("steady_state_error_deg", "wall_s"))):
                ax = axs[row, j]
                x = sel[xkey] / (1e6 if xkey == "timesteps" else 60.0)
                ax.plot(x, sel[key], "o-", ms=3, lw=1.2, label=f"seed {seed}")
                if key != "success":
                    ax.set_yscale("log")
                if expert and key in expert:
                    ax.axhline(expert[key], ls=":", color="k", lw=1)
                ax.set_xlabel("env steps [M]" if xkey == "timesteps" else "wall-clock [min]")
                ax.set_ylabel("success" if key == "success" else "steady-state error [deg]")
                if key == "success":
                    ax.set_ylim(-0.05, 1.05)
        axs[row, 0].set_title(recipe, loc="left", fontsize=10)
        axs[row, 0].legend(fontsize=7)
    fig.suptitle("model selection on training seeds during training (10 episodes each)"
                 + ("; dotted: the expert on paper2022's test seeds" if expert else ""),
                 fontsize=10)
    return _save(fig, out_png)


def plot_training_returns(runs: dict[str, list[str | Path]], out_png: str | Path) -> Path:
    """Mean training-episode return per follower (SB3's ``rollout/ep_rew_mean``; the
    stochastic policy, on the training reward) against env steps and wall-clock, one panel
    pair per recipe, a line per seed — every recipe, including those without model
    selection."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    progs = {k: [(d, prog) for d in v if "rollout/ep_rew_mean" in (prog := read_progress(d))]
             for k, v in runs.items()}
    progs = {k: v for k, v in progs.items() if v}
    n = max(1, len(progs))
    cols = 2
    fig, axs = plt.subplots((n + 1) // 2, 2 * cols, figsize=(17, 2.8 * ((n + 1) // 2)),
                            squeeze=False)
    for k, (recipe, dirs) in enumerate(progs.items()):
        row, col = divmod(k, 2)
        a_steps, a_wall = axs[row, 2 * col], axs[row, 2 * col + 1]
        for d, prog in dirs:
            cfg = json.loads((Path(d) / "config.json").read_text())
            per = 1.0 if cfg.get("layout") == "shared" else None
            m = np.isfinite(prog["rollout/ep_rew_mean"])
            y = prog["rollout/ep_rew_mean"][m]
            if per is None:  # centralised: the team's summed return -> per follower
                from uav_attitude_env.agents.config import config_from_record, scenario_of

                y = y / scenario_of(config_from_record(cfg)).num_followers
            label = f"seed {cfg['seed']}"
            a_steps.plot(prog["time/total_timesteps"][m] / 1e6, y, lw=1, label=label)
            a_wall.plot(prog["time/time_elapsed"][m] / 60.0, y, lw=1, label=label)
        ys = np.concatenate([ln.get_ydata() for ln in a_steps.lines])
        wide = np.nanmax(np.abs(ys)) > 20 * max(np.nanmin(np.abs(ys)), 1e-9)
        for a, xl in ((a_steps, "env steps [M]"), (a_wall, "wall-clock [min]")):
            a.set_xlabel(xl)
            if wide:  # returns spanning decades: symmetric log scale
                a.set_yscale("symlog", linthresh=1.0)
        a_steps.set_ylabel("return per follower")
        a_steps.set_title(recipe, loc="left", fontsize=9)
        a_steps.legend(fontsize=6)
    for k in range(len(progs), 2 * ((n + 1) // 2)):
        row, col = divmod(k, 2)
        axs[row, 2 * col].axis("off")
        axs[row, 2 * col + 1].axis("off")
    fig.suptitle("training-episode return (stochastic policy, training reward incl. shaping)",
                 fontsize=10)
    return _save(fig, out_png)


def seed_summary(files: list[str | Path], metrics: tuple[str, ...] = (
        "success", "steady_state_error_deg", "itae", "settling_time")
                 ) -> dict[str, dict[str, dict[str, float]]]:
    """Across result files of one recipe (one per training seed):
    ``{entry: {metric: {"mean", "std", "min", "max", "n"}}}`` of each file's test-seed
    mean (entries present in every file)."""
    res = [json.loads(Path(f).read_text()) for f in files]
    if not res:
        return {}
    entries = [e for e in res[0]["entries"] if all(e in r["entries"] for r in res)]
    out: dict[str, dict[str, dict[str, float]]] = {}
    for e in entries:
        out[e] = {}
        for m in metrics:
            vals = [r["entries"][e]["metrics"].get(m, {}).get("mean") for r in res]
            if any(v is None for v in vals):
                continue
            a = np.asarray(vals, dtype=float)
            out[e][m] = {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if len(a) > 1
                         else 0.0, "min": float(a.min()), "max": float(a.max()), "n": len(a)}
    return out


def paired_comparison(file_a: str | Path, file_b: str | Path, entry: str = "paper2022",
                      metrics: tuple[str, ...] = ("itae", "settling_time", "control_energy",
                                                  "chatter", "steady_state_error_deg",
                                                  "peak_torque"),
                      resamples: int = 2000, seed: int = 0) -> dict[str, dict[str, float]]:
    """Per-seed paired differences ``a − b`` on one entry of two result files (the same
    test seeds; every metric here is lower-is-better).

    Returns:
        ``{metric: {"mean_a", "mean_b", "mean_diff", "ci95": [lo, hi] (bootstrap of the
        mean difference), "wins_a" (seeds with a < b), "n"}}``.

    Raises:
        ValueError: the files were run on different seeds of ``entry``.
    """
    ra, rb = (json.loads(Path(f).read_text())["entries"][entry] for f in (file_a, file_b))
    if ra["seeds"] != rb["seeds"]:
        raise ValueError(f"paired_comparison: {file_a} and {file_b} ran different seeds of "
                         f"{entry!r}")
    rng = np.random.default_rng(seed)
    out: dict[str, dict[str, float]] = {}
    for m in metrics:
        if m not in ra["per_seed"] or m not in rb["per_seed"]:
            continue
        a, b = np.asarray(ra["per_seed"][m]), np.asarray(rb["per_seed"][m])
        d = a - b
        boots = d[rng.integers(0, len(d), (resamples, len(d)))].mean(axis=1)
        lo, hi = np.percentile(boots, [2.5, 97.5])
        out[m] = {"mean_a": float(a.mean()), "mean_b": float(b.mean()),
                  "mean_diff": float(d.mean()), "ci95": [float(lo), float(hi)],
                  "wins_a": int((a < b).sum()), "n": int(len(d))}
    return out



def sign_test(d: np.ndarray) -> float:
    """Exact two-sided sign test of the median of paired differences ``d`` being 0.

    Zero differences are dropped; with ``n`` non-zero differences of which ``k`` are
    positive, ``p = min(1, 2 · P[X ≤ min(k, n − k)])`` for ``X ~ Binomial(n, 1/2)``
    (1.0 when every difference is zero).
    """
    d = np.asarray(d, dtype=float)
    n = int((d != 0).sum())
    if n == 0:
        return 1.0
    k = int(min((d > 0).sum(), (d < 0).sum()))
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0 ** n
    return float(min(1.0, 2.0 * tail))


def paired_seed_comparison(files_a: list[str | Path], files_b: list[str | Path], entry: str,
                           metrics: tuple[str, ...] = ("success", "itae",
                                                       "steady_state_error_deg",
                                                       "control_energy"),
                           higher_is_better: tuple[str, ...] = ("success",),
                           resamples: int = 2000, seed: int = 0
                           ) -> dict[str, dict[str, Any]]:
    """Recipe a against recipe b on the same test seeds of ``entry``, over training seeds.

    ``files_a`` / ``files_b`` are result files of the two recipes, one per training seed
    (the two lists may differ in length; the recipes are trained independently, so file k
    of a is not paired with file k of b). For each test seed j the statistic is
    ``d_j = mean_k a_kj − mean_k b_kj`` (the training-seed mean of each recipe, then the
    paired difference).

    Returns:
        ``{metric: {"mean_a", "mean_b", "mean_diff" (mean of d_j), "ci95" (percentile
        bootstrap of the mean of d_j over test seeds), "ci95_seeds" (two-level bootstrap:
        training seeds of each recipe resampled independently, test seeds jointly),
        "better_a" / "better_b" (test seeds where a / b is better, by ``higher_is_better``),
        "ties", "sign_p" (exact two-sided :func:`sign_test` on d_j), "per_seed_a" /
        "per_seed_b" (each training seed's test-seed mean), "n" (test seeds)}}``.
        Metrics missing from any file are left out.

    Raises:
        ValueError: a list is empty, or the files ran different seeds of ``entry``.
    """
    if not files_a or not files_b:
        raise ValueError("paired_seed_comparison: files_a and files_b must be non-empty")
    runs = [json.loads(Path(f).read_text())["entries"][entry] for f in [*files_a, *files_b]]
    seeds = runs[0]["seeds"]
    for f, r in zip([*files_a, *files_b], runs):
        if r["seeds"] != seeds:
            raise ValueError(f"paired_seed_comparison: {f} ran other seeds of {entry!r} than "
                             f"{(files_a or files_b)[0]}")
    ra, rb = runs[:len(files_a)], runs[len(files_a):]
    rng = np.random.default_rng(seed)
    n = len(seeds)
    out: dict[str, dict[str, Any]] = {}
    for m in metrics:
        if not all(m in r["per_seed"] for r in runs):
            continue
        a = np.asarray([r["per_seed"][m] for r in ra], dtype=float)  # (K_a, n)
        b = np.asarray([r["per_seed"][m] for r in rb], dtype=float)  # (K_b, n)
        d = a.mean(axis=0) - b.mean(axis=0)
        idx = rng.integers(0, n, (resamples, n))
        boots = d[idx].mean(axis=1)
        ka = rng.integers(0, len(a), (resamples, len(a)))
        kb = rng.integers(0, len(b), (resamples, len(b)))
        two = np.array([(a[ka[r]][:, idx[r]].mean() - b[kb[r]][:, idx[r]].mean())
                        for r in range(resamples)])
        sgn = 1.0 if m in higher_is_better else -1.0
        out[m] = {"mean_a": float(a.mean()), "mean_b": float(b.mean()),
                  "mean_diff": float(d.mean()),
                  "ci95": [float(x) for x in np.percentile(boots, [2.5, 97.5])],
                  "ci95_seeds": [float(x) for x in np.percentile(two, [2.5, 97.5])],
                  "better_a": int((sgn * d > 0).sum()), "better_b": int((sgn * d < 0).sum()),
                  "ties": int((d == 0).sum()), "sign_p": sign_test(d),
                  "per_seed_a": [float(x) for x in a.mean(axis=1)],
                  "per_seed_b": [float(x) for x in b.mean(axis=1)], "n": n}
    return out


def seed_stats(files: list[Path], entry: str, metric: str
               ) -> tuple[dict[str, float] | None, int]:
    """``(seed_summary's stats of metric on entry, or None; how many files refused it)``."""
    res = [json.loads(Path(f).read_text()) for f in files]
    refused = sum(entry in r.get("refused", {}) for r in res)
    s = seed_summary(files, metrics=(metric,)).get(entry, {}).get(metric)
    return s, refused


def seed_cell(files: list[Path], entry: str, metric: str) -> str:
    """A table cell: ``mean ± std`` across the files, "refused" when every file refused the
    entry, "–" when none has it."""
    s, refused = seed_stats(files, entry, metric)
    if s is None:
        return "refused" if refused == len(files) and files else "–"
    if metric == "success":
        return f"{s['mean']:.2f} ± {s['std']:.2f}"
    return f"{fmt(s['mean'])} ± {fmt(s['std'], 2)}"


def expert_value(suite: str, entry: str, metric: str) -> float | None:
    """The entry's expert (``SuiteEntry.expert``) on it: its packaged reference's mean
    (None: no reference file or no such entry in it)."""
    from uav_attitude_env.evaluation.leaderboard import REFERENCES_DIR
    from uav_attitude_env.suites import get_suite

    f = REFERENCES_DIR / suite / f"{get_suite(suite).entry(entry).expert}.json"
    if not f.is_file():
        return None
    e = json.loads(f.read_text())["entries"].get(entry)
    return None if e is None else float(e["metrics"][metric]["mean"])
