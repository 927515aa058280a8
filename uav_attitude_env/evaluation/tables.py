"""The leaderboard's tables: every view of the ranking as rows of cells, rendered as
Markdown here and as HTML by :mod:`~uav_attitude_env.evaluation.page` from the same rows.

The numbers come from :mod:`~uav_attitude_env.evaluation.scoring` (validation, the
ranking and every score); this module chooses and formats them.
"""

from __future__ import annotations

import math

from uav_attitude_env.evaluation.scoring import (
    RHO,
    SOLVED_AT,
    cost_scores,
    energy_ratio,
    entry_mean,
    entry_meta,
    normalised_scores,
    order_by,
    ranked,
    solved_entries,
    success_mean,
    sweeps,
)
from uav_attitude_env.metrics import METRIC_INFO

__all__ = ["RAW_METRICS", "Cell", "View", "views", "markdown_table", "format_number",
           "md_cell", "is_number"]

#: raw metrics shown per entry
RAW_METRICS = ("success", "settling_time", "itae", "steady_state_error_deg", "peak_torque",
               "control_energy", "chatter", "saturation_fraction", "consensus_error_deg",
               "observer_error", "torque_variation", "smoothness", "state_cost", "effort_cost")


def format_number(v: float | None, digits: int = 3) -> str:
    """Compact number for tables: ``digits`` significant digits in [0.01, 10⁴), two-digit
    scientific notation outside; "–" for None or NaN."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if v == 0:
        return "0"
    a = abs(v)
    return f"{v:.{digits}g}" if 1e-2 <= a < 1e4 else f"{v:.2e}"


def _fmt(v: float | None, metric: str = "") -> str:
    if v is not None and metric in ("success", "saturation_fraction"):
        return f"{100 * v:.0f} %"
    return format_number(v)


def _score(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


# ======================================================================================
# Views: one table each, rendered as Markdown and as HTML from the same rows
# ======================================================================================

#: a cell: (text, sort value or None); the first cell of a row is the policy id
Cell = tuple[str, float | None]


class View:
    """One leaderboard table: ``headers`` and ``rows`` of :data:`Cell` (first column: the
    policy), with a heading and a caption."""

    def __init__(self, key: str, heading: str, caption: str, headers: list[str],
                 rows: list[list[Cell]]) -> None:
        self.key, self.heading, self.caption = key, heading, caption
        self.headers, self.rows = headers, rows

    def markdown(self) -> str:
        lines = ["| " + " | ".join(self.headers) + " |", "|" + "---|" * len(self.headers)]
        for r in self.rows:
            lines.append("| " + " | ".join([f"`{md_cell(r[0][0])}`"] + [c[0] for c in r[1:]]) + " |")
        return "\n".join(lines)


def _c(text: str, value: float | None) -> Cell:
    return (text, None if value is None or not math.isfinite(value) else float(value))


def views(results: list[dict], metric: str = "itae") -> list[View]:
    """Every table of the leaderboard, in page order: overall, normalised score per
    scenario (linear, log), robustness sweeps, raw metrics with 95 % CIs per scenario."""
    scores = normalised_scores(results, metric)
    logs = normalised_scores(results, metric, log=True)
    costs = cost_scores(results)
    meta = entry_meta(results)
    core = [m["name"] for m in meta if m["core"]]
    M = metric.upper()
    out = []
    energy = energy_ratio(results)
    rows = []
    for k, r in enumerate(ranked(results), 1):
        pid = r["policy"]["policy_id"]
        sv = success_mean(r, core)
        ns = solved_entries(r, results)
        en = energy[pid]
        sat, sm = (_core_mean(r, core, m) for m in ("saturation_fraction", "smoothness"))
        row = [_c(pid, None), _c(str(k), k), _c(f"{ns}/{len(core)}", ns),
               _c(_fmt(sv, "success"), sv), _c(_score(costs[pid]["score"]), costs[pid]["score"]),
               _c(_score(scores[pid]["score"]), scores[pid]["score"]),
               _c(_score(logs[pid]["score"]), logs[pid]["score"]),
               _c("–" if en is None else f"{en:.2g}×", en),
               _c(_fmt(sat, "saturation_fraction"), sat), _c(format_number(sm), sm)]
        row += [_c(_fmt(v, "success"), v) for v in (entry_mean(r, n, "success") for n in core)]
        rows.append(row)
    out.append(View(
        "overall", "Overall",
        f"ranked by: core scenarios solved (≥ {SOLVED_AT:.0%} of episodes succeed), then "
        f"success anywhere, then score = normalised cost J = ∫(θ² + ρ‖u/u_max‖²)dt, ρ = "
        f"{RHO:g} rad² (zero = 0, expert = 1), mean over the core scenarios; {M} score and "
        f"log-score: normalised {M} and ln {M}; energy: control energy over the expert's "
        "(geometric mean); saturated and smoothness (torque spectrum's amplitude-weighted "
        "mean frequency): mean over the core scenarios; success per core scenario",
        ["policy", "rank", "solved", "success", "score", f"{M} score", "log-score", "energy",
         "saturated", "smoothness [Hz]"] + core, rows))
    rows = [[_c(r["policy"]["policy_id"], None),
             _c(_score(costs[r["policy"]["policy_id"]]["score"]),
                costs[r["policy"]["policy_id"]]["score"])]
            + [_c(_score(costs[r["policy"]["policy_id"]][n]), costs[r["policy"]["policy_id"]][n])
               for n in core] for r in order_by(results, costs)]
    out.append(View("costs", "Normalised cost per scenario",
                    f"(J(zero) − J) / (J(zero) − J(expert)), J = ∫(θ² + ρ‖u/u_max‖²)dt, "
                    f"ρ = {RHO:g} rad², per core scenario", ["policy", "score"] + core, rows))
    for key, table, label in (("scores", scores, M), ("log-scores", logs, f"ln {M}")):
        rows = [[_c(r["policy"]["policy_id"], None),
                 _c(_score(table[r["policy"]["policy_id"]]["score"]),
                    table[r["policy"]["policy_id"]]["score"])]
                + [_c(_score(table[r["policy"]["policy_id"]][n]),
                      table[r["policy"]["policy_id"]][n]) for n in core]
                for r in order_by(results, table)]
        out.append(View(key, f"Normalised {label} per scenario",
                        f"(zero − {label}) / (zero − expert) per core scenario",
                        ["policy", "score"] + core, rows))
    for axis, pts in sweeps(results).items():
        rows = []
        for r in results:
            row = [_c(r["policy"]["policy_id"], None)]
            for _, en in pts:
                su, it = entry_mean(r, en, "success"), entry_mean(r, en, "itae")
                row.append(_c("–" if su is None else f"{_fmt(su, 'success')} / {_fmt(it)}", su))
            rows.append(row)
        out.append(View(f"sweep-{axis}", f"Robustness: {axis.replace('_', ' ')}",
                        "success / ITAE at each value of the sweep",
                        ["policy"] + [f"{v:g}" for v, _ in pts], rows))
    for m in meta:
        en = m["name"]
        have = [r for r in results if en in r["entries"]]
        if not have:
            continue
        cols = [k for k in RAW_METRICS if any(k in r["entries"][en]["metrics"] for r in have)]
        rows = []
        for r in have:
            ms = r["entries"][en]["metrics"]
            row = [_c(r["policy"]["policy_id"], None)]
            for k in cols:
                if k not in ms:
                    row.append(_c("–", None))
                    continue
                lo, hi = ms[k]["ci95"]
                row.append(_c(f"{_fmt(ms[k]['mean'], k)} [{_fmt(lo, k)}, {_fmt(hi, k)}]",
                              ms[k]["mean"]))
            rows.append(row)
        out.append(View(f"raw-{en}", f"Raw metrics: {en}", "mean [95 % bootstrap CI] over "
                        "the test seeds", ["policy"] + [f"{k} [{METRIC_INFO[k][0]}]"
                                                        for k in cols], rows))
    return out


def _core_mean(r: dict, core: list[str], metric: str) -> float | None:
    vals = [entry_mean(r, n, metric) for n in core]
    return None if not vals or None in vals else sum(vals) / len(vals)


def markdown_table(results: list[dict], metric: str = "itae") -> str:
    """The headline table (the overall view) as Markdown."""
    return views(results, metric)[0].markdown()


def is_number(x) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def md_cell(text: str) -> str:
    """A string safe inside a Markdown table cell or code span."""
    return "".join(" " if ord(ch) < 0x20 else ch for ch in str(text)).replace(
        "`", "'").replace("|", "/")
