"""The learning study behind ``docs/agents.md``: recipes × training seeds → runs → suite
results → learning curves, tables and pretrained agents.

::

    python tools/study.py train    --recipes ppo-shared-paper2022 --seeds 0 1000 2000
    python tools/study.py evaluate
    python tools/study.py report
    python tools/study.py pretrained

* ``train`` runs each (recipe, seed) into ``RUNS/<recipe>/seed<S>`` (skipping finished
  runs, so an interrupted study continues where it stopped).
* ``evaluate`` scores each finished run's model-selected agent (``best/``, chosen on
  training seeds; the final agent if the recipe does no selection) on the **test** split of
  suite v1 into ``RESULTS/<recipe>/seed<S>.json`` (policy id ``<recipe>@seed<S>``).
* ``report`` writes ``RESULTS/study.md`` (per recipe: seeds, wall-clock, steps, throughput,
  success and steady-state error per entry as mean ± std across seeds; the paired
  comparison of residual PPO against the expert), ``docs/agents/study_curves.png`` (model
  selection on training seeds against steps and wall-clock) and
  ``docs/agents/study_returns.png`` (training return of every recipe).
* ``rescore-pretrained`` re-scores the committed pretrained agents (after a suite change).
* ``pretrained`` copies, per recipe, the agent of the seed that scored best **on the
  training seeds** (the last ``best`` row of its ``selection.csv``; never the test split)
  to ``PRETRAINED/<recipe>/`` with a README index, and writes its suite result as
  ``RESULTS/<recipe>.json`` (policy id ``<recipe>``) for the leaderboard.

Defaults: ``RUNS = runs/study``, ``RESULTS = results/v1/agents``,
``PRETRAINED = results/pretrained``.

Suite v2 (``--suite v2``; issue 18's v2 study)::

    python tools/study.py train      --recipes ppo-fast-graph --seeds 0 1000 2000 --runs RUNS
    python tools/study.py evaluate   --suite v2 --runs RUNS
    python tools/study.py report     --suite v2 --runs RUNS [RUNS2 ...]
    python tools/study.py pretrained --suite v2 --runs RUNS [RUNS2 ...]

* ``evaluate --suite v2`` scores each finished run's selected agent on the **test** split of
  **every** v2 entry into ``RESULTS/<recipe>/seed<S>.json`` (entries the agent cannot run —
  a centralised agent on another N, an expert-based agent where its law needs the
  leader — are recorded as refused by the runner, with the reason), and the same agent on
  the **core** entries of v1 into ``RESULTS/<recipe>/v1/seed<S>.json`` (suite v1 is frozen:
  v1 scores of new agents never go into ``results/v1``).
* ``report --suite v2`` writes ``OUT`` (default ``results/v2/study.md``): per recipe its
  seeds, steps, wall-clock and CPU time per seed, steps/s and the seed that model selection
  on training seeds picks; per suite (v2, then v1) one table per metric (success, ITAE,
  control energy) with a row per core entry and a column per recipe (mean ± std across
  training seeds, n = seeds), the entry's expert as the last column; and the gap to the
  expert on v2's held-out graph families.
* ``pretrained --suite v2`` copies per recipe the training-seed-selected seed's agent to
  ``PRETRAINED/<recipe>/`` and its v2 result to ``ROWS/<recipe>.json`` (default
  ``results/v2/agents``; policy id ``<recipe>``), unless ``PRETRAINED/<recipe>/`` already holds
  an agent of that training seed (then nothing is replaced); it does not rewrite
  ``PRETRAINED/README.md`` (the v2 rows there are written by hand).

``--runs`` takes several folders in the ``RUNS/<recipe>/seed<S>`` layout (for instance each
helper's study folder); a (recipe, seed) found in two of them is an error. Defaults for v2:
``RESULTS = results/v2/study``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uav_attitude_env.agents import report
from uav_attitude_env.agents.runs import snapshot_cpu_s

__all__ = ["train_runs", "evaluate_agent", "evaluate_runs", "rescore_pretrained",
           "write_report", "write_v2_report", "export_pretrained", "export_pretrained_v2",
           "core_entries", "heldout_graph_entries", "main", "STUDY_ENTRIES", "V2_METRICS"]

#: entries of the study tables (the full suite is evaluated and committed)
STUDY_ENTRIES = ("paper2022", "paper2022-tv", "disturbance-x3", "saturation-15",
                 "sensor-noise", "inertia-30", "random-digraph-n8", "ladder-1", "ladder-2",
                 "ladder-3")


#: metrics of the v2 study's tables: (result key, label)
V2_METRICS = (("success", "success (fraction of test episodes)"),
              ("itae", "ITAE [deg·s²]"),
              ("control_energy", "control energy [N²·m²·s]"))


def _runs(runs: Path | Sequence[Path]) -> dict[str, list[Path]]:
    """``{recipe: [finished run dirs]}`` (runs whose config says ``status: done``) of one
    or several ``RUNS/<recipe>/seed<S>`` folders.

    Raises:
        ValueError: the same (recipe, seed) is in two of the folders.
    """
    out: dict[str, list[Path]] = {}
    for folder in ([runs] if isinstance(runs, Path) else list(runs)):
        for cfg in sorted(Path(folder).glob("*/seed*/config.json")):
            try:
                if json.loads(cfg.read_text()).get("status") != "done":
                    continue
            except ValueError:
                continue
            have = out.setdefault(cfg.parent.parent.name, [])
            same = [d for d in have if d.name == cfg.parent.name]
            if same:
                raise ValueError(f"runs: {cfg.parent.parent.name}/{cfg.parent.name} is in "
                                 f"both {same[0]} and {cfg.parent}")
            have.append(cfg.parent)
    for dirs in out.values():
        dirs.sort(key=_seed_of)
    return out


def core_entries(suite: str) -> list[str]:
    """Names of a suite's core entries (those of its normalised score), in suite order."""
    from uav_attitude_env.suites import get_suite

    return [e.name for e in get_suite(suite).entries if e.core]


