"""tools/study.py's suite-v2 paths (``--suite v2``) on fake runs and fake result files: the
routing of ``evaluate`` (v2 every entry, v1 core entries, separate folders), the report's
cells against means and sample standard deviations computed here, the held-out graph gap,
and the pretrained export's choice by training-seed selection."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from uav_attitude_env.evaluation.leaderboard import REFERENCES_DIR
from uav_attitude_env.suites import get_suite


def _load_study():
    path = Path(__file__).resolve().parents[1] / "tools" / "study.py"
    spec = importlib.util.spec_from_file_location("tools_study_v2", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


study = _load_study()
GRAPHS = ["graph-cycle-n6", "graph-weighted-tree-n10", "graph-dense-n12", "graph-cycle-n16"]


def _run(root: Path, recipe: str, seed: int, wall: float, sps: float,
         selection: list[tuple[float, float, int]], cpu: float | None = None,
         method: str = "actor") -> Path:
    """A finished fake run: config, selection rows (success, ss error, best) and an agent."""
    d = root / recipe / f"seed{seed}"
    (d / "best").mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({
        "status": "done", "recipe": recipe, "seed": seed, "method": method,
        "layout": "shared", "algo": "ppo", "num_timesteps": 4096, "wall_time_s": wall,
        "steps_per_s": sps}))
    rows = ["timesteps,wall_s,success,steady_state_error_deg,itae,best"]
    rows += [f"{1000 * (k + 1)},{k},{s},{e},1.0,{b}" for k, (s, e, b) in enumerate(selection)]
    (d / "selection.csv").write_text("\n".join(rows) + "\n")
    if cpu is not None:
        (d / "snapshots.csv").write_text(f"timesteps,wall_s,cpu_s\n2048,1.0,1.0\n4096,{wall},{cpu}\n")
    (d / "best" / "agent.json").write_text(json.dumps({"train_config": {"seed": seed},
                                                       "tag": f"{recipe}@{seed}"}))
    (d / "best" / "policy.pt").write_bytes(f"{recipe}@{seed}".encode())
    return d


def _result(path: Path, values: dict[str, dict[str, float]], refused=()) -> Path:
    """A result file: ``{entry: {metric: mean}}`` and the refused entries."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "policy": {"spec": "somewhere", "policy_id": "x"},
        "refused": {e: "cannot" for e in refused},
        "entries": {e: {"metrics": {m: {"mean": v} for m, v in ms.items()}}
                    for e, ms in values.items()}}))
    return path


def _row(md: str, first: str, after: str) -> list[str]:
    """Cells of the table row starting with ``first`` in the first table after ``after``."""
    for line in md[md.index(after):].splitlines():
        if line.startswith(f"| {first} |"):
            return [c.strip() for c in line.strip("|").split("|")]
    raise AssertionError(f"no row {first!r} after {after!r}")


def _expert(suite: str, name: str, entry: str, metric: str) -> float:
    ref = json.loads((REFERENCES_DIR / suite / f"{name}.json").read_text())
    return ref["entries"][entry]["metrics"][metric]["mean"]


def test_core_and_heldout_entries_follow_the_suites():
    assert study.core_entries("v1") == [e.name for e in get_suite("v1").entries if e.core]
    assert "ladder-1" not in study.core_entries("v1") and "paper2022" in study.core_entries("v1")
    v2 = study.core_entries("v2")
    assert "pinned" in v2 and not any(e.startswith("sweep-") for e in v2)
    assert study.heldout_graph_entries() == GRAPHS


def test_evaluate_v2_scores_every_v2_entry_and_v1_core_into_separate_folders(
        tmp_path, monkeypatch):
    runs, results = tmp_path / "runs", tmp_path / "study"
    _run(runs, "rec", 0, 10.0, 400.0, [(1.0, 0.1, 1)])
    calls = []

    def fake(agent, workers, progress, suite, entries):
        calls.append((agent, suite, entries))
        return {"policy": {"spec": str(agent)}, "entries": {}, "suite": {"name": suite}}

    monkeypatch.setattr(study, "evaluate_agent", fake)
    written = study.evaluate_runs(runs, results, suite="v2")
    assert written == [results / "rec" / "seed0.json", results / "rec" / "v1" / "seed0.json"]
    best = runs / "rec" / "seed0" / "best"
    assert calls == [(best, "v2", None), (best, "v1", study.core_entries("v1"))]
    r = json.loads(written[0].read_text())
    assert r["policy"]["policy_id"] == "rec@seed0" and r["policy"]["recipe"] == "rec"
    assert study.evaluate_runs(runs, results, suite="v2") == [] and len(calls) == 2


