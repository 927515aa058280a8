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
    ResultFileError,
    energy_ratio,
    entry_mean,
    entry_meta,
    load_result,
    load_results,
    normalised_scores,
    order_by,
    reference_ids,
    success_mean,
    sweeps,
    with_references,
)
from uav_attitude_env.metrics import METRIC_INFO

__all__ = ["ResultFileError", "load_result", "load_results", "normalised_scores",
           "markdown_table", "views", "View", "write_leaderboard", "reference_ids",
           "with_references", "REFERENCES_DIR", "html_page", "energy_ratio",
           "format_number"]

#: raw metrics shown per entry
RAW_METRICS = ("success", "settling_time", "itae", "steady_state_error_deg", "peak_torque",
               "control_energy", "chatter", "saturation_fraction", "consensus_error_deg",
               "observer_error")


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
            lines.append("| " + " | ".join([f"`{r[0][0]}`"] + [c[0] for c in r[1:]]) + " |")
        return "\n".join(lines)


def _c(text: str, value: float | None) -> Cell:
    return (text, None if value is None or not math.isfinite(value) else float(value))


def views(results: list[dict], metric: str = "itae") -> list[View]:
    """Every table of the leaderboard, in page order: overall, normalised score per
    scenario (linear, log), robustness sweeps, raw metrics with 95 % CIs per scenario."""
    scores = normalised_scores(results, metric)
    logs = normalised_scores(results, metric, log=True)
    meta = entry_meta(results)
    core = [m["name"] for m in meta if m["core"]]
    M = metric.upper()
    out = []
    energy = energy_ratio(results)
    rows = []
    for r in order_by(results, logs):
        pid = r["policy"]["policy_id"]
        sv = success_mean(r, core)
        en = energy[pid]
        row = [_c(pid, None), _c(_score(scores[pid]["score"]), scores[pid]["score"]),
               _c(_score(logs[pid]["score"]), logs[pid]["score"]), _c(_fmt(sv, "success"), sv),
               _c("–" if en is None else f"{en:.2g}×", en)]
        row += [_c(_fmt(v, "success"), v) for v in (entry_mean(r, n, "success") for n in core)]
        rows.append(row)
    out.append(View("overall", "Overall", f"score and log-score: normalised {M} (zero = 0, "
                    "expert = 1), mean over the core scenarios; energy: control energy over "
                    "the expert's (geometric mean over the core scenarios); success per core "
                    "scenario", ["policy", "score", "log-score", "success", "energy"] + core,
                    rows))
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


def markdown_table(results: list[dict], metric: str = "itae") -> str:
    """The headline table (the overall view) as Markdown."""
    return views(results, metric)[0].markdown()


# ======================================================================================
# Plots
# ======================================================================================


def _plots(results: list[dict], out: Path) -> list[tuple[str, str]]:
    """Write the PNGs; return ``[(file name, alt text)]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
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
        files.append((name, f"Bar chart: {metric.replace('_', ' ')} of each policy on each "
                            f"core scenario{' (log scale)' if log else ''}, with 95 % "
                            "confidence intervals"))
    for axis, pts in sweeps(results).items():
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
        for r in results:
            xs = [v for v, en in pts if en in r["entries"]]
            ens = [en for v, en in pts if en in r["entries"]]
            axs[0].plot(xs, [entry_mean(r, en, "success") for en in ens], "o-", label=r["policy"]["policy_id"])
            axs[1].plot(xs, [entry_mean(r, en, "itae") for en in ens], "o-")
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


def html_page(results: list[dict], out: Path, title: str, intro: str, metric: str,
              images: list[tuple[str, str]], configs: dict[str, str], date: str) -> str:
    """The static leaderboard page: a sortable ``<table>`` per view, each policy linked to
    its result JSON and its config, the plots with alt text; no external resources."""
    e = html.escape
    s = results[0]["suite"]
    links = {}
    for r in results:
        pid = r["policy"]["policy_id"]
        links[pid] = (f"<a href='{e(_rel(r['_path'], out))}'>result</a>"
                      f"<a href='{e(configs[pid])}'>config</a>")
    refs = {r["policy"]["policy_id"] for r in results if r.get("_reference")}
    vs = views(results, metric)
    main = [v for v in vs if not v.key.startswith("raw-")]
    raw = [v for v in vs if v.key.startswith("raw-")]
    nav = " · ".join(f"<a href='#{e(v.key)}'>{e(v.heading)}</a>" for v in main)
    if raw:
        nav += "; raw metrics with CIs: " + " · ".join(
            f"<a href='#{e(v.key)}'>{e(v.key[4:])}</a>" for v in raw)
    imgs = "\n".join(f"<figure><img src='{e(f)}' alt='{e(alt)}'></figure>" for f, alt in images)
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
        + f"\n<script>{_JS}</script>\n</body></html>\n")


def write_leaderboard(paths: list[str | Path], out: str | Path, metric: str = "itae",
                      plots: bool = True, title: str | None = None,
                      references: bool = True) -> dict[str, Path]:
    """Validate ``paths``, add the packaged references they lack (:func:`with_references`)
    and write ``leaderboard.md``, ``index.html``, the PNGs and ``configs/<policy>.json``
    (each policy's description, linked from the page) to ``out``.

    Args:
        title: page title (default: "uav-attitude-env leaderboard, suite <name> (<split>)";
            give distinct titles to distinct pages).
        references: add the packaged reference results (False: only ``paths``).
    """
    from uav_attitude_env.io import write_json

    results = load_results(paths)
    if references:
        results = with_references(results)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = results[0]["suite"]
    title = title or f"uav-attitude-env leaderboard, suite {s['name']} ({s['split']})"
    M = metric.upper()
    intro = (f"Mean over {_n_seeds(results)} test seeds per scenario. "
             f"Score = mean over the core scenarios of the normalised mean {M} "
             f"(zero policy = 0, reference expert = 1, D4RL style); log-score = the same on "
             f"ln {M}; success = fraction of episodes that did not diverge and "
             "kept every follower within 1° over the final window (last 5 s; last 2.5 s for "
             "the 5 s quadrotor episodes), overall and per core scenario. "
             f"{M} rewards fast convergence only: the energy column (control energy over the "
             "expert's) and the raw tables give its price.")
    vs = views(results, metric)
    md = [f"# {title}", f"Suite `{s['name']}` (hash `{s['hash'][:16]}`), split "
                        f"`{s['split']}`. " + intro]
    for v in vs:
        md += [f"## {v.heading}" if v.key != "overall" else "", v.markdown()]
    paths_out = {"markdown": out / "leaderboard.md"}
    paths_out["markdown"].write_text("\n\n".join(x for x in md if x) + "\n")
    configs = {}
    for r in results:
        pid = r["policy"]["policy_id"]
        name = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in pid)
        write_json(out / "configs" / f"{name}.json", r["policy"])
        configs[pid] = f"configs/{name}.json"
    imgs = _plots(results, out) if plots else []
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
    paths_out["html"] = out / "index.html"
    paths_out["html"].write_text(html_page(results, out, title, intro, metric, imgs, configs,
                                           date))
    return paths_out