def heldout_graph_entries() -> list[str]:
    """v2's entries on held-out graph families (``graph.TEST_GRAPH_FAMILIES``)."""
    from uav_attitude_env.graph import TEST_GRAPH_FAMILIES
    from uav_attitude_env.suites import get_suite

    return [e.name for e in get_suite("v2").entries
            if e.overrides.get("family") in TEST_GRAPH_FAMILIES]


def _seed_of(run: Path) -> int:
    return int(run.name[len("seed"):])


def train_runs(recipes: list[str], seeds: list[int], runs: Path, progress: bool = False) -> None:
    """Train every (recipe, seed) not finished yet into ``runs/<recipe>/seed<S>``."""
    from uav_attitude_env.agents.config import recipe
    from uav_attitude_env.agents.train import train

    for name in recipes:
        for seed in seeds:
            out = runs / name / f"seed{seed}"
            cfg_file = out / "config.json"
            if cfg_file.exists() and json.loads(cfg_file.read_text()).get("status") == "done":
                continue
            train(recipe(name, seed=seed, out=str(out)), progress=progress, overwrite=True)


def _agent_dir(run: Path) -> Path:
    return run / "best" if (run / "best" / "agent.json").is_file() else run


def evaluate_agent(agent: Path, workers: int = 1, progress: bool = False, suite: str = "v1",
                   entries: Sequence[str] | None = None) -> dict[str, Any]:
    """An agent's test-split result on ``suite``.

    Suite v1 without ``entries``: every entry, or for a centralised agent (a network tied to
    its N) the entries with that N (the committed v1 rows). Otherwise ``entries`` (None:
    every entry of the suite), and the runner records the entries the agent cannot run as
    refused, with the reason (``evaluation.runner.refusal``)."""
    from uav_attitude_env.evaluation import evaluate
    from uav_attitude_env.suites import get_suite
    from uav_attitude_env.task import OBS_DIM

    s = get_suite(suite)
    if suite == "v1" and entries is None:
        meta = json.loads((agent / "agent.json").read_text())
        if meta["layout"] == "centralized":
            n = meta["actor"]["sizes"][0] // meta["frame_stack"] // OBS_DIM
            entries = [e.name for e in s.entries if e.build().num_followers == n]
    return evaluate(str(agent), s, split="test", workers=workers, progress=progress,
                    entries=entries, batch=10)


def _score(res: dict[str, Any], name: str, run: Path, out: Path) -> Path:
    from uav_attitude_env.evaluation.runner import write_result

    res["policy"]["policy_id"] = f"{name}@{run.name}"
    res["policy"]["recipe"] = name
    # the run's place relative to its runs folder: no machine path in committed results
    res["policy"]["spec"] = f"RUNS/{name}/{run.name}/{_agent_dir(run).relative_to(run)}".rstrip("/.")
    return write_result(res, out)