def test_v2_report_cells_are_mean_and_sample_std_across_seeds(tmp_path):
    runs_a, runs_b, results = tmp_path / "a", tmp_path / "b", tmp_path / "study"
    # recipe "rec" from two run folders (seeds 0, 1000), "cen" refusing v2's graph entries
    _run(runs_a, "rec", 0, 120.0, 30_000.0, [(0.5, 1.0, 1), (0.9, 0.5, 1)], cpu=100.0)
    _run(runs_b, "rec", 1000, 180.0, 20_000.0, [(1.0, 0.2, 1), (0.8, 0.1, 0)], cpu=150.0)
    _run(runs_a, "cen", 0, 60.0, 1_000.0, [(1.0, 0.1, 1)])
    succ = {0: 0.5, 1000: 1.0}
    itae = {0: 100.0, 1000: 120.0}
    energy = {0: 3000.0, 1000: 5000.0}
    for s in (0, 1000):
        v2 = {e: {"success": succ[s], "itae": itae[s], "control_energy": energy[s]}
              for e in study.core_entries("v2")}
        v2["graph-cycle-n6"]["success"] = {0: 0.25, 1000: 0.75}[s]
        _result(results / "rec" / f"seed{s}.json", v2)
        _result(results / "rec" / "v1" / f"seed{s}.json",
                {"paper2022": {"success": 1.0, "itae": itae[s] / 2, "control_energy": 10.0}})
    _result(results / "cen" / "seed0.json",
            {"pinned": {"success": 0.0, "itae": 50.0, "control_energy": 1.0}}, refused=GRAPHS)
    _result(results / "cen" / "v1" / "seed0.json",
            {"paper2022": {"success": 1.0, "itae": 7.0, "control_energy": 2.0}})
    # an expert-based recipe, perfect on the held-out graphs
    _run(runs_b, "res", 0, 30.0, 9_000.0, [(1.0, 0.1, 1)], method="residual")
    _result(results / "res" / "seed0.json", {e: {"success": 1.0, "itae": 1.0,
                                                  "control_energy": 1.0} for e in GRAPHS})
    md = study.write_v2_report([runs_a, runs_b], results, tmp_path / "study.md",
                               min_seeds=1).read_text()

    train = _row(md, "`rec`", "## Training")
    assert train[1] == "2" and train[2] == "4,096"
    assert train[3] == "0: 120 (100); 1000: 180 (150)"
    assert train[4] == "25,000, 20,000–30,000"
    # selection ranks seed 1000 first (its last best row: success 1.0 > 0.9), the test
    # scores (seed 1000 better too here) play no part, see the export test
    assert train[5] == "1000"
    assert _row(md, "`cen`", "## Training")[3] == "0: 60"

    sd = np.std([0.5, 1.0], ddof=1)
    # columns: entry, `cen`, `rec`, `res` (sorted), expert
    assert "| entry | `cen` (n=1) | `rec` (n=2) | `res` (n=1) | expert |" in md
    v2_succ = _row(md, "pinned", "## Suite v2")
    assert v2_succ[2] == f"0.75 ± {sd:.2f}" == "0.75 ± 0.35"
    assert v2_succ[1] == "0.00 ± 0.00"  # one seed: std 0
    assert v2_succ[4] == f"{_expert('v2', 'fntsmc-do', 'pinned', 'success'):.2f}"
    assert v2_succ[3] == "–"  # res has no pinned result (neither scored nor refused)
    assert _row(md, "graph-cycle-n6", "## Suite v2")[1] == "refused"
    v2_itae = _row(md, "pinned", "### ITAE")
    assert v2_itae[2] == f"110 ± {np.std([100.0, 120.0], ddof=1):.2g}" == "110 ± 14"
    assert _row(md, "pinned", "### control energy")[2] == "4e+03 ± 1.4e+03"
    rq = _row(md, "realistic-quadrotor", "### ITAE")
    assert float(rq[4]) == pytest.approx(
        _expert("v2", "fntsmc-do-quadrotor", "realistic-quadrotor", "itae"), rel=1e-2)

    v1 = md[md.index("## Suite v1"):]
    v1_itae = _row(v1, "paper2022", "### ITAE")
    assert v1_itae[2] == "55 ± 7.1" and v1_itae[1] == "7 ± 0"
    assert float(v1_itae[4]) == pytest.approx(_expert("v1", "fntsmc", "paper2022", "itae"),
                                              rel=1e-2)
    assert _row(v1, "sensor-noise", "### success")[2] == "–"  # not scored

    gap = _row(md, "`rec` (n=2)", "## Held-out graph")
    assert gap[1] == "graph-cycle-n6" and gap[3] == "0.25, 0.75"
    x = _expert("v2", "fntsmc-do", "graph-cycle-n6", "success")
    assert gap[2] == f"0.50 ± {np.std([0.25, 0.75], ddof=1):.2f}" and gap[5] == f"{0.5 - x:+.2f}"
    ref_itae = _expert("v2", "fntsmc-do", "graph-cycle-n6", "itae")
    assert gap[6] == f"{110.0 / ref_itae:.2f}×"
    mean = np.mean([0.5, 0.75, 0.75, 0.75])  # the four entries' seed means
    xm = np.mean([_expert("v2", "fntsmc-do", e, "success") for e in GRAPHS])
    assert (f"from scratch (method `actor`) with at least 1 training seeds on the 4 held-out "
            f"graph entries: `rec`, success {mean:.2f} (mean over entries and training seeds) against the "
            f"expert's {xm:.2f}: gap {mean - xm:+.2f}") in md.replace("\n", " ")
    assert (f"Best learned recipe with at least 1 training seeds on the 4 held-out graph "
            f"entries: `res`, success 1.00 "
            f"(mean over entries and training seeds) against the expert's {xm:.2f}: gap "
            f"{1.0 - xm:+.2f}.") in md
    assert ("each entry's `SuiteEntry.expert` (`fntsmc-do`; `fntsmc-do-quadrotor` on "
            "realistic-quadrotor)") in md
    # with the default of 3 seeds neither `rec` (2) nor `res` (1) is ranked
    md3 = study.write_v2_report([runs_a, runs_b], results, tmp_path / "s3.md").read_text()
    # the command writes the same report and the selection curves of every run
    assert study.main(["report", "--suite", "v2", "--runs", str(runs_a), str(runs_b),
                       "--results", str(results), "--out", str(tmp_path / "cli.md"),
                       "--curves", str(tmp_path / "curves.png")]) == 0
    assert (tmp_path / "cli.md").read_text() == md3
    assert (tmp_path / "curves.png").stat().st_size > 0
    assert "Best" not in md3 and "| `res` (n=1) | graph-cycle-n6 | 1.00 ± 0.00 |" in md3


