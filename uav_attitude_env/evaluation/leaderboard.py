"""Leaderboard: validate result files, normalise, write Markdown and a static HTML page.

**Normalised score** (D4RL style, per entry, on mean ITAE over the test seeds)::

    score_e(p) = (ITAE_e(zero) − ITAE_e(p)) / (ITAE_e(zero) − ITAE_e(expert_e))

so the zero policy scores 0 and the entry's reference expert (``SuiteEntry.expert``:
``fntsmc``; ``fntsmc-quadrotor`` on the quadrotor entry) scores 1; higher is better and
> 1 beats the expert. The leaderboard's **score** is the mean over the suite's core
entries. Because the zero policy's ITAE is ~200× the expert's, every working controller
lands in 0.9–1.0 on this linear scale; the **log-score** applies the same normalisation to
``ln ITAE`` and separates them. The references are taken from the result files given (policy ids ``zero`` and
the experts); without them the normalised columns show "–".

Robustness curves use the suite's sweep entries (``SuiteEntry.sweep``): success rate and
mean ITAE against the disturbance scale and against the inertia uncertainty.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import Any

from uav_attitude_env.evaluation.runner import RESULT_FORMAT
from uav_attitude_env.metrics import METRIC_INFO
from uav_attitude_env.suites import SUITES

__all__ = ["ResultFileError", "load_result", "load_results", "normalised_scores",
           "markdown_table", "score_table", "write_leaderboard"]

#: raw metrics shown per entry
RAW_METRICS = ("success", "settling_time", "itae", "steady_state_error_deg", "peak_torque",
               "control_energy", "chatter", "saturation_fraction", "consensus_error_deg",
               "observer_error")


class ResultFileError(ValueError):
    """A result file is unreadable, malformed, or from a different suite definition."""


def load_result(path: str | Path) -> dict[str, Any]:
    """Read and validate one result file.

    Raises:
        ResultFileError: naming the file: not JSON, wrong format, missing fields, or a suite
            hash that differs from the registered suite of the same name.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ResultFileError(f"{path}: not a readable JSON result file ({e})") from None
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ResultFileError(f"{path}: not an evaluation result (format {got!r}, expected "
                              f"{RESULT_FORMAT!r})")
    try:
        suite, pol, entries = data["suite"], data["policy"], data["entries"]
        name, h = suite["name"], suite["hash"]
        pol["policy_id"]
        for en, e in entries.items():
            for m, v in e["metrics"].items():
                if not (isinstance(v["mean"], (int, float)) and math.isfinite(v["mean"])):
                    raise ResultFileError(f"{path}: entry {en!r} metric {m!r} has a non-numeric mean")
    except (KeyError, TypeError, AttributeError) as e:
        raise ResultFileError(f"{path}: malformed result, missing or invalid field {e}") from None
    if name in SUITES and SUITES[name].hash != h:
        raise ResultFileError(
            f"{path}: suite hash mismatch for suite {name!r}: the file has {h[:12]}…, this "
            f"code defines {SUITES[name].hash[:12]}… (re-run the evaluation with this version)")
    data["_path"] = str(path)
    return data


def load_results(paths: list[str | Path]) -> list[dict[str, Any]]:
    """Load several results; they must share one suite hash (error names the file)."""
    if not paths:
        raise ResultFileError("no result files given")
    res = [load_result(p) for p in paths]
    h0 = res[0]["suite"]["hash"]
    for r in res[1:]:
        if r["suite"]["hash"] != h0:
            raise ResultFileError(
                f"{r['_path']}: suite hash {r['suite']['hash'][:12]}… differs from "
                f"{res[0]['_path']} ({h0[:12]}…); results of different suite definitions "
                "cannot be mixed")
    return res


def _mean(r: dict, entry: str, metric: str) -> float | None:
    try:
        return float(r["entries"][entry]["metrics"][metric]["mean"])
    except KeyError:
        return None


def _entry_meta(results: list[dict]) -> list[dict[str, Any]]:
    """Entries in suite order with core/sweep/expert (from the registered suite if known)."""
    name = results[0]["suite"]["name"]
    if name in SUITES:
        return [{"name": e.name, "core": e.core, "sweep": e.sweep, "expert": e.expert}
                for e in SUITES[name].entries]
    seen: dict[str, dict] = {}
    for r in results:
        for en, e in r["entries"].items():
            seen.setdefault(en, {"name": en, "core": e.get("core", True),
                                 "sweep": tuple(e["sweep"]) if e.get("sweep") else None,
                                 "expert": "fntsmc"})
    return list(seen.values())


