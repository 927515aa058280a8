"""The suite hash (uav_attitude_env/suites.py, docs/evaluation.md "What the suite hash
covers"): scheme 2 digests exactly what changes a result or a score and no prose; scheme 1
is frozen for suite v1; results stamped with v2's old (scheme-1) hash are refused; a
change of numbers without a :data:`RESULTS_VERSION` bump fails a re-run of a committed v2
episode; tools/restamp_v2.py only moves a stamp made under the current definition."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import uav_attitude_env.suites as S
import uav_attitude_env.task as T
from uav_attitude_env.evaluation import scoring as sc
from uav_attitude_env.scenario import Scenario
from uav_attitude_env.suites import SUITE_V1, SUITE_V2, Suite

ROOT = Path(__file__).resolve().parents[1]

#: the hash every committed v1 result carries (frozen: results/v1 must not change)
V1_HASH = "47786306024deae0d80dc620e9590ecae85960894b09cffb5f9c9f865b24a215"
#: what scheme 2 digests, at the top level, per entry (docs/evaluation.md lists each)
SCHEME2_KEYS = {"hash_scheme", "results_version", "name", "metric_params", "task", "entries"}
ENTRY_KEYS = {"name", "train_seeds", "test_seeds", "core", "sweep", "expert", "scenario"}
TASK_KEYS = {"observation", "communication", "reward_terms"}


def small(suite: Suite = SUITE_V2, n: int = 2, **kw) -> Suite:
    """A fresh suite of the first ``n`` entries of ``suite`` (``kw`` replaces fields)."""
    base = dict(name=suite.name, entries=suite.entries[:n], metric_params=suite.metric_params,
                description=suite.description, hash_scheme=2)
    return Suite(**{**base, **kw})


def with_entry(suite: Suite, **changes) -> Suite:
    e0 = dataclasses.replace(suite.entries[0], **changes)
    return dataclasses.replace(suite, entries=(e0,) + suite.entries[1:])


# ---------------------------------------------------------------------- the two schemes


def test_v1_is_frozen_on_scheme_1_and_v2_is_on_scheme_2():
    assert SUITE_V1.hash_scheme == 1 and SUITE_V1.hash == V1_HASH == SUITE_V1.digest(1)
    assert SUITE_V2.hash_scheme == 2 and SUITE_V2.hash == SUITE_V2.digest(2)
    assert SUITE_V2.hash != SUITE_V2.digest(1)
    # scheme 1 over-covers: v1's description is in its hash
    assert dataclasses.replace(SUITE_V1, description="other words").hash != V1_HASH


def test_hash_scheme_is_validated():
    for bad in (0, 3, True, "2"):
        with pytest.raises(ValueError, match="hash_scheme"):
            small(hash_scheme=bad)
    with pytest.raises(ValueError, match="hash scheme"):
        SUITE_V2.hash_payload(3)


def test_the_covered_fields_are_listed_and_documented():
    p = small().hash_payload()
    assert set(p) == SCHEME2_KEYS and p["results_version"] == S.RESULTS_VERSION
    assert set(p["task"]) == TASK_KEYS
    for e in p["entries"]:
        assert set(e) == ENTRY_KEYS
        # every field of the resolved scenario but its name (a label), defaults included
        assert set(e["scenario"]) == {f.name for f in dataclasses.fields(Scenario)} - {"name"}
    # what the task digest holds: names and widths in vector order, and the reward terms
    obs = p["task"]["observation"]
    assert [o[0] for o in obs] == [x.name for x in T.DEFAULT_TASK.observation]
    assert sum(o[1] for o in obs) == T.OBS_DIM
    assert [t[0] for t in p["task"]["reward_terms"]] == list(T.REWARD_TERMS)
    # no prose anywhere in the payload
    text = json.dumps(p, ensure_ascii=False)
    for e in SUITE_V2.entries[:2]:
        assert e.description not in text
    for x in T.DEFAULT_TASK.observation:
        assert x.meaning not in text
    # docs/evaluation.md names every covered key
    doc = (ROOT / "docs" / "evaluation.md").read_text()
    sec = doc[doc.index("### What the suite hash covers"):]
    sec = sec[:sec.index("\n## ")]
    for k in SCHEME2_KEYS | ENTRY_KEYS | TASK_KEYS | {"RESULTS_VERSION"}:
        assert f"`{k}`" in sec, k


# ---------------------------------------------------------------------- prose vs results


def test_descriptions_never_change_a_scheme_2_hash():
    for suite in (SUITE_V1, SUITE_V2):
        s = small(suite)
        h = s.digest(2)
        reworded = dataclasses.replace(
            s, description="reworded", entries=tuple(
                dataclasses.replace(e, description=f"other words {i}")
                for i, e in enumerate(s.entries)))
        assert reworded.digest(2) == h
        # ... but they do change scheme 1 (its known over-coverage)
        assert reworded.digest(1) != s.digest(1)


def test_the_recipe_is_not_covered_only_its_resolution():
    """Two ways of writing the same scenario (an override equal to the default) are one
    suite: no number can differ."""
    s = small()
    e0 = s.entries[0]
    for extra in ({"max_rate": e0.build().max_rate}, {"sensor_delay": 0.0}):
        same = with_entry(s, overrides={**e0.overrides, **extra})
        assert same.entries[0].overrides != e0.overrides and same.digest(2) == s.digest(2)


@pytest.mark.parametrize("change", [
    "horizon", "disturbance", "late-field", "train-seed", "test-seed", "core", "sweep",
    "expert", "entry-name", "entry-order", "suite-name", "metric-param"])
def test_each_result_field_changes_the_scheme_2_hash(change):
    s = small()
    e0 = s.entries[0]
    h = s.digest(2)
    changed = {
        "horizon": lambda: with_entry(s, overrides={**e0.overrides, "horizon": 21.0}),
        "disturbance": lambda: with_entry(
            s, overrides={**e0.overrides, "disturbance": {"scale": 2.0}}),
        # a field to_dict leaves out at its default (communication, actuator, sensor delay)
        "late-field": lambda: with_entry(
            s, scenario="paper2022", overrides={"horizon": 20.0, "sensor_delay": 0.01}),
        "train-seed": lambda: with_entry(s, train_seeds=e0.train_seeds[:-1]),
        "test-seed": lambda: with_entry(s, test_seeds=e0.test_seeds[:-1] + (299_999,)),
        "core": lambda: with_entry(s, core=not e0.core),
        "sweep": lambda: with_entry(s, sweep=("delay", 0.5)),
        "expert": lambda: with_entry(s, expert="pd-ndo"),
        "entry-name": lambda: with_entry(s, name="renamed"),
        "entry-order": lambda: dataclasses.replace(s, entries=s.entries[::-1]),
        "suite-name": lambda: dataclasses.replace(s, name="v9"),
        "metric-param": lambda: dataclasses.replace(
            s, metric_params={**s.metric_params, "success_tolerance_deg": 2.0}),
    }[change]()
    assert changed.digest(2) != h


def test_a_late_field_at_its_default_is_still_covered():
    """to_dict leaves the post-v1 fields out at their defaults (v1's scheme-1 hash); scheme 2
    puts them in, so a change of their defaults cannot hide."""
    sc0 = S.SuiteEntry("x", "paper2022", {}, (0,), (1,)).build()
    assert not {"communication", "actuator", "sensor_delay"} & set(sc0.to_dict())
    d = S.SuiteEntry("x", "paper2022", {}, (0,), (1,)).content()["scenario"]
    assert d["sensor_delay"] == 0.0 and d["actuator"] == {"time_constant": 0.0}
    assert d["communication"] == sc0.communication.to_dict()


def test_the_task_layout_and_results_version_change_it(monkeypatch):
    s = small()
    h = s.digest(2)
    monkeypatch.setattr(S, "RESULTS_VERSION", S.RESULTS_VERSION + 1)
    assert s.digest(2) != h
    monkeypatch.undo()
    assert s.digest(2) == h
    wider = T.ObsEntry("rate_error", 4, "", "body", "rad/s", "rate")
    for obs in (T.DEFAULT_TASK.observation[::-1],  # another order
                (T.DEFAULT_TASK.observation[0], wider) + T.DEFAULT_TASK.observation[2:],
                T.DEFAULT_TASK.observation[:-1]):
        monkeypatch.setattr(T, "DEFAULT_TASK", T.Task(obs, T.DEFAULT_TASK.reward_terms))
        assert s.digest(2) != h
    bound = dataclasses.replace(T.DEFAULT_TASK.observation[1], bound="unit")
    monkeypatch.setattr(T, "DEFAULT_TASK", T.Task(
        (T.DEFAULT_TASK.observation[0], bound) + T.DEFAULT_TASK.observation[2:],
        T.DEFAULT_TASK.reward_terms))
    assert s.digest(2) != h
    monkeypatch.undo()
    # prose of the task (meanings, units, frames) does not
    reworded = tuple(dataclasses.replace(e, meaning="x", unit="y", frame="z")
                     for e in T.DEFAULT_TASK.observation)
    monkeypatch.setattr(T, "DEFAULT_TASK", T.Task(reworded, T.DEFAULT_TASK.reward_terms))
    assert s.digest(2) == h


# ---------------------------------------------------------------------- committed artefacts


def _load_tool(name: str):
    """A repository script of tools/ (not installed with the package) as a module."""
    spec = importlib.util.spec_from_file_location(f"tools_{name}", ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


restamp = _load_tool("restamp_v2")


def test_every_committed_v2_artefact_carries_the_scheme_2_hash():
    files = restamp.default_files()
    assert len(files) >= 40
    for p in files:
        assert restamp.stamps(json.loads(p.read_text())) and all(
            h == SUITE_V2.hash for h in restamp.stamps(json.loads(p.read_text()))), p
    for page in ("results/v2/index.html", "results/v2/leaderboard.md"):
        text = (ROOT / page).read_text()
        assert SUITE_V2.hash[:16] in text and SUITE_V2.digest(1)[:16] not in text, page
    assert restamp.restamp(files, write=False) == []


def test_results_with_the_old_v2_hash_are_refused(tmp_path):
    src = ROOT / "results" / "v2" / "pd-ndo.json"
    old = src.read_text().replace(SUITE_V2.hash, SUITE_V2.digest(1))
    p = tmp_path / "pd-ndo.json"
    p.write_text(old)
    with pytest.raises(sc.ResultFileError, match="suite hash mismatch") as e:
        sc.load_result(p)
    assert SUITE_V2.digest(1)[:12] in str(e.value) and SUITE_V2.hash[:12] in str(e.value)
    from uav_attitude_env.data.tiers import StaleReferenceError, write_random_reference

    r = tmp_path / "random.json"
    r.write_text((ROOT / "results" / "v2" / "random.json").read_text().replace(
        SUITE_V2.hash, SUITE_V2.digest(1)))
    with pytest.raises(StaleReferenceError, match=SUITE_V2.digest(1)[:12]):
        write_random_reference(r, tmp_path / "out.json")


def test_restamp_moves_only_a_stamp_made_under_the_current_definition(tmp_path):
    old, new = restamp.hashes()
    assert (old, new) == (SUITE_V2.digest(1), SUITE_V2.hash)
    text = (ROOT / "results" / "v2" / "pd-ndo.json").read_text().replace(new, old)
    out = restamp.restamp_text(text, "f", old, new)
    assert out == text.replace(old, new) and json.loads(out)["suite"]["hash"] == new
    assert restamp.restamp_text(out, "f", old, new) is None  # already moved
    # a stamp of another definition (an older v2, v1) is refused, naming the mismatch
    for other in ("0" * 64, V1_HASH):
        with pytest.raises(restamp.RestampError, match="suite hash mismatch"):
            restamp.restamp_text(text.replace(old, other), "f", old, new)
    with pytest.raises(restamp.RestampError, match="no suite hash"):
        restamp.restamp_text("{}", "f", old, new)
    # the tool on a file: --check reports, a run writes, a second run changes nothing
    f = tmp_path / "x.json"
    f.write_text(text)
    assert restamp.main(["--check", str(f)]) == 1 and f.read_text() == text
    assert restamp.main([str(f)]) == 0 and f.read_text() == out
    assert restamp.main(["--check", str(f)]) == 0
    f.write_text(text.replace(old, "0" * 64))
    assert restamp.main([str(f)]) == 2


# ---------------------------------------------------------------------- RESULTS_VERSION guard


def test_a_committed_v2_episode_reproduces_at_this_results_version():
    """If this fails, the code now gives other numbers than the committed v2 results: bump
    ``suites.RESULTS_VERSION`` and regenerate results/v2 (results/v2/regenerate.sh), or
    undo the change. One episode of the entry that runs every stage (links with delay and
    bursty loss, pinned leader, motor lag, sensor delay and noise) under the expert."""
    from uav_attitude_env.evaluation.runner import METRIC_RECORD
    from uav_attitude_env.metrics import episode_metrics
    from uav_attitude_env.registry import make_policy
    from uav_attitude_env.rollout import rollout_batched

    committed = json.loads((ROOT / "results" / "v2" / "fntsmc-do.json").read_text())
    assert committed["suite"]["hash"] == SUITE_V2.hash
    e = committed["entries"]["realistic"]
    seed = e["seeds"][0]
    tr = rollout_batched(SUITE_V2.entry("realistic").build(), make_policy("fntsmc-do"),
                         [seed], record=METRIC_RECORD)[0]
    got = episode_metrics(tr, dict(SUITE_V2.metric_params))
    for m, vals in e["per_seed"].items():
        assert got[m] == vals[0] or (np.isnan(got[m]) and vals[0] is None), (
            f"{m}: {got[m]!r} != committed {vals[0]!r}; bump RESULTS_VERSION")