def evaluate_runs(runs: Path | Sequence[Path], results: Path, workers: int = 1,
                  progress: bool = False, suite: str = "v1") -> list[Path]:
    """Score each finished run on the test split; runs already scored are skipped.
    Returns the files written.

    ``suite="v1"``: every v1 entry → ``RESULTS/<recipe>/seed<S>.json``. ``suite="v2"``:
    every v2 entry → ``RESULTS/<recipe>/seed<S>.json`` and v1's core entries →
    ``RESULTS/<recipe>/v1/seed<S>.json``."""
    written = []
    for name, dirs in _runs(runs).items():
        for run in dirs:
            jobs = [(results / name / f"{run.name}.json", suite, None)]
            if suite == "v2":
                jobs.append((results / name / "v1" / f"{run.name}.json", "v1",
                             core_entries("v1")))
            for out, s, entries in jobs:
                if not out.exists():
                    res = evaluate_agent(_agent_dir(run), workers, progress, s, entries)
                    written.append(_score(res, name, run, out))
    return written


def rescore_pretrained(pretrained: Path, results: Path, workers: int = 1) -> list[Path]:
    """Re-score every committed pretrained agent into ``RESULTS/<recipe>.json`` (what
    ``results/v1/regenerate.sh`` runs when the suite hash changes)."""
    from uav_attitude_env.evaluation.runner import write_result

    written = []
    for agent in sorted(p.parent for p in pretrained.glob("*/agent.json")):
        res = evaluate_agent(agent, workers)
        res["policy"]["policy_id"] = agent.name
        written.append(write_result(res, results / f"{agent.name}.json"))
    return written


def _selection_key(run: Path) -> tuple[float, float]:
    sel = report.read_selection(run)
    if not sel:
        return (-1.0, 0.0)
    i = [k for k, b in enumerate(sel["best"]) if b == 1][-1]
    return (float(sel["success"][i]), -float(sel["steady_state_error_deg"][i]))


def _install_agent(run: Path, name: str, dst: Path, results: Path, row: Path) -> dict:
    """Copy the run's selected agent to ``dst`` (replacing it) and write its suite result,
    relabelled as ``name`` at ``dst``, to ``row``; returns that result."""
    from uav_attitude_env.io import write_json

    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    src = _agent_dir(run)
    for f in ("agent.json", "policy.pt"):
        shutil.copy2(src / f, dst / f)
    res = json.loads((results / name / f"{run.name}.json").read_text())
    res["policy"]["policy_id"] = name
    res["policy"]["spec"] = str(dst)
    write_json(row, res)
    return res


def export_pretrained(runs: Path | Sequence[Path], results: Path,
                      pretrained: Path) -> dict[str, Path]:
    """Per recipe, the training-seed-selected best run's agent → ``PRETRAINED/<recipe>``
    and its suite result → ``RESULTS/<recipe>.json``; writes ``PRETRAINED/README.md``."""

    chosen: dict[str, Path] = {}
    rows = []
    for name, dirs in sorted(_runs(runs).items()):
        scored = [d for d in dirs if (results / name / f"{d.name}.json").is_file()]
        if not scored:
            continue
        run = max(scored, key=_selection_key)
        dst = pretrained / name
        res = _install_agent(run, name, dst, results, results / f"{name}.json")
        info = report.run_info(run)
        m = res["entries"]["paper2022"]["metrics"]
        rows.append(f"| [`{name}`]({name}/) | {info['algo']}/{info['method']}/{info['layout']} | "
                    f"{_seed_of(run)} | {(dst / 'policy.pt').stat().st_size // 1024} kB | "
                    f"{m['success']['mean']:.2f} | {report.fmt(m['steady_state_error_deg']['mean'])} |")
        chosen[name] = dst
    text = "\n".join([
        "# Pretrained agents",
        "",
        "One agent per training recipe (`agents/recipes.toml`): the training seed whose agent",
        "scored best on the **training** seeds during model selection (never on test seeds).",
        "Each folder is the safe saved-agent format (`agent.json` + `policy.pt`, tensors only;",
        "normalisation statistics and frame stacking are inside). Score one with",
        "",
        "```bash",
        "uav-attitude evaluate results/pretrained/ppo-shared-paper2022 --suite v1 --split test --out r.json",
        "```",
        "",
        "which reproduces its committed row `results/v1/agents/<recipe>.json`. Made by",
        "`python tools/study.py pretrained` (docs/agents.md).",
        "",
        "| agent | algo/method/layout | seed | size | paper2022 success | paper2022 ss error [deg] |",
        "|---|---|---|---|---|---|",
        *rows, ""])
    pretrained.mkdir(parents=True, exist_ok=True)
    (pretrained / "README.md").write_text(text)
    return chosen