def normalised_scores(results: list[dict], metric: str = "itae", zero_id: str = "zero",
                      log: bool = False) -> dict[str, dict[str, float | None]]:
    """``{policy_id: {entry: score, ..., "score": mean over core entries}}``.

    With ``log=True`` the score is computed on ``ln(metric)`` (see module docstring).
    """
    by_id = {r["policy"]["policy_id"]: r for r in results}
    meta = _entry_meta(results)
    out: dict[str, dict[str, float | None]] = {}
    for pid, r in by_id.items():
        row: dict[str, float | None] = {}
        for m in meta:
            en = m["name"]
            z = _mean(by_id[zero_id], en, metric) if zero_id in by_id else None
            x = _mean(by_id[m["expert"]], en, metric) if m["expert"] in by_id else None
            v = _mean(r, en, metric)
            if log and None not in (z, x, v):
                z, x, v = (math.log(max(a, 1e-12)) for a in (z, x, v))
            row[en] = None if None in (z, x, v) or z == x else (z - v) / (z - x)
        core = [row[m["name"]] for m in meta if m["core"]]
        row["score"] = None if not core or None in core else sum(core) / len(core)
        out[pid] = row
    return out


def _fmt(v: float | None, metric: str = "") -> str:
    if v is None:
        return "–"
    if metric in ("success", "saturation_fraction"):
        return f"{100 * v:.0f} %"
    if v == 0:
        return "0"
    a = abs(v)
    return f"{v:.3g}" if 1e-2 <= a < 1e4 else f"{v:.2e}"