def test_runs_in_two_folders_with_the_same_seed_are_an_error(tmp_path):
    _run(tmp_path / "a", "rec", 0, 1.0, 1.0, [(1.0, 0.1, 1)])
    _run(tmp_path / "b", "rec", 0, 1.0, 1.0, [(1.0, 0.1, 1)])
    with pytest.raises(ValueError, match="rec/seed0 is in both"):
        study.write_v2_report([tmp_path / "a", tmp_path / "b"], tmp_path, tmp_path / "s.md")


def test_pretrained_v2_takes_the_training_seed_selection_and_keeps_the_same_seed(tmp_path):
    runs, results, pre, rows = (tmp_path / n for n in ("runs", "study", "pre", "rows"))
    # seed 0 is better on the TEST split, seed 1000 on the training-seed selection
    _run(runs, "rec", 0, 1.0, 1.0, [(0.8, 0.1, 1)])
    _run(runs, "rec", 1000, 1.0, 1.0, [(0.9, 0.3, 1)])
    _result(results / "rec" / "seed0.json", {"pinned": {"success": 1.0}})
    _result(results / "rec" / "seed1000.json", {"pinned": {"success": 0.2}})
    (pre / "rec").mkdir(parents=True)
    (pre / "rec" / "agent.json").write_text(json.dumps({"train_config": {"seed": 0}}))
    (pre / "README.md").write_text("hand-written\n")
    out = study.export_pretrained_v2(runs, results, pre, rows)
    assert out == {"rec": {"seed": 1000, "replaced": True, "previous_seed": 0}}
    assert (pre / "rec" / "policy.pt").read_bytes() == b"rec@1000"
    row = json.loads((rows / "rec.json").read_text())
    assert row["policy"] == {"spec": str(pre / "rec"), "policy_id": "rec"}
    assert row["entries"]["pinned"]["metrics"]["success"]["mean"] == 0.2
    assert (pre / "README.md").read_text() == "hand-written\n"
    # run again: the agent there is already seed 1000's, nothing is rewritten
    (rows / "rec.json").unlink()
    again = study.export_pretrained_v2(runs, results, pre, rows)
    assert again == {"rec": {"seed": 1000, "replaced": False, "previous_seed": 1000}}
    assert not (rows / "rec.json").exists()