def write_report(runs: Path | Sequence[Path], results: Path, curves_png: Path) -> Path:
    """``RESULTS/study.md`` and the learning-curve PNG (module docstring)."""
    from uav_attitude_env.evaluation.leaderboard import REFERENCES_DIR

    all_runs = _runs(runs)
    lines = ["# Learning study (suite v1, test seeds)", "",
             "Per recipe: the model-selected agent of each training seed, scored on the 20 test",
             "seeds of each entry; mean ± std (min–max) across training seeds. Written by",
             "`python tools/study.py report`. SB3 steps are slot steps: in",
             "the shared layouts one control step of N followers counts N times. Wall-clock",
             "includes the model-selection rounds.", ""]
    head = "| recipe | seeds | wall-clock [min] | SB3 steps | SB3 steps/s |"
    lines += [head, "|---|---|---|---|---|"]
    per_recipe: dict[str, list[Path]] = {}
    for name, dirs in sorted(all_runs.items()):
        files = [results / name / f"{d.name}.json" for d in dirs]
        files = [f for f in files if f.is_file()]
        if not files:
            continue
        per_recipe[name] = files
        infos = [report.run_info(d) for d in dirs]
        walls = [i["wall_s"] / 60 for i in infos if i["wall_s"]]
        sps = [i["steps_per_s"] for i in infos if i["steps_per_s"]]
        steps = sorted({i["steps"] for i in infos})
        lines.append(f"| `{name}` | {', '.join(str(i['seed']) for i in infos)} | "
                     f"{min(walls):.1f}–{max(walls):.1f} | {', '.join(f'{s:,}' for s in steps)} | "
                     f"{min(sps):,.0f}–{max(sps):,.0f} |")
    lines += ["", "## Summary", "",
              "paper2022 (mean ± std across training seeds), and success on the other graphs "
              "and the ladder; the expert's row is its packaged reference result.", "",
              "| recipe | paper2022 success | ss error [deg] | ITAE [deg·s²] | energy "
              "[N²·m²·s] | random-digraph-n8 | ladder-1 | ladder-2 | ladder-3 |",
              "|---|---|---|---|---|---|---|---|---|"]

    def pm(s: dict | None, fraction: bool = False) -> str:
        if s is None:
            return "–"
        if fraction:
            return f"{s['mean']:.2f} ± {s['std']:.2f}"
        return f"{report.fmt(s['mean'])} ± {report.fmt(s['std'], 2)}"

    summary_metrics = ("success", "steady_state_error_deg", "itae", "control_energy")
    expert = REFERENCES_DIR / "v1" / "fntsmc.json"
    rows = list(per_recipe.items())
    if expert.is_file():
        rows.append(("fntsmc (expert)", [expert]))
    for name, files in rows:
        summ = report.seed_summary(files, metrics=summary_metrics)
        p = summ.get("paper2022", {})
        succ = [f"{summ[e]['success']['mean']:.2f}" if e in summ else "–"
                for e in ("random-digraph-n8", "ladder-1", "ladder-2", "ladder-3")]
        label = f"`{name}`" if "expert" not in name else name
        lines.append(f"| {label} | {pm(p.get('success'), True)} | "
                     f"{pm(p.get('steady_state_error_deg'))} | {pm(p.get('itae'))} | "
                     f"{pm(p.get('control_energy'))} | " + " | ".join(succ) + " |")
    for metric, label in (("success", "success (fraction of test episodes)"),
                          ("steady_state_error_deg", "steady-state error [deg]")):
        lines += ["", f"## {label}", "",
                  "| recipe | " + " | ".join(STUDY_ENTRIES) + " |",
                  "|---|" + "---|" * len(STUDY_ENTRIES)]
        for name, files in per_recipe.items():
            summ = report.seed_summary(files)
            cells = [pm(summ.get(e, {}).get(metric), metric == "success") for e in STUDY_ENTRIES]
            lines.append(f"| `{name}` (n={len(files)}) | " + " | ".join(cells) + " |")
    res_files = per_recipe.get("ppo-residual-paper2022", [])
    if res_files and expert.is_file():
        lines += ["", "## Residual PPO against the expert, paired test seeds (paper2022)", "",
                  "Difference residual − expert per test seed (lower is better for every "
                  "metric); mean [95 % bootstrap CI], and the seeds where the residual agent "
                  "is better.", "",
                  "| training seed | metric | residual | expert | difference | better on |",
                  "|---|---|---|---|---|---|"]
        for f in res_files:
            pc = report.paired_comparison(f, expert)
            for m, v in pc.items():
                lo, hi = v["ci95"]
                lines.append(f"| {f.stem} | {m} | {report.fmt(v['mean_a'])} | "
                             f"{report.fmt(v['mean_b'])} | {report.fmt(v['mean_diff'])} "
                             f"[{report.fmt(lo)}, {report.fmt(hi)}] | {v['wins_a']}/{v['n']} |")
    out = results / "study.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    ref = json.loads(expert.read_text()) if expert.is_file() else None
    exp_ss = ({"steady_state_error_deg":
               ref["entries"]["paper2022"]["metrics"]["steady_state_error_deg"]["mean"]}
              if ref else None)
    report.plot_learning_curves(all_runs, curves_png, expert=exp_ss)
    report.plot_training_returns(all_runs, curves_png.with_name("study_returns.png"))
    return out


