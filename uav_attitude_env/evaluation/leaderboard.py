"""Leaderboard rendering: Markdown tables, a static HTML page and plots.

Everything it shows is computed in :mod:`uav_attitude_env.evaluation.scoring` (the one
definition of validation and of the scores); this module only formats. The public names
of the scoring module are re-exported here for existing callers.

Robustness curves use the suite's sweep entries (``SuiteEntry.sweep``): success rate and
mean ITAE against the disturbance scale and against the inertia uncertainty.
"""

from __future__ import annotations

import datetime
import html
import math
import os
from pathlib import Path

from uav_attitude_env.evaluation.scoring import (
    REFERENCES_DIR,
    RHO,
    SOLVED_AT,
    ResultFileError,
    cost,
    cost_scores,
    energy_ratio,
    entry_mean,
    entry_meta,
    load_result,
    load_results,
    normalised_scores,
    order_by,
    ranked,
    reference_ids,
    screen,
    solved_entries,
    success_mean,
    sweeps,
    with_references,
)
from uav_attitude_env.metrics import METRIC_INFO

__all__ = ["ResultFileError", "load_result", "load_results", "normalised_scores",
           "markdown_table", "views", "View", "write_leaderboard", "reference_ids",
           "with_references", "REFERENCES_DIR", "html_page", "energy_ratio",
           "format_number", "load_board", "href", "write_overview", "plain_text",
           "pareto_points"]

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
            lines.append("| " + " | ".join([f"`{_md(r[0][0])}`"] + [c[0] for c in r[1:]]) + " |")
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


# ======================================================================================
# Plots
# ======================================================================================


