"""The leaderboard: load and screen result files, add the packaged references, and write
the board (``leaderboard.md``, ``index.html``, the PNGs, ``configs/``) in one step.

The ranking and every score are computed in :mod:`~uav_attitude_env.evaluation.scoring`;
the tables are :mod:`~uav_attitude_env.evaluation.tables`, the plots
:mod:`~uav_attitude_env.evaluation.plots`, the HTML :mod:`~uav_attitude_env.evaluation.page`.
Their public names are re-exported here for existing callers.

Robustness curves use the suite's sweep entries (``SuiteEntry.sweep``): success rate and
mean ITAE against the disturbance scale and against the inertia uncertainty.
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path

from uav_attitude_env.evaluation import plots as board_plots
from uav_attitude_env.evaluation.page import href, html_page, write_overview
from uav_attitude_env.evaluation.plots import pareto_points, plain_text
from uav_attitude_env.evaluation.scoring import (
    REFERENCES_DIR,
    RHO,
    SOLVED_AT,
    ResultFileError,
    energy_ratio,
    load_result,
    load_results,
    normalised_scores,
    reference_ids,
    screen,
    with_references,
)
from uav_attitude_env.evaluation.tables import (
    View,
    format_number,
    markdown_table,
    md_cell,
    views,
)

__all__ = ["ResultFileError", "load_result", "load_results", "normalised_scores",
           "markdown_table", "views", "View", "write_leaderboard", "reference_ids",
           "with_references", "REFERENCES_DIR", "html_page", "energy_ratio",
           "format_number", "load_board", "href", "write_overview", "plain_text",
           "pareto_points"]


def _n_seeds(results: list[dict]) -> str:
    ns = {len(e["seeds"]) for r in results for e in r["entries"].values()}
    return "/".join(str(n) for n in sorted(ns))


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
            f"- `{md_cell(r['policy']['policy_id'])}` ({md_cell(Path(r['_path']).name)}): {md_cell(why)}"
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
        imgs = board_plots.write_plots(results, tmp, front) if plots else []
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
