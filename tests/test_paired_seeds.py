"""agents/report.py's comparison of two recipes over training seeds on paired test seeds
(:func:`paired_seed_comparison`, :func:`sign_test`) against closed forms and SciPy, on
synthetic result files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from uav_attitude_env.agents import report

scipy_stats = pytest.importorskip("scipy.stats")


def _result(path, per_seed: dict[str, list[float]], seeds):
    path.write_text(json.dumps({"entries": {"pinned": {"seeds": list(seeds),
                                                       "per_seed": per_seed}}}))
    return path


@pytest.mark.parametrize("d", [[1, -2, 3, 4, 5, 0, 7, 8, -1, 2], [1] * 12, [-1] * 3 + [2] * 9,
                               [0, 0, 0], [0.5, -0.5]])
def test_sign_test_matches_scipy_binomtest(d):
    d = np.asarray(d, dtype=float)
    k, n = int((d > 0).sum()), int((d != 0).sum())
    want = 1.0 if n == 0 else scipy_stats.binomtest(k, n, 0.5).pvalue
    assert report.sign_test(d) == pytest.approx(want, rel=1e-12)


def test_mean_difference_of_training_seed_means_and_counts(tmp_path):
    rng = np.random.default_rng(1)
    n = 20
    seeds = range(200000, 200000 + n)
    a = rng.normal(1.0, 1.0, (3, n))
    b = rng.normal(2.0, 1.0, (2, n))  # the lists need not be the same length
    fa = [_result(tmp_path / f"a{k}.json", {"itae": list(a[k])}, seeds) for k in range(3)]
    fb = [_result(tmp_path / f"b{k}.json", {"itae": list(b[k])}, seeds) for k in range(2)]
    out = report.paired_seed_comparison(fa, fb, "pinned", metrics=("itae", "absent"))
    assert set(out) == {"itae"}
    r = out["itae"]
    d = a.mean(axis=0) - b.mean(axis=0)
    assert r["mean_diff"] == pytest.approx(d.mean())
    assert r["mean_a"] == pytest.approx(a.mean()) and r["mean_b"] == pytest.approx(b.mean())
    assert r["per_seed_a"] == pytest.approx(list(a.mean(axis=1)))
    # itae is lower-is-better: a is better where d < 0
    assert (r["better_a"], r["better_b"], r["ties"]) == (int((d < 0).sum()), int((d > 0).sum()), 0)
    assert r["sign_p"] == pytest.approx(scipy_stats.binomtest(int((d > 0).sum()), n).pvalue)
    lo, hi = r["ci95"]
    assert lo <= r["mean_diff"] <= hi
    # the two-level interval also carries the training-seed spread, so it is no narrower
    assert r["ci95_seeds"][1] - r["ci95_seeds"][0] >= 0.9 * (hi - lo)


def test_success_is_higher_is_better_and_constant_difference_has_a_point_interval(tmp_path):
    seeds = range(5)
    fa = [_result(tmp_path / "a.json", {"success": [1.0] * 5}, seeds)]
    fb = [_result(tmp_path / "b.json", {"success": [0.0, 0.0, 0.0, 0.0, 1.0]}, seeds)]
    r = report.paired_seed_comparison(fa, fb, "pinned", metrics=("success",))["success"]
    assert (r["better_a"], r["better_b"], r["ties"]) == (4, 0, 1)
    assert r["mean_diff"] == pytest.approx(0.8)
    same = [_result(tmp_path / "c.json", {"success": [0.0] * 5}, seeds)]
    r0 = report.paired_seed_comparison(fa, same, "pinned", metrics=("success",))["success"]
    assert r0["ci95"] == pytest.approx([1.0, 1.0]) and r0["ci95_seeds"] == pytest.approx([1.0, 1.0])


def test_bootstrap_interval_matches_the_normal_approximation_on_many_seeds(tmp_path):
    """For n = 400 test seeds the percentile bootstrap CI of a mean is mean ± 1.96 s/√n
    to within a few per cent of its width."""
    rng = np.random.default_rng(2)
    n = 400
    a, b = rng.normal(0.0, 1.0, (1, n)), rng.normal(0.3, 1.0, (1, n))
    fa = [_result(tmp_path / "a.json", {"itae": list(a[0])}, range(n))]
    fb = [_result(tmp_path / "b.json", {"itae": list(b[0])}, range(n))]
    r = report.paired_seed_comparison(fa, fb, "pinned", metrics=("itae",),
                                      resamples=4000)["itae"]
    d = a[0] - b[0]
    half = scipy_stats.norm.ppf(0.975) * d.std(ddof=1) / np.sqrt(n)
    assert r["ci95"] == pytest.approx([d.mean() - half, d.mean() + half], abs=0.08 * half)


def test_different_test_seeds_or_empty_lists_are_refused(tmp_path):
    fa = [_result(tmp_path / "a.json", {"itae": [1.0, 2.0]}, (1, 2))]
    fb = [_result(tmp_path / "b.json", {"itae": [1.0, 2.0]}, (3, 4))]
    with pytest.raises(ValueError, match="other seeds"):
        report.paired_seed_comparison(fa, fb, "pinned")
    with pytest.raises(ValueError, match="non-empty"):
        report.paired_seed_comparison([], fb, "pinned")


def test_paired_recipes_tool_reads_seed_files_and_writes_the_comparison(tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "tools" / "paired_recipes.py"
    spec = importlib.util.spec_from_file_location("tools_paired_recipes", path)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    seeds = range(4)
    for rec, base in (("m", 1.0), ("n", 3.0)):
        (tmp_path / rec).mkdir()
        for s in (0, 1000, 2000):
            _result(tmp_path / rec / f"seed{s}.json",
                    {"itae": [base + s / 1000 + j for j in seeds],
                     "success": [1.0 if rec == "m" else 0.0] * 4}, seeds)
    out = tmp_path / "cmp.json"
    tool.main(["--results", str(tmp_path), "--entry", "pinned", "--a", "m", "--b", "n",
               "--json", str(out)])
    text = capsys.readouterr().out
    assert "| itae |" in text and "| success |" in text
    res = json.loads(out.read_text())
    assert res["a_files"] == ["seed0.json", "seed1000.json", "seed2000.json"]
    assert res["metrics"]["itae"]["mean_diff"] == pytest.approx(-2.0)
    assert res["metrics"]["success"]["better_a"] == 4


@pytest.mark.parametrize("name", ["ppo-fast-graph-pinned", "ppo-fast-graph-comm-delay"])
def test_message_recipes_differ_from_their_baseline_only_in_message_dim(name):
    """The message comparison is only fair if the pair differs in ``message_dim`` alone."""
    from uav_attitude_env.agents.config import load_recipes

    table = load_recipes()
    a, b = dict(table[name]), dict(table[f"{name}-nomsg"])
    a.pop("notes", None), b.pop("notes", None)
    b_over = dict(b["scenario_overrides"])
    assert b_over.pop("communication") == {"message_dim": 0}
    assert "communication" not in a["scenario_overrides"]
    assert b_over == a["scenario_overrides"]
    a.pop("scenario_overrides"), b.pop("scenario_overrides")
    assert a == b