def _plots(results: list[dict], out: Path, fronts: list[dict] | None = None
           ) -> list[tuple[str, str]]:
    """Write the PNGs; return ``[(file name, alt text)]``. Every submitted string (ids,
    entry and axis names) goes through :func:`plain_text` and TeX is off, so none is
    parsed as mathtext."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with plt.rc_context({"text.usetex": False}):
        return _draw_plots(results, out, plt) + _pareto_plots(results, fronts or [], out, plt)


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
        if isinstance(g, dict) and _isnum(g.get("multiplier")) and isinstance(
                g.get("expert"), str) and x is not None and v is not None and x > 0 and v > 0:
            lines.setdefault(g["expert"], []).append((float(g["multiplier"]), x, v))
    return pts, {k: sorted(v, key=lambda p: p[1]) for k, v in lines.items()}


def _isnum(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _pareto_plots(results: list[dict], fronts: list[dict], out: Path, plt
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


def _draw_plots(results: list[dict], out: Path, plt) -> list[tuple[str, str]]:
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


def _n_seeds(results: list[dict]) -> str:
    ns = {len(e["seeds"]) for r in results for e in r["entries"].values()}
    return "/".join(str(n) for n in sorted(ns))


# ======================================================================================
# Pages
# ======================================================================================

_CSS = """
body{font-family:system-ui,sans-serif;margin:0 auto;padding:0 12px;max-width:1200px;
line-height:1.45;color:#1b1b1b}
header p{color:#444}
.wrap{overflow-x:auto;max-width:100%;margin:0 0 1.5em}
table{border-collapse:collapse;font-size:13px;white-space:nowrap}
caption{caption-side:top;text-align:left;font-size:12px;color:#555;padding:4px 0}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}
th:first-child,td:first-child{text-align:left}
th{background:#f1f3f5;cursor:pointer;user-select:none}
th[aria-sort=ascending]::after{content:" \\25B2"}
th[aria-sort=descending]::after{content:" \\25BC"}
tr.ref td:first-child::after{content:" (reference)";color:#777;font-size:11px}
td a{font-size:11px;margin-left:6px}
img{max-width:100%;height:auto}
code{background:#f4f4f4;padding:0 3px}
""".strip()

# Sort a table by the clicked column: numbers by data-v (empty cells last), text by text.
_JS = """
document.querySelectorAll('table.sortable').forEach(function(t){
  t.querySelectorAll('th').forEach(function(th,i){
    th.tabIndex=0;
    function go(){
      var asc=th.getAttribute('aria-sort')!=='ascending';
      t.querySelectorAll('th').forEach(function(h){h.removeAttribute('aria-sort');});
      th.setAttribute('aria-sort',asc?'ascending':'descending');
      var body=t.tBodies[0],rows=Array.prototype.slice.call(body.rows);
      rows.sort(function(a,b){
        var x=a.cells[i],y=b.cells[i],u=x.getAttribute('data-v'),w=y.getAttribute('data-v');
        if(u!==null||w!==null){
          if(u===null||u==='')return 1; if(w===null||w==='')return -1;
          return asc?u-w:w-u;}
        var c=x.textContent.localeCompare(y.textContent);return asc?c:-c;});
      rows.forEach(function(r){body.appendChild(r);});}
    th.addEventListener('click',go);
    th.addEventListener('keydown',function(e){if(e.key==='Enter')go();});
  });
});
""".strip()


def _rel(target: str | Path, out: Path) -> str:
    return Path(os.path.relpath(Path(target).resolve(), out.resolve())).as_posix()


def _view_html(v: View, links: dict[str, str], refs: set[str]) -> str:
    e = html.escape
    head = "".join(f"<th scope='col'>{e(h)}</th>" for h in v.headers)
    body = []
    for row in v.rows:
        pid = row[0][0]
        cells = [f"<td>{e(pid)}{links.get(pid, '')}</td>"]
        for text, val in row[1:]:
            dv = "" if val is None else repr(val)
            cells.append(f"<td data-v='{dv}'>{e(text)}</td>")
        cls = " class='ref'" if pid in refs else ""
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    return (f"<h2 id='{e(v.key)}'>{e(v.heading)}</h2>\n<div class='wrap'><table "
            f"class='sortable' id='table-{e(v.key)}'><caption>{e(v.caption)}</caption>"
            f"<thead><tr>{head}</tr></thead><tbody>\n" + "\n".join(body)
            + "\n</tbody></table></div>")


def href(path: str) -> str:
    """A link target that cannot leave the page's folder tree or run script: a relative
    POSIX path, percent-encoded (``:`` too, so ``javascript:…`` is only a file name), or
    ``""`` when the path is absolute."""
    from urllib.parse import quote

    p = str(path)
    if not p or p.startswith(("/", "\\")) or any(ord(ch) < 0x20 for ch in p):
        return ""
    return quote(p, safe="/-_.~")


def _link(text: str, target: str) -> str:
    h = href(target)
    return f"<a href='{html.escape(h)}'>{html.escape(text)}</a>" if h else ""


def html_page(results: list[dict], out: Path, title: str, intro: str, metric: str,
              images: list[tuple[str, str]], configs: dict[str, str], date: str,
              apart: list[tuple[dict, str]] | None = None) -> str:
    """The static leaderboard page: a sortable ``<table>`` per view, each policy linked to
    its result JSON and its config, the plots with alt text, the result files set apart
    with their reason; no external resources, every string escaped, every link a
    percent-encoded relative path (:func:`href`)."""
    e = html.escape
    s = results[0]["suite"]
    links = {}
    for r in results:
        pid = r["policy"]["policy_id"]
        links[pid] = _link("result", _rel(r["_path"], out)) + _link("config", configs[pid])
    refs = {r["policy"]["policy_id"] for r in results if r.get("_reference")}
    vs = views(results, metric)
    main = [v for v in vs if not v.key.startswith("raw-")]
    raw = [v for v in vs if v.key.startswith("raw-")]
    nav = " · ".join(f"<a href='#{e(href(v.key))}'>{e(v.heading)}</a>" for v in main)
    if raw:
        nav += "; raw metrics with CIs: " + " · ".join(
            f"<a href='#{e(href(v.key))}'>{e(v.key[4:])}</a>" for v in raw)
    imgs = "\n".join(f"<figure><img src='{e(href(f))}' alt='{e(alt)}'></figure>"
                     for f, alt in images if href(f))
    set_apart = ""
    if apart:
        items = "".join(f"<li><code>{e(r['policy']['policy_id'])}</code> "
                        f"({e(Path(r['_path']).name)}): {e(why)}</li>" for r, why in apart)
        set_apart = (f"\n<h2 id='set-apart'>Set apart ({len(apart)})</h2>\n<p>Result files "
                     "not produced under the suite, not ranked:</p><ul>" + items + "</ul>")
    return (
        "<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{e(title)}</title><style>{_CSS}</style></head><body>\n"
        f"<header><h1>{e(title)}</h1><p>Suite <code>{e(s['name'])}</code>, hash "
        f"<code>{e(s['hash'][:16])}</code>, split <code>{e(s['split'])}</code>; "
        f"generated {e(date)}. {len(results)} policies.</p><p>{e(intro)}</p>"
        f"<p>Tables: {nav}. Click a column header to sort.</p></header>\n"
        + "\n".join(_view_html(v, links, refs) for v in vs)
        + (f"\n<h2 id='plots'>Plots</h2>\n{imgs}" if imgs else "")
        + set_apart
        + f"\n<script>{_JS}</script>\n</body></html>\n")


def _config_name(pid: str, taken: set[str]) -> str:
    """A file name for a policy's config: the id itself when it is plain, else a
    sanitised id plus a hash of it (so distinct ids never share a file)."""
    import hashlib

    name = "".join(ch if ch.isascii() and (ch.isalnum() or ch in "-_") else "_"
                   for ch in pid)[:60]
    if name != pid or name in taken:
        name = f"{name}-{hashlib.sha256(pid.encode()).hexdigest()[:10]}"
    taken.add(name)
    return name


def load_board(paths: list[str | Path], references: bool = True, split: str | None = None
               ) -> tuple[list[dict], list[tuple[dict, str]]]:
    """Load, verify (:func:`~uav_attitude_env.evaluation.scoring.screen`) and complete
    with the packaged references: ``(ranked results, [(result, reason set apart)])``.

    Raises:
        ResultFileError: a file is unreadable or malformed, or none can be ranked.
    """
    results, apart = screen(load_results(paths), split)
    if not results:
        raise ResultFileError("no result file can be ranked: " + "; ".join(
            f"{r['_path']}: {why}" for r, why in apart))
    if references:
        results = with_references(results, apart=apart)
    return results, apart


def write_leaderboard(paths: list[str | Path], out: str | Path, metric: str = "itae",
                      plots: bool = True, title: str | None = None,
                      references: bool = True, split: str | None = None,
                      fronts: list[str | Path] | None = None) -> dict[str, Path]:
    """Validate ``paths``, set apart those not produced under the suite, add the packaged
    references they lack (:func:`load_board`) and write ``leaderboard.md``,
    ``index.html``, the PNGs and ``configs/`` (each policy's description, linked from
    the page) to ``out``.

    Everything is first written to a temporary folder inside ``out`` and moved into
    place only when all of it succeeded, so a failure leaves the previous board intact.

    Args:
        title: page title (default: "uav-attitude-env leaderboard, suite <name> (<split>)";
            give distinct titles to distinct pages).
        references: add the packaged reference results (False: only ``paths``).
        split: the board's split (default: the first file's).
        fronts: result files of the expert's gain sweep
            (:func:`~uav_attitude_env.evaluation.gain_sweep.expert_gain_sweep`), drawn as
            a front in the Pareto plots (not ranked); verified like the others.

    Returns:
        ``{"markdown": path, "html": path}``, plus ``"set_apart"``: a list of one-line
        reasons (``"<file>: <reason>"``) for the files not ranked.
    """
    import shutil
    import tempfile

    from uav_attitude_env.io import write_json

    results, apart = load_board(paths, references, split)
    front: list[dict] = []
    if fronts:
        front, fapart = screen(load_results(fronts), results[0]["suite"]["split"])
        apart += fapart
        bad = [r["_path"] for r in front if r["suite"]["hash"] != results[0]["suite"]["hash"]]
        if bad:
            raise ResultFileError(f"{bad[0]}: the gain sweep was made for another suite "
                                  "definition than the results")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = results[0]["suite"]
    title = title or f"uav-attitude-env leaderboard, suite {s['name']} ({s['split']})"
    M = metric.upper()
    intro = (f"Mean over {_n_seeds(results)} test seeds per scenario. Ranked by the core "
             f"scenarios solved (at least {SOLVED_AT:.0%} of the episodes succeed), then by "
             "whether the policy succeeds anywhere, then by the score: the LQR-style cost "
             f"J = ∫(θ² + ρ‖u/u_max‖²)dt (θ in rad, ρ = {RHO:g} rad²) normalised per "
             "scenario so that the zero policy = 0 and the reference expert = 1, mean over "
             f"the core scenarios. {M} score = the same normalisation on the mean {M}, "
             f"log-score on ln {M}. Success = fraction of episodes that did not diverge and "
             "kept every follower within 1° over the final window (last 5 s; last 2.5 s for "
             "the 5 s quadrotor episodes), overall and per core scenario. "
             "docs/evaluation.md defines every column.")
    vs = views(results, metric)
    md = [f"# {title}", f"Suite `{s['name']}` (hash `{s['hash'][:16]}`), split "
                        f"`{s['split']}`. " + intro]
    for v in vs:
        md += [f"## {v.heading}" if v.key != "overall" else "", v.markdown()]
    if apart:
        md += ["## Set apart", "\n".join(
            f"- `{_md(r['policy']['policy_id'])}` ({_md(Path(r['_path']).name)}): {_md(why)}"
            for r, why in apart)]
    tmp = Path(tempfile.mkdtemp(prefix=".board-", suffix=".tmp", dir=out))
    try:
        (tmp / "leaderboard.md").write_text("\n\n".join(x for x in md if x) + "\n")
        configs: dict[str, str] = {}
        taken: set[str] = set()
        for r in results:
            pid = r["policy"]["policy_id"]
            name = _config_name(pid, taken)
            write_json(tmp / "configs" / f"{name}.json", r["policy"])
            configs[pid] = f"configs/{name}.json"
        imgs = _plots(results, tmp, front) if plots else []
        date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
        (tmp / "index.html").write_text(html_page(results, out, title, intro, metric, imgs,
                                                  configs, date, apart))
        ov = vs[0]
        # beside the board, not among the result files a `*.json` glob picks up
        write_json(tmp / "tables" / "overall.json", {"heading": title, "caption": ov.caption,
                                                     "headers": ov.headers, "rows": ov.rows})
        # every file is complete: move them into place (configs/, tables/ as folders)
        for sub in ("configs", "tables"):
            if (tmp / sub).is_dir():
                old = out / sub
                if old.exists():
                    trash = out / f".{sub}.old{os.getpid()}"
                    os.replace(old, trash)
                    shutil.rmtree(trash, ignore_errors=True)
                os.replace(tmp / sub, old)
        for f in [n for n, _ in imgs] + ["leaderboard.md", "index.html"]:
            os.replace(tmp / f, out / f)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"markdown": out / "leaderboard.md", "html": out / "index.html",
            "set_apart": [f"{r['_path']}: {why}" for r, why in apart]}


def _md(text: str) -> str:
    """A string safe inside a Markdown table cell or code span."""
    return "".join(" " if ord(ch) < 0x20 else ch for ch in str(text)).replace(
        "`", "'").replace("|", "/")


def write_overview(boards: list[tuple[str, str | Path | None]], out: str | Path,
                   title: str = "uav-attitude-env leaderboards") -> Path:
    """A page with the suites' overall tables side by side (``out/index.html``).

    Args:
        boards: ``(label, board folder)`` per suite, in page order; the folder is one
            :func:`write_leaderboard` wrote (its ``tables/overall.json`` is read), or None / a
            folder without a board for a suite whose results are not in yet (an empty
            slot that says so).
        out: folder of the page; links to each board are relative to it.
    """
    import json

    from uav_attitude_env.io import atomic_path

    e = html.escape
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = []
    for label, folder in boards:
        data = None
        table = Path(folder) / "tables" / "overall.json" if folder is not None else None
        if table is not None and table.is_file():
            try:
                data = json.loads(table.read_text())
            except ValueError:
                data = None
        if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
            cols.append(f"<section><h2>{e(label)}</h2><p class='slot'>No results for this "
                        "suite yet: its board appears here once it is built.</p></section>")
            continue
        view = View("overview-" + "".join(ch if ch.isalnum() else "-" for ch in label),
                    str(data.get("heading", label)), str(data.get("caption", "")),
                    [str(h) for h in data.get("headers", [])],
                    [[(str(c[0]), c[1] if _isnum(c[1]) else None)
                      if isinstance(c, list) and len(c) == 2 else (str(c), None) for c in row]
                     for row in data["rows"] if isinstance(row, list) and row])
        link = _link("full board", _rel(Path(folder) / "index.html", out))
        cols.append(f"<section><h2>{e(label)}</h2><p>{link}</p>"
                    + _view_html(view, {}, set()).split("\n", 1)[1] + "</section>")
    page = ("<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{e(title)}</title><style>{_CSS}\n.side{{display:grid;"
            "grid-template-columns:repeat(auto-fit,minmax(min(100%,520px),1fr));gap:16px}"
            "\n.slot{color:#777;font-style:italic}</style></head><body>\n"
            f"<header><h1>{e(title)}</h1><p>Each suite's overall table (ranked by core "
            "scenarios solved, then success anywhere, then the normalised cost); click a "
            "column header to sort.</p></header>\n<div class='side'>" + "\n".join(cols)
            + f"</div>\n<script>{_JS}</script>\n</body></html>\n")
    with atomic_path(out / "index.html") as tmp:
        tmp.write_text(page)
    return out / "index.html"