def _existing_seed(agent: Path) -> int | None:
    """Training seed recorded in a saved agent's ``agent.json`` (None: no agent there)."""
    f = agent / "agent.json"
    if not f.is_file():
        return None
    return json.loads(f.read_text()).get("train_config", {}).get("seed")


def export_pretrained_v2(runs: Path | Sequence[Path], results: Path, pretrained: Path,
                         rows: Path) -> dict[str, dict[str, Any]]:
    """Per recipe, the training-seed-selected run's agent → ``PRETRAINED/<recipe>`` and its
    v2 result → ``ROWS/<recipe>.json`` (policy id ``<recipe>``), unless
    ``PRETRAINED/<recipe>`` already holds an agent of the selected training seed (kept as
    it is, with its row). ``PRETRAINED/README.md`` is not touched.

    Returns:
        ``{recipe: {"seed": selected seed, "replaced": whether files were written,
        "previous_seed": the seed of the agent that was there (None: none)}}``.
    """

    out: dict[str, dict[str, Any]] = {}
    for name, dirs in sorted(_runs(runs).items()):
        scored = [d for d in dirs if (results / name / f"{d.name}.json").is_file()]
        if not scored:
            continue
        run = max(scored, key=_selection_key)
        dst = pretrained / name
        previous = _existing_seed(dst)
        replace = previous != _seed_of(run)
        if replace:
            _install_agent(run, name, dst, results, rows / f"{name}.json")
        out[name] = {"seed": _seed_of(run), "replaced": replace, "previous_seed": previous}
    return out


