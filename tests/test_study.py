"""The learning study's tooling (tools/study.py, tools/search.py, agents/report.py): statistics against
numpy on synthetic result files, the whole pipeline on a tiny run, and (marked slow) a few
minutes of each from-scratch recipe on ladder-1 beating the zero and random policies."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from uav_attitude_env.agents import load_policy, report  # noqa: E402
from uav_attitude_env.agents.config import TrainConfig, recipe  # noqa: E402
from uav_attitude_env.agents.train import train  # noqa: E402

from uav_attitude_env.evaluation import evaluate  # noqa: E402


def load_tool(name: str):
    """A repository script of tools/ (not installed with the package) as a module."""
    path = Path(__file__).resolve().parents[1] / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"tools_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


study = load_tool("study")


def _result(path, per_seed: dict[str, list[float]], seeds=(1, 2, 3, 4)):
    path.write_text(json.dumps({"entries": {"paper2022": {
        "seeds": list(seeds), "per_seed": per_seed,
        "metrics": {k: {"mean": float(np.mean(v))} for k, v in per_seed.items()}}}}))
    return path


def test_seed_summary_is_mean_and_sample_std_across_files(tmp_path):
    rng = np.random.default_rng(0)
    vals = rng.uniform(0, 1, (3, 4))
    files = [_result(tmp_path / f"s{i}.json", {"itae": list(vals[i])}) for i in range(3)]
    s = report.seed_summary(files, metrics=("itae",))["paper2022"]["itae"]
    per_file = vals.mean(axis=1)
    assert s["mean"] == pytest.approx(per_file.mean())
    assert s["std"] == pytest.approx(per_file.std(ddof=1))
    assert (s["min"], s["max"], s["n"]) == (pytest.approx(per_file.min()),
                                            pytest.approx(per_file.max()), 3)


def test_paired_comparison_counts_wins_and_brackets_the_mean(tmp_path):
    a = _result(tmp_path / "a.json", {"itae": [1.0, 2.0, 3.0, 10.0]})
    b = _result(tmp_path / "b.json", {"itae": [2.0, 2.5, 2.0, 11.0]})
    pc = report.paired_comparison(a, b, metrics=("itae",))["itae"]
    d = np.array([-1.0, -0.5, 1.0, -1.0])
    assert pc["mean_diff"] == pytest.approx(d.mean()) and pc["wins_a"] == 3 and pc["n"] == 4
    assert d.min() <= pc["ci95"][0] <= pc["mean_diff"] <= pc["ci95"][1] <= d.max()
    c = _result(tmp_path / "c.json", {"itae": [1.0, 1.0, 1.0, 1.0]}, seeds=(5, 6, 7, 8))
    with pytest.raises(ValueError, match="different seeds"):
        report.paired_comparison(a, c)


def test_pipeline_on_a_tiny_run(tmp_path):
    """train → evaluate (test split, every v1 entry) → report → pretrained; the pretrained
    agent loads and acts exactly as the run's selected agent."""
    runs, results, pre = tmp_path / "runs", tmp_path / "results", tmp_path / "pre"
    cfg = recipe("ppo-shared-ladder1", timesteps=2048, select_every=1024, select_seeds=2,
                 n_envs=2, algo_kwargs={"n_steps": 512, "batch_size": 512, "n_epochs": 1},
                 checkpoint_freq=2048, out=str(runs / "ppo-shared-ladder1" / "seed0"))
    train(cfg, progress=False)
    [f] = study.evaluate_runs(runs, results)
    res = json.loads(f.read_text())
    assert res["policy"]["policy_id"] == "ppo-shared-ladder1@seed0"
    assert res["suite"]["complete"] and res["suite"]["split"] == "test"
    md = study.write_report(runs, results, tmp_path / "curves.png").read_text()
    assert "`ppo-shared-ladder1`" in md and (tmp_path / "curves.png").is_file()
    chosen = study.export_pretrained(runs, results, pre)
    assert set(chosen) == {"ppo-shared-ladder1"}
    row = json.loads((results / "ppo-shared-ladder1.json").read_text())
    assert row["policy"]["policy_id"] == "ppo-shared-ladder1"
    assert row["entries"] == res["entries"]
    [again] = study.rescore_pretrained(pre, tmp_path / "rescored")
    assert json.loads(again.read_text())["entries"] == res["entries"]
    obs = np.random.default_rng(1).uniform(-1, 1, (3, 1, 21))
    a, b = load_policy(pre / "ppo-shared-ladder1"), load_policy(runs / "ppo-shared-ladder1"
                                                               / "seed0" / "best")
    from uav_attitude_env.scenario import make_scenario

    nominal = make_scenario("ladder-1").nominal()
    for p in (a, b):
        p.reset_batch([nominal] * 3)
    np.testing.assert_array_equal(a.act_batch(obs), b.act_batch(obs))
    assert "ppo-shared-ladder1" in (pre / "README.md").read_text()


FROM_SCRATCH = ("ppo-shared-ladder1", "ppo-shared-paper2022", "ppo-shared-stack4-paper2022",
                "ppo-centralized-paper2022", "sac-centralized-paper2022")


@pytest.mark.slow
@pytest.mark.parametrize("name", FROM_SCRATCH)
def test_a_few_minutes_of_each_recipe_beat_zero_and_random_on_ladder1(name, tmp_path):
    """Each from-scratch recipe's settings, trained on ladder-1 for about two minutes,
    score a lower mean ITAE than the zero and the random policy on ladder-1's test seeds."""
    steps = {"sac": 60_000}.get(name.split("-")[0], 600_000)  # SAC: ~250 steps/s here
    kw = dict(scenario="ladder-1", timesteps=steps, select_every=0,
              checkpoint_freq=steps, out=str(tmp_path / name))
    cfg = recipe(name, **kw)
    assert isinstance(cfg, TrainConfig)
    train(cfg, progress=False)

    def itae(policy):
        r = evaluate(policy, split="test", entries=["ladder-1"], progress=False, batch=10)
        return r["entries"]["ladder-1"]["metrics"]["itae"]["mean"]

    learned = itae(str(tmp_path / name))
    assert learned < itae("zero") and learned < itae("random"), learned


def test_optuna_search_records_space_trials_and_best(tmp_path):
    pytest.importorskip("optuna")
    import csv

    search = load_tool("search")

    out = tmp_path / "search"
    best = search.search("ppo-shared-ladder1", trials=2, timesteps=1024, out=out,
                         runs=tmp_path / "runs")
    space = json.loads((out / "space.json").read_text())
    assert space["recipe"] == "ppo-shared-ladder1" and "learning_rate" in space["space"]
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert len(rows) == 2
    for r in rows:
        assert float(r["objective"]) == pytest.approx(
            search.objective_value(float(r["success"]), float(r["steady_state_error_deg"])))
    assert json.loads((out / "best.json").read_text()) == best
    assert best["objective"] == max(float(r["objective"]) for r in rows)
    assert best["overrides"]["net_arch"] == [best["params"]["width"]] * 2


# tier: run with `pytest -m integration` (CI runs every tier, see .ci/run)
pytestmark = pytest.mark.integration
