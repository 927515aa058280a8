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
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from uav_attitude_env.agents import report

__all__ = ["train_runs", "evaluate_agent", "evaluate_runs", "rescore_pretrained",
           "write_report", "export_pretrained", "main", "STUDY_ENTRIES"]

#: entries of the study tables (the full suite is evaluated and committed)
STUDY_ENTRIES = ("paper2022", "paper2022-tv", "disturbance-x3", "saturation-15",
                 "sensor-noise", "inertia-30", "random-digraph-n8", "ladder-1", "ladder-2",
                 "ladder-3")


def _runs(runs: Path) -> dict[str, list[Path]]:
    """``{recipe: [finished run dirs]}`` (runs whose config says ``status: done``)."""
    out: dict[str, list[Path]] = {}
    for cfg in sorted(runs.glob("*/seed*/config.json")):
        try:
            if json.loads(cfg.read_text()).get("status") != "done":
                continue
        except ValueError:
            continue
        out.setdefault(cfg.parent.parent.name, []).append(cfg.parent)
    return out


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


def evaluate_agent(agent: Path, workers: int = 1, progress: bool = False) -> dict[str, Any]:
    """An agent's v1 test-split result: every entry, or for a centralised agent (a network
    tied to its N) the entries with that N."""
    from uav_attitude_env.evaluation import evaluate
    from uav_attitude_env.suites import get_suite
    from uav_attitude_env.task import OBS_DIM

    suite = get_suite("v1")
    entries = None  # all
    meta = json.loads((agent / "agent.json").read_text())
    if meta["layout"] == "centralized":
        n = meta["actor"]["sizes"][0] // meta["frame_stack"] // OBS_DIM
        entries = [e.name for e in suite.entries if e.build().num_followers == n]
    return evaluate(str(agent), suite, split="test", workers=workers, progress=progress,
                    entries=entries, batch=10)


def evaluate_runs(runs: Path, results: Path, workers: int = 1, progress: bool = False) -> list[Path]:
    """Score each finished run on the v1 test split (``RESULTS/<recipe>/seed<S>.json``);
    runs already scored are skipped. Returns the files written."""
    from uav_attitude_env.evaluation.runner import write_result

    written = []
    for name, dirs in _runs(runs).items():
        for run in dirs:
            out = results / name / f"{run.name}.json"
            if out.exists():
                continue
            res = evaluate_agent(_agent_dir(run), workers, progress)
            res["policy"]["policy_id"] = f"{name}@{run.name}"
            res["policy"]["recipe"] = name
            written.append(write_result(res, out))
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


def export_pretrained(runs: Path, results: Path, pretrained: Path) -> dict[str, Path]:
    """Per recipe, the training-seed-selected best run's agent → ``PRETRAINED/<recipe>``
    and its suite result → ``RESULTS/<recipe>.json``; writes ``PRETRAINED/README.md``."""
    from uav_attitude_env.io import write_json

    chosen: dict[str, Path] = {}
    rows = []
    for name, dirs in sorted(_runs(runs).items()):
        scored = [d for d in dirs if (results / name / f"{d.name}.json").is_file()]
        if not scored:
            continue
        run = max(scored, key=_selection_key)
        dst = pretrained / name
        if dst.exists():
            shutil.rmtree(dst)
        dst.mkdir(parents=True)
        src = _agent_dir(run)
        for f in ("agent.json", "policy.pt"):
            shutil.copy2(src / f, dst / f)
        res = json.loads((results / name / f"{run.name}.json").read_text())
        res["policy"]["policy_id"] = name
        res["policy"]["spec"] = str(dst)
        write_json(results / f"{name}.json", res)
        info = report.run_info(run)
        m = res["entries"]["paper2022"]["metrics"]
        rows.append(f"| [`{name}`]({name}/) | {info['algo']}/{info['method']}/{info['layout']} | "
                    f"{_seed_of(run)} | {(src / 'policy.pt').stat().st_size // 1024} kB | "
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


def write_report(runs: Path, results: Path, curves_png: Path) -> Path:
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/study.py",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("step", choices=["train", "evaluate", "report", "pretrained",
                                    "rescore-pretrained"])
    p.add_argument("--recipes", nargs="*", default=None, help="train: recipe names")
    p.add_argument("--seeds", nargs="*", type=int, default=[0, 1000, 2000])
    p.add_argument("--runs", default="runs/study")
    p.add_argument("--results", default="results/v1/agents")
    p.add_argument("--pretrained", default="results/pretrained")
    p.add_argument("--curves", default="docs/agents/study_curves.png")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    runs, results = Path(a.runs), Path(a.results)
    if a.step == "train":
        from uav_attitude_env.agents.config import list_recipes

        names = a.recipes or list_recipes()
        bad = sorted(set(names) - set(list_recipes()))
        if bad:
            p.error(f"--recipes: unknown {bad}; recipes are {list_recipes()}")
        train_runs(names, a.seeds, runs, a.progress)
    elif a.step == "evaluate":
        for f in evaluate_runs(runs, results, a.workers, a.progress):
            print(f"wrote {f}")
    elif a.step == "report":
        print(f"wrote {write_report(runs, results, Path(a.curves))}")
    elif a.step == "pretrained":
        for name, d in export_pretrained(runs, results, Path(a.pretrained)).items():
            print(f"{name}: {d}")
    else:
        for f in rescore_pretrained(Path(a.pretrained), results, a.workers):
            print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