def write_v2_report(runs: Path | Sequence[Path], results: Path, out: Path,
                    min_seeds: int = 3) -> Path:
    """The v2 study's tables (module docstring) → ``out``; the "best recipe" lines of the
    held-out graph section consider recipes with at least ``min_seeds`` training seeds
    (issue 18 asks for 3; single-seed probes are listed but not ranked)."""
    from uav_attitude_env.suites import get_suite


    all_runs = _runs(runs)
    per: dict[str, dict[str, list[Path]]] = {}  # recipe -> suite -> files
    for name, dirs in all_runs.items():
        v2 = [results / name / f"{d.name}.json" for d in dirs]
        v1 = [results / name / "v1" / f"{d.name}.json" for d in dirs]
        if any(f.is_file() for f in v2):
            per[name] = {"v2": [f for f in v2 if f.is_file()],
                         "v1": [f for f in v1 if f.is_file()]}
    lines = ["# Learning study (suite v2, test seeds)", "",
             "Per recipe: the agent each training seed's model selection kept (on training "
             "seeds), scored on the 20 test seeds of every entry of suite v2, and the same "
             "agents on the core entries of suite v1. Cells are mean ± std (sample) across "
             "training seeds of each seed's test-seed mean; *refused*: the agent cannot run "
             "the entry (the runner's reason is in the result file). Written by "
             "`python tools/study.py report --suite v2`; result files under "
             f"`{results}/<recipe>/` (v1: `.../v1/`).", "",
             "## Training", "",
             "Steps are slot steps (one control step of N followers counts N times). "
             "Wall-clock includes the model-selection rounds; CPU is the training process's "
             "CPU time at its last snapshot (on a loaded machine, close to what a quiet one "
             "takes). *selected*: the seed whose agent model selection on training seeds "
             "ranks first (the pretrained agent).", "",
             "| recipe | seeds | steps | wall-clock per seed [s] (CPU [s]) | steps/s "
             "(mean, min–max) | selected |",
             "|---|---|---|---|---|---|"]
    for name in per:
        dirs = [d for d in all_runs[name] if (results / name / f"{d.name}.json").is_file()]
        infos = [report.run_info(d) for d in dirs]
        walls = []
        for d, i in zip(dirs, infos):
            cpu = snapshot_cpu_s(d)
            walls.append(f"{i['seed']}: {i['wall_s']:.0f}" + (f" ({cpu:.0f})" if cpu else ""))
        sps = [i["steps_per_s"] for i in infos if i["steps_per_s"]]
        steps = sorted({i["steps"] for i in infos})
        best = max(dirs, key=_selection_key)
        lines.append(f"| `{name}` | {len(dirs)} | {', '.join(f'{s:,}' for s in steps)} | "
                     f"{'; '.join(walls)} | {sum(sps) / len(sps):,.0f}, "
                     f"{min(sps):,.0f}–{max(sps):,.0f} | {_seed_of(best)} |")
    names = sorted(per)
    for suite in ("v2", "v1"):
        entries = core_entries(suite)
        lines += ["", f"## Suite {suite}, core entries", ""]
        if suite == "v1":
            lines += ["The same agents on suite v1's core entries (v1's test seeds).", ""]
        by: dict[str, list[str]] = {}
        for e in entries:
            by.setdefault(get_suite(suite).entry(e).expert, []).append(e)
        main = max(by, key=lambda k: len(by[k]))
        others = "".join(f"; `{k}` on {', '.join(by[k])}" for k in sorted(by) if k != main)
        lines += [f"Expert column: each entry's `SuiteEntry.expert` (`{main}`{others}), its "
                  "packaged reference result.", ""]
        for metric, label in V2_METRICS:
            head = [f"`{n}` (n={len(per[n][suite])})" for n in names]
            lines += [f"### {label}", "", "| entry | " + " | ".join(head) + " | expert |",
                      "|---|" + "---|" * (len(names) + 1)]
            for e in entries:
                ev = report.expert_value(suite, e, metric)
                exp = "–" if ev is None else (f"{ev:.2f}" if metric == "success"
                                             else report.fmt(ev))
                lines.append(f"| {e} | " + " | ".join(report.seed_cell(per[n][suite], e, metric)
                                                      for n in names) + f" | {exp} |")
            lines.append("")
    graphs = heldout_graph_entries()
    lines += ["## Held-out graph families (v2): gap to the expert", "",
              "Success on each held-out graph entry (mean ± std across training seeds, and "
              "per seed), the expert's success and the gap (learned − expert); ITAE and energy "
              "as ratios to the expert's. No agent saw these families in training.", "",
              "| recipe | entry | success | per seed | expert | gap | ITAE ÷ expert | "
              "energy ÷ expert |", "|---|---|---|---|---|---|---|---|"]
    means: dict[str, float] = {}
    scratch = {n for n in names if report.run_info(all_runs[n][0])["method"] == "actor"}
    for n in names:
        files = per[n]["v2"]
        vals = []
        for e in graphs:
            s, _ = report.seed_stats(files, e, "success")
            if s is None:
                continue
            res = [json.loads(f.read_text())["entries"][e]["metrics"] for f in files]
            seeds = ", ".join(f"{r['success']['mean']:.2f}" for r in res)
            xs = report.expert_value("v2", e, "success")
            ratios = []
            for m in ("itae", "control_energy"):
                ref = report.expert_value("v2", e, m)
                mean = sum(r[m]["mean"] for r in res) / len(res)
                ratios.append("–" if not ref else f"{mean / ref:.2f}×")
            xcell, gap = (("–", "–") if xs is None
                          else (f"{xs:.2f}", f"{s['mean'] - xs:+.2f}"))
            lines.append(f"| `{n}` (n={len(files)}) | {e} | {s['mean']:.2f} ± {s['std']:.2f} | {seeds} | "
                         f"{xcell} | {gap} | {ratios[0]} | {ratios[1]} |")
            vals.append(s["mean"])
        if len(vals) == len(graphs) and len(files) >= min_seeds:
            means[n] = sum(vals) / len(vals)
    xs = [report.expert_value("v2", e, "success") for e in graphs]
    if means and all(x is not None for x in xs):
        xm = sum(xs) / len(xs)
        lines.append("")
        for what, pool in (("learned recipe", means),
                           ("recipe learned from scratch (method `actor`)",
                            {n: v for n, v in means.items() if n in scratch})):
            if pool:
                best = max(pool, key=pool.__getitem__)
                lines.append(f"Best {what} with at least {min_seeds} training seeds on the "
                             f"{len(graphs)} held-out graph entries: `{best}`, success {pool[best]:.2f} (mean over entries and "
                             f"training seeds) against the expert's {xm:.2f}: gap "
                             f"{pool[best] - xm:+.2f}.")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/study.py",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("step", choices=["train", "evaluate", "report", "pretrained",
                                    "rescore-pretrained"])
    p.add_argument("--suite", choices=["v1", "v2"], default="v1",
                   help="evaluate/report/pretrained: the suite of the study (v2 also scores "
                        "v1's core entries)")
    p.add_argument("--recipes", nargs="*", default=None, help="train: recipe names")
    p.add_argument("--seeds", nargs="*", type=int, default=[0, 1000, 2000])
    p.add_argument("--runs", nargs="+", default=["runs/study"],
                   help="run folders (RUNS/<recipe>/seed<S>); train takes one")
    p.add_argument("--results", default=None,
                   help="per-seed results (default results/v1/agents; v2: results/v2/study)")
    p.add_argument("--rows", default="results/v2/agents",
                   help="pretrained --suite v2: where the pretrained agents' v2 rows go")
    p.add_argument("--out", default="results/v2/study.md", help="report --suite v2: output")
    p.add_argument("--pretrained", default="results/pretrained")
    p.add_argument("--curves", default=None, help="report: the learning curves' figure "
                   "(default docs/agents/study_curves.png; v2: docs/agents/study_v2_curves.png)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    runs = [Path(r) for r in a.runs]
    results = Path(a.results or {"v1": "results/v1/agents", "v2": "results/v2/study"}[a.suite])
    v2 = a.suite == "v2"
    if a.step == "train":
        from uav_attitude_env.agents.config import list_recipes

        if len(runs) != 1:
            p.error("train: give one --runs folder")
        names = a.recipes or list_recipes()
        bad = sorted(set(names) - set(list_recipes()))
        if bad:
            p.error(f"--recipes: unknown {bad}; recipes are {list_recipes()}")
        train_runs(names, a.seeds, runs[0], a.progress)
    elif a.step == "evaluate":
        for f in evaluate_runs(runs, results, a.workers, a.progress, a.suite):
            print(f"wrote {f}")
    elif a.step == "report":
        curves = Path(a.curves or f"docs/agents/study{'_v2' if v2 else ''}_curves.png")
        if v2:  # model selection on training seeds against steps and wall-clock
            print(f"wrote {write_v2_report(runs, results, Path(a.out))}")
            print(f"wrote {report.plot_learning_curves(_runs(runs), curves)}")
        else:
            print(f"wrote {write_report(runs, results, curves)}")
    elif a.step == "pretrained" and v2:
        for name, d in export_pretrained_v2(runs, results, Path(a.pretrained),
                                            Path(a.rows)).items():
            what = "copied" if d["replaced"] else "kept (same seed already there)"
            print(f"{name}: seed {d['seed']} {what}; previous seed {d['previous_seed']}")
    elif a.step == "pretrained":
        for name, d in export_pretrained(runs, results, Path(a.pretrained)).items():
            print(f"{name}: {d}")
    else:
        for f in rescore_pretrained(Path(a.pretrained), results, a.workers):
            print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
