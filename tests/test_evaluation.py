"""Evaluation suite, runner and leaderboard: determinism, ordering, bad input, seed guard."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uav_attitude_env.evaluation import leaderboard as lb
from uav_attitude_env.evaluation.runner import bootstrap_ci, evaluate, write_result
from uav_attitude_env.registry import resolve_policy
from uav_attitude_env.scenario import make_scenario
from uav_attitude_env.suites import (
    SUITE_V1,
    Suite,
    SuiteEntry,
    TestSeedAccessError,
    training_context,
)

# short episodes: 10 s at 100 Hz; the expert settles in ~5 s
TINY = Suite("tiny-test", (
    SuiteEntry("paper", "paper2022", {"horizon": 10.0}, (0, 1), (500, 501, 502)),
    SuiteEntry("noisy", "paper2022", {"horizon": 2.0, "sensor_noise": {"attitude_std": 0.01}},
               (0,), (600, 601), core=False, sweep=("noise", 0.01)),
))


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    d = tmp_path_factory.mktemp("results")
    pols = ["zero", "fntsmc", "rfc-a", "pd"]
    out = {}
    for p in pols:
        r = evaluate(p, TINY, split="test", progress=False)
        out[p] = (r, write_result(r, d / f"{p}.json"))
    return out


# ---------------------------------------------------------------------- suite v1
def test_suite_v1_covers_the_required_conditions():
    S = SUITE_V1
    scen = {e.name: e.build() for e in S.entries}
    names = {e.scenario for e in S.entries}
    assert {"paper2022", "paper2022-tv", "quadrotor", "randomized"} <= names
    assert max(s.randomization.inertia_uncertainty for s in scen.values() if s.randomization) >= 0.3
    assert any(s.disturbance.scale == 3.0 for s in scen.values())
    assert any(np.all(s.torque_limit < 100.0) and s.name == "paper2022" for s in scen.values())
    assert any(s.sensor_noise.active for s in scen.values())
    assert any(s.num_followers == 8 and s.randomization is not None for s in scen.values())
    for e in S.entries:
        assert not set(e.train_seeds) & set(e.test_seeds)
    assert {e.sweep[0] for e in S.entries if e.sweep} == {"disturbance_scale", "inertia_uncertainty"}


def test_suite_hash_is_stable_and_sensitive():
    h = SUITE_V1.hash
    assert len(h) == 64 and h == Suite("v1", SUITE_V1.entries, description=SUITE_V1.description,
                                       hash_scheme=1).hash
    e0 = SUITE_V1.entries[0]
    changed = SuiteEntry(e0.name, e0.scenario, {**e0.overrides, "horizon": 21.0},
                         e0.train_seeds, e0.test_seeds, e0.core, e0.sweep, e0.description)
    assert Suite("v1", (changed,) + SUITE_V1.entries[1:],
                 description=SUITE_V1.description, hash_scheme=1).hash != h


def test_make_scenario_nested_overrides_and_errors():
    s = make_scenario("paper2022", disturbance={"scale": 3.0}, horizon=5.0)
    assert s.disturbance.scale == 3.0 and s.horizon == 5.0
    with pytest.raises(ValueError, match="bogus"):
        make_scenario("paper2022", disturbance={"bogus": 1})
    with pytest.raises(ValueError, match="horizont"):
        make_scenario("paper2022", horizont=1.0)
    with pytest.raises(ValueError, match="both splits"):
        SuiteEntry("x", "paper2022", {}, (1, 2), (2, 3))


# ---------------------------------------------------------------------- seed guard
def test_test_seeds_refused_inside_training_context():
    assert SUITE_V1.seeds("paper2022", split="test")
    with pytest.raises(TypeError):
        SUITE_V1.seeds("paper2022")  # split is keyword-only and required
    with pytest.raises(ValueError, match="split"):
        SUITE_V1.seeds("paper2022", split="validation")
    with training_context():
        assert SUITE_V1.seeds("paper2022", split="train") == SUITE_V1.entries[0].train_seeds
        with pytest.raises(TestSeedAccessError, match="test seeds requested from training code"):
            SUITE_V1.seeds("paper2022", split="test")
        with pytest.raises(TestSeedAccessError, match="evaluate"):
            evaluate("zero", TINY, split="test", progress=False)
        r = evaluate("zero", TINY, split="train", progress=False, max_steps=5)
        assert r["suite"]["split"] == "train" and r["entries"]["paper"]["seeds"] == [0, 1]
    assert SUITE_V1.seeds("paper2022", split="test")  # guard lifted on exit


def test_training_context_reaches_child_processes():
    import subprocess
    import sys

    code = ("from uav_attitude_env.suites import SUITE_V1; "
            "SUITE_V1.seeds('paper2022', split='test')")
    with training_context():
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode != 0 and "TestSeedAccessError" in p.stderr
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# ---------------------------------------------------------------------- bad input
def test_unknown_policy_name():
    with pytest.raises(ValueError, match="unknown policy 'no-such-policy'"):
        resolve_policy("no-such-policy")


@pytest.mark.parametrize("spec, match", [
    ("a:b:c", "malformed import path"),
    ("mod:1x", "malformed import path"),
    ("no_such_module_xyz:Policy", "cannot import module 'no_such_module_xyz'"),
    ("uav_attitude_env.policy:NoSuchPolicy", "has no attribute 'NoSuchPolicy'"),
])
def test_bad_import_paths(spec, match):
    with pytest.raises(ValueError, match=match):
        resolve_policy(spec)


def test_import_path_and_object_policies():
    from uav_attitude_env.policy import ZeroPolicy

    assert resolve_policy("uav_attitude_env.policy:ZeroPolicy").describe()["policy_id"] == "zero"
    assert resolve_policy(ZeroPolicy()).describe()["kind"] == "object"
    with pytest.raises(TypeError, match="SUITE_V1.*not a Policy"):
        resolve_policy("uav_attitude_env.suites:SUITE_V1")
    with pytest.raises(TypeError, match="returned int, not a uav_attitude_env.policy.Policy"):
        resolve_policy(lambda: 3)


def test_agent_file_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        resolve_policy(str(tmp_path / "missing.zip"))
    f = tmp_path / "agent.zip"
    f.write_bytes(b"PK")
    with pytest.raises(ValueError, match="refusing to load a stable-baselines3 model.zip"):
        resolve_policy(str(f))


def test_corrupt_and_mismatched_result_files(results, tmp_path):
    bad = tmp_path / "corrupt.json"
    bad.write_text('{"format": "uav-attitude-eval-result/1", "suite": ')
    with pytest.raises(lb.ResultFileError, match="corrupt.json"):
        lb.load_result(bad)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(lb.ResultFileError, match="other.json.*not an evaluation result"):
        lb.load_result(other)
    r0, p0 = next(iter(results.values()))
    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({k: v for k, v in r0.items() if k != "policy"}))
    with pytest.raises(lb.ResultFileError, match="missing.json.*policy"):
        lb.load_result(missing)
    # a v1 result whose hash is not the v1 hash
    fake = dict(r0, suite=dict(r0["suite"], name="v1", hash="0" * 64))
    fp = tmp_path / "fake_v1.json"
    fp.write_text(json.dumps(fake))
    with pytest.raises(lb.ResultFileError, match="fake_v1.json.*hash mismatch"):
        lb.load_result(fp)
    # mixing results of different suite definitions
    mixed = dict(r0, suite=dict(r0["suite"], hash="1" * 64))
    mp_ = tmp_path / "mixed.json"
    mp_.write_text(json.dumps(mixed))
    with pytest.raises(lb.ResultFileError, match="mixed.json.*differs"):
        lb.load_results([p0, mp_])


# ---------------------------------------------------------------------- determinism
def test_same_seeds_same_numbers_across_workers(results):
    pol = "fntsmc"
    r1 = results[pol][0]
    r2 = evaluate(pol, TINY, split="test", workers=2, progress=False)
    assert r1["entries"] == r2["entries"]
    assert r1["suite"]["hash"] == r2["suite"]["hash"] == TINY.hash
    assert r1["policy"]["policy_id"] == pol


@pytest.mark.parametrize("pol", ["zero", "random", "fntsmc", "pd-ndo"])
def test_batched_evaluation_is_bit_identical(pol, results):
    ref = results[pol][0] if pol in results else evaluate(pol, TINY, split="test", progress=False)
    r = evaluate(pol, TINY, split="test", progress=False, batch=3)
    assert r["entries"] == ref["entries"]


def test_spawned_workers_give_the_same_numbers(results):
    # the start method used for saved agents (torch in the parent must not be forked)
    r = evaluate("zero", TINY, split="test", workers=2, progress=False, start_method="spawn")
    assert r["entries"] == results["zero"][0]["entries"]


def test_bootstrap_ci_is_seeded_and_brackets_the_mean():
    v = np.random.default_rng(3).normal(size=20)
    a, b = bootstrap_ci(v, seed=7), bootstrap_ci(v, seed=7)
    assert a == b and a[1] < a[0] < a[2]
    assert a[0] == pytest.approx(v.mean())
    assert bootstrap_ci([2.5]) == (2.5, 2.5, 2.5)


def test_bootstrap_ci_is_the_percentile_bootstrap_of_its_seeded_draw():
    """Mean and 2.5/97.5 % quantiles of the means of B resamples drawn as
    ``default_rng(seed).integers(0, n, (B, n))``, for several value sets sharing
    (n, B, seed) (the draw is reused between them, and never changed by a call)."""
    rng = np.random.default_rng(0)
    for n, B, seed in ((20, 2000, 0), (20, 2000, 0), (7, 500, 3), (20, 300, 0)):
        v = rng.normal(size=n)
        idx = np.random.default_rng(seed).integers(0, n, size=(B, n))
        q = (1.0 - 0.95) / 2.0
        lo, hi = np.quantile(v[idx].mean(axis=1), [q, 1.0 - q])
        assert bootstrap_ci(v, B, 0.95, seed) == (float(v.mean()), float(lo), float(hi))


def test_result_contents(results):
    r = results["zero"][0]
    assert r["package_version"] and r["suite"]["hash"] == TINY.hash
    m = r["entries"]["paper"]["metrics"]["itae"]
    assert m["n"] == 3 and m["ci95"][0] <= m["mean"] <= m["ci95"][1]
    assert r["entries"]["paper"]["seeds"] == [500, 501, 502]


# ---------------------------------------------------------------------- ordering
def test_expert_beats_rfc_a_on_steady_state_error(results):
    ex = results["fntsmc"][0]["entries"]["paper"]["per_seed"]["steady_state_error_deg"]
    rfc = results["rfc-a"][0]["entries"]["paper"]["per_seed"]["steady_state_error_deg"]
    assert all(a < b for a, b in zip(ex, rfc))


def test_every_baseline_beats_zero_on_itae(results):
    zero = results["zero"][0]["entries"]["paper"]["metrics"]["itae"]["mean"]
    for p in ("fntsmc", "rfc-a", "pd"):
        assert results[p][0]["entries"]["paper"]["metrics"]["itae"]["mean"] < zero, p


# ---------------------------------------------------------------------- leaderboard
def test_leaderboard_normalisation_and_outputs(results, tmp_path):
    paths = [p for _, p in results.values()]
    out = lb.write_leaderboard(paths, tmp_path / "lb")
    md = out["markdown"].read_text()
    assert "| `fntsmc` |" in md and "noise" in md
    assert (tmp_path / "lb" / "index.html").exists()
    assert (tmp_path / "lb" / "robustness_noise.png").exists()
    sc = lb.normalised_scores(lb.load_results(paths))
    assert sc["zero"]["score"] == 0.0 and sc["fntsmc"]["score"] == 1.0
    r = {k: v[0]["entries"]["paper"]["metrics"]["itae"]["mean"] for k, v in results.items()}
    assert sc["pd"]["paper"] == pytest.approx((r["zero"] - r["pd"]) / (r["zero"] - r["fntsmc"]))


def test_metrics_reproduce_spec_reference_numbers():
    """docs/spec.md (c), law C, sat, O2, dt = 1e-2, 30 s, seeds 0-4 (an independent reference
    simulation): ts 4.67 s, peak|u| 39.9 N·m, HF 0.008 N·m, obs RMS 0.0119 N·m; RFC-A:
    ts 4.72 s, ss max‖q̃‖ 3.7e-3."""
    spec = Suite("spec-c", (SuiteEntry("paper", "paper2022", {"horizon": 30.0}, (), range(5)),))
    ex = evaluate("fntsmc", spec, split="test", progress=False, batch=5)["entries"]["paper"]
    m = {k: v["mean"] for k, v in ex["metrics"].items()}
    assert m["settling_time"] == pytest.approx(4.67, abs=0.05)
    assert m["peak_torque"] == pytest.approx(39.9, rel=0.02)
    assert m["chatter"] == pytest.approx(0.008, abs=0.002)
    assert m["observer_error"] == pytest.approx(0.0119, rel=0.05)
    rfc = evaluate("rfc-a", spec, split="test", progress=False, batch=5)["entries"]["paper"]
    r = {k: v["mean"] for k, v in rfc["metrics"].items()}
    assert r["settling_time"] == pytest.approx(4.72, abs=0.05)
    assert r["steady_state_error_q"] == pytest.approx(3.7e-3, rel=0.05)


def test_committed_v1_results_match_the_current_suite():
    """results/v1/*.json and the packaged references must carry the current v1 hash (else
    run results/v1/regenerate.sh)."""
    from pathlib import Path

    files = sorted((Path(__file__).parent.parent / "results" / "v1").glob("*.json"))
    files += sorted((lb.REFERENCES_DIR / "v1").glob("*.json"))
    res = lb.load_results(files)  # raises naming the file on a hash mismatch
    ids = {r["policy"]["policy_id"] for r in res}
    assert {"zero", "random", "pd", "rfc-a", "fntsmc", "fntsmc-quadrotor"} <= ids
    assert all(r["suite"]["complete"] and r["suite"]["split"] == "test" for r in res)


# ---------------------------------------------------------------------- references, page
def test_packaged_references_make_a_lone_result_scoreable(tmp_path):
    """A user's own v1 result file alone (as from a wheel install): the packaged zero and
    expert results are added, no warning, and the user's row gets scores."""
    import shutil
    import warnings
    from pathlib import Path

    mine = tmp_path / "pd.json"
    shutil.copy(Path(__file__).resolve().parents[1] / "results" / "v1" / "pd.json", mine)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = lb.with_references(lb.load_results([mine]))
    ids = {r["policy"]["policy_id"]: r.get("_reference", False) for r in res}
    assert ids == {"pd": False, "zero": True, "fntsmc": True, "fntsmc-quadrotor": True}
    sc = lb.normalised_scores(res)
    assert sc["zero"]["score"] == 0.0 and 0.0 < sc["pd"]["score"] < 1.0
    assert all(v is not None for v in sc["pd"].values())


def test_missing_reference_warns_naming_it_and_the_command(results, tmp_path):
    paths = [results["pd"][1], results["fntsmc"][1]]  # no zero policy, unknown suite
    with pytest.warns(UserWarning, match=r"reference result 'zero' for suite 'tiny-test' is "
                      r"not packaged.*uav-attitude evaluate zero --suite tiny-test --split test"):
        out = lb.write_leaderboard(paths, tmp_path / "lb", plots=False)
    assert "| `pd` | – |" in out["markdown"].read_text()


def test_duplicate_policy_ids_are_refused(results, tmp_path):
    import shutil

    twin = tmp_path / "twin.json"
    shutil.copy(results["pd"][1], twin)
    with pytest.raises(lb.ResultFileError, match=r"policy id 'pd' is also the policy id of"):
        lb.load_results([results["pd"][1], twin])


def test_page_structure(results, tmp_path):
    """Static checks of the page (the browser test checks behaviour): a sortable table per
    view, viewport meta, distinct titles, alt text, links to each result and config."""
    from html.parser import HTMLParser

    class P(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tags, self.title, self._t = [], "", False

        def handle_starttag(self, tag, attrs):
            self.tags.append((tag, dict(attrs)))
            self._t = tag == "title"

        def handle_data(self, data):
            if self._t:
                self.title += data

        def handle_endtag(self, tag):
            self._t = False

    paths = [p for _, p in results.values()]
    pages = {}
    for title in (None, "learned agents"):
        out = tmp_path / (title or "main").replace(" ", "_")
        lb.write_leaderboard(paths, out, title=title)
        p = P()
        p.feed((out / "index.html").read_text())
        pages[title] = (p, out)
    main, out = pages[None]
    assert main.title != pages["learned agents"][0].title
    assert ("meta", {"name": "viewport", "content": "width=device-width, initial-scale=1"}) \
        in main.tags
    tables = [a for t, a in main.tags if t == "table"]
    assert len(tables) == len(lb.views(lb.load_results(paths)))
    assert all("sortable" in a["class"] for a in tables)
    imgs = [a for t, a in main.tags if t == "img"]
    assert imgs and all(a.get("alt") and (out / a["src"]).is_file() for a in imgs)
    hrefs = {a["href"] for t, a in main.tags if t == "a" and not a["href"].startswith("#")}
    for pid, (_, path) in results.items():
        assert any((out / h).resolve() == path.resolve() for h in hrefs), pid
        assert f"configs/{pid}.json" in hrefs
    assert not any(t in ("link", "script") and "src" in a for t, a in main.tags)  # offline


def test_energy_ratio_is_the_geometric_mean_over_core_entries(results):
    res = lb.load_results([p for _, p in results.values()])
    er = lb.energy_ratio(res)
    assert er["fntsmc"] == pytest.approx(1.0)
    e = {k: v[0]["entries"]["paper"]["metrics"]["control_energy"]["mean"] for k, v in results.items()}
    assert er["pd"] == pytest.approx(e["pd"] / e["fntsmc"])  # TINY has one core entry
    assert er["zero"] is None  # zero energy: no ratio