def _score(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def _order(results: list[dict], scores: dict) -> list[dict]:
    def key(r):
        v = scores[r["policy"]["policy_id"]]["score"]
        return -(v if v is not None else -math.inf)

    return sorted(results, key=key)


def markdown_table(results: list[dict], metric: str = "itae") -> str:
    """The headline table: normalised scores (linear and log), success per core entry."""
    scores = normalised_scores(results, metric)
    logs = normalised_scores(results, metric, log=True)
    meta = [m for m in _entry_meta(results) if m["core"]]
    head = ["policy", "score", "log-score", "success"] + [m["name"] for m in meta]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in _order(results, logs):
        pid = r["policy"]["policy_id"]
        succ = [_mean(r, m["name"], "success") for m in meta]
        succ_v = None if None in succ else sum(succ) / len(succ)
        cells = [f"`{pid}`", _score(scores[pid]["score"]), _score(logs[pid]["score"]),
                 _fmt(succ_v, "success")]
        cells += [_fmt(v, "success") for v in succ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def score_table(results: list[dict], metric: str = "itae", log: bool = False) -> str:
    """Normalised score per core entry (linear or log)."""
    scores = normalised_scores(results, metric, log=log)
    meta = [m for m in _entry_meta(results) if m["core"]]
    head = ["policy", "score"] + [m["name"] for m in meta]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in _order(results, scores):
        pid = r["policy"]["policy_id"]
        cells = [f"`{pid}`", _score(scores[pid]["score"])]
        cells += [_score(scores[pid][m["name"]]) for m in meta]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _raw_tables(results: list[dict]) -> str:
    parts = []
    for m in _entry_meta(results):
        en = m["name"]
        rows = [r for r in results if en in r["entries"]]
        if not rows:
            continue
        cols = [k for k in RAW_METRICS if any(k in r["entries"][en]["metrics"] for r in rows)]
        head = ["policy"] + [f"{k} [{METRIC_INFO[k][0]}]" for k in cols]
        lines = [f"### {en}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            ms = r["entries"][en]["metrics"]
            cells = [f"`{r['policy']['policy_id']}`"]
            for k in cols:
                if k not in ms:
                    cells.append("–")
                    continue
                lo, hi = ms[k]["ci95"]
                cells.append(f"{_fmt(ms[k]['mean'], k)} [{_fmt(lo, k)}, {_fmt(hi, k)}]")
            lines.append("| " + " | ".join(cells) + " |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def _sweeps(results: list[dict]) -> dict[str, list[tuple[float, str]]]:
    axes: dict[str, list[tuple[float, str]]] = {}
    for m in _entry_meta(results):
        if m["sweep"]:
            axes.setdefault(m["sweep"][0], []).append((float(m["sweep"][1]), m["name"]))
    return {k: sorted(v) for k, v in axes.items()}


def _plots(results: list[dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    files = []
    meta = [m for m in _entry_meta(results) if m["core"]]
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
            ax.bar(x + j * w - 0.4 + w / 2, mean, w, yerr=[lo, hi], label=pids[j], capsize=2)
        ax.set_xticks(x, [m["name"] for m in meta], rotation=20, ha="right", fontsize=8)
        ax.set_ylabel(f"{metric} [{METRIC_INFO[metric][0]}]")
        if log:
            ax.set_yscale("log")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_title(f"{metric} per scenario (mean, 95 % bootstrap CI over test seeds)")
        fig.tight_layout()
        name = f"bars_{metric}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        files.append(name)
    for axis, pts in _sweeps(results).items():
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
        for r in results:
            xs = [v for v, en in pts if en in r["entries"]]
            ens = [en for v, en in pts if en in r["entries"]]
            axs[0].plot(xs, [_mean(r, en, "success") for en in ens], "o-", label=r["policy"]["policy_id"])
            axs[1].plot(xs, [_mean(r, en, "itae") for en in ens], "o-")
        axs[0].set_ylabel("success rate")
        axs[0].set_ylim(-0.05, 1.05)
        axs[1].set_ylabel("ITAE [deg·s²]")
        axs[1].set_yscale("log")
        for a in axs:
            a.set_xlabel(axis.replace("_", " "))
        axs[0].legend(fontsize=7)
        fig.suptitle(f"robustness against {axis.replace('_', ' ')}")
        fig.tight_layout()
        name = f"robustness_{axis}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        files.append(name)
    return files


def _n_seeds(results: list[dict]) -> str:
    ns = {len(e["seeds"]) for r in results for e in r["entries"].values()}
    return "/".join(str(n) for n in sorted(ns))


def write_leaderboard(paths: list[str | Path], out: str | Path, metric: str = "itae",
                      plots: bool = True, title: str | None = None) -> dict[str, Path]:
    """Validate ``paths`` and write ``leaderboard.md``, ``index.html`` and PNGs to ``out``."""
    results = load_results(paths)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = results[0]["suite"]
    table = markdown_table(results, metric)
    sweeps = _sweeps(results)
    sweep_md = []
    for axis, pts in sweeps.items():
        head = ["policy"] + [f"{v:g}" for v, _ in pts]
        lines = [f"### {axis.replace('_', ' ')}: success / ITAE", "",
                 "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in results:
            cells = [f"`{r['policy']['policy_id']}`"]
            for _, en in pts:
                su, it = _mean(r, en, "success"), _mean(r, en, "itae")
                cells.append("–" if su is None else f"{_fmt(su, 'success')} / {_fmt(it)}")
            lines.append("| " + " | ".join(cells) + " |")
        sweep_md.append("\n".join(lines))
    intro = (f"Suite `{s['name']}` (hash `{s['hash'][:16]}`), split `{s['split']}`, "
             f"mean over {_n_seeds(results)} test seeds per scenario. "
             f"**score** = mean over the core scenarios of the normalised mean {metric.upper()} "
             f"(zero policy = 0, reference expert = 1, D4RL style); **log-score** = the same on "
             f"ln {metric.upper()}; **success** = fraction of episodes that did not diverge and "
             "kept every follower within 1° over the final window (last 5 s; last 2.5 s for "
             "the 5 s quadrotor episodes), overall and per core scenario. "
             f"{metric.upper()} rewards fast convergence only: read control energy, chatter and "
             "saturation in the raw tables alongside it.")
    md = "\n\n".join([f"# Leaderboard (suite {s['name']})", intro, table,
                      f"## Normalised {metric.upper()} per scenario", score_table(results, metric),
                      f"## Normalised ln {metric.upper()} per scenario",
                      score_table(results, metric, log=True),
                      "## Robustness sweeps", *sweep_md,
                      "## Raw metrics (mean [95 % CI])", _raw_tables(results)]) + "\n"
    paths_out = {"markdown": out / "leaderboard.md"}
    paths_out["markdown"].write_text(md)
    imgs = _plots(results, out) if plots else []
    body = "".join(f'<p><img src="{html.escape(f)}" alt="{html.escape(f)}"></p>\n' for f in imgs)
    page = (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>uav-attitude-env leaderboard {html.escape(s['name'])}</title>"
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}"
        "pre{white-space:pre-wrap;font-size:12px}</style></head><body>"
        f"<h1>Leaderboard, suite {html.escape(s['name'])}</h1><p>{html.escape(intro)}</p>"
        f"<pre>{html.escape(table)}</pre>{body}"
        f"<h2>All tables</h2><pre>{html.escape(md)}</pre></body></html>\n")
    paths_out["html"] = out / "index.html"
    paths_out["html"].write_text(page)
    return paths_out
