"""Scoring: the ranking rules on synthetic result files, and results that were not produced
under the suite (tampered files) set apart with a one-line reason."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest

from uav_attitude_env.evaluation import scoring as sc
from uav_attitude_env.evaluation.runner import RESULT_FORMAT
from uav_attitude_env.suites import SUITE_V1

ROOT = Path(__file__).resolve().parents[1]
ENTRIES = ("a", "b", "c")  # three core entries of a synthetic suite
SEEDS = [10, 11, 12, 13]


def synthetic(pid: str, per_entry: dict[str, dict[str, list[float]]]) -> dict:
    """A well-formed result of the unregistered suite 'synthetic': per entry, per-seed
    values of some metrics; means and CIs agree with them."""
    entries = {}
    for en, ms in per_entry.items():
        per = {k: [float(x) for x in v] for k, v in ms.items()}
        entries[en] = {
            "scenario": "paper2022", "overrides": {}, "core": True, "sweep": None,
            "seeds": list(SEEDS), "per_seed": per, "steps": [100] * len(SEEDS),
            "horizon_steps": 100,
            "metrics": {k: {"mean": math.fsum(v) / len(v), "ci95": [min(v), max(v)],
                            "n": len(v)} for k, v in per.items()},
        }
    return {"format": RESULT_FORMAT, "policy": {"policy_id": pid},
            "suite": {"name": "synthetic", "hash": "0" * 64, "split": "test"},
            "max_steps": None, "entries": entries}


def policy(pid, success, state, effort, itae=None, energy=None):
    """Each argument: one value per entry (the same for every seed) or per-seed lists."""
    def seeds(v):
        return list(v) if isinstance(v, (list, tuple)) else [v] * len(SEEDS)

    out = {}
    for i, en in enumerate(ENTRIES):
        out[en] = {"success": seeds(success[i]), "state_cost": seeds(state[i]),
                   "effort_cost": seeds(effort[i]),
                   "itae": seeds(itae[i] if itae else 10.0 * state[i]),
                   "control_energy": seeds(energy[i] if energy else 1e4 * effort[i])}
    return synthetic(pid, out)


def board(*results):
    rs = [dict(r, _path=f"{r['policy']['policy_id']}.json") for r in results]
    return [r["policy"]["policy_id"] for r in sc.ranked(rs)], sc.cost_scores(rs), rs


# expert's measured cost on v1 paper2022 (J_θ ≈ 1.01 rad²·s, J_u ≈ 0.042 s)
EXPERT = policy("fntsmc", [1, 1, 1], [1.01] * 3, [0.042] * 3)
ZERO = policy("zero", [0, 0, 0], [40.0] * 3, [0.0] * 3)


def test_normalisation_zero_is_0_expert_is_1():
    _, cs, _ = board(EXPERT, ZERO)
    assert cs["zero"]["score"] == 0.0 and cs["fntsmc"]["score"] == 1.0
    j = sc.cost(EXPERT, "a")
    assert j == pytest.approx(1.01 + sc.RHO * 0.042)


def test_the_classical_ladder_in_order():
    pols = [
        policy("random", [0, 0, 0], [41.0] * 3, [0.9] * 3),
        policy("pd", [0, 0, 0], [6.0, 7.0, 5.0], [0.03] * 3),
        ZERO,
        policy("pd-ndo", [1, 0, 1], [1.6, 3.0, 1.7], [0.05] * 3),
        policy("rfc-b", [1, 0, 1], [1.2, 2.0, 1.3], [0.05] * 3),
        EXPERT,
    ]
    order, _, _ = board(*pols)
    assert order == ["fntsmc", "rfc-b", "pd-ndo", "pd", "zero", "random"]


def test_failing_on_more_entries_never_outranks():
    # "precise" has the best cost of all but solves one entry; "robust" solves two, badly
    precise = policy("precise", [1, 0, 0], [0.5, 0.5, 0.5], [0.01] * 3)
    robust = policy("robust", [1, 1, 0.25], [9.0, 9.0, 9.0], [0.5] * 3)
    order, cs, _ = board(precise, robust, EXPERT, ZERO)
    assert cs["precise"]["score"] > cs["robust"]["score"]
    assert order.index("robust") < order.index("precise")


def test_zero_success_ranks_below_any_success():
    # one seed of four succeeds on one entry (25 %: not "solved") vs a 0 % policy with a
    # better cost
    some = policy("some", [[1, 0, 0, 0], 0, 0], [20.0] * 3, [0.2] * 3)
    never = policy("never", [0, 0, 0], [2.0] * 3, [0.05] * 3)
    order, cs, rs = board(some, never, EXPERT, ZERO)
    assert cs["never"]["score"] > cs["some"]["score"]
    assert sc.solved_entries(rs[0], rs) == sc.solved_entries(rs[1], rs) == 0
    assert order.index("some") < order.index("never")


def test_bang_bang_at_30x_effort_does_not_outrank_the_expert():
    """Better ITAE and a faster transient (J_θ 0.7× the expert's), 30× the effort."""
    bb = policy("bang-bang", [1, 1, 1], [0.7 * 1.01] * 3, [30 * 0.042] * 3,
                itae=[0.8 * 10.1] * 3)
    order, cs, rs = board(bb, EXPERT, ZERO)
    itae = sc.normalised_scores(rs)
    assert itae["bang-bang"]["score"] > itae["fntsmc"]["score"]  # ITAE alone misranks
    assert order.index("fntsmc") < order.index("bang-bang")
    assert cs["bang-bang"]["score"] < 1.0


def test_v1_classical_results_rank_by_the_rules():
    """The classical policies re-evaluated on v1 with the cost fields
    (results/v1/rescored; the committed results/v1 files lack ``state_cost``): the
    expert first, the three 6/8 controllers next, then pd, zero and random. Inside the 6/8
    tier the cost ranks pd-ndo above rfc-a and rfc-b (docs/evaluation.md: on the
    quadrotor entry, which all three fail, the paper-scale RFCs leave 6× pd-ndo's ∫θ²,
    and rfc-b chatters at the 15 N·m limit), so issue 17's "rfc ≥ pd-ndo" does not hold
    on v1."""
    files = sorted((ROOT / "results" / "v1" / "rescored").glob("*.json"))
    ok, apart = sc.screen(sc.load_results(files))
    assert apart == []
    ok = sc.with_references(ok)
    order = [r["policy"]["policy_id"] for r in sc.ranked(ok) if r["policy"]["policy_id"]
             in ("fntsmc", "rfc-a", "rfc-b", "pd-ndo", "pd", "zero", "random")]
    assert order[0] == "fntsmc" and set(order[1:4]) == {"rfc-a", "rfc-b", "pd-ndo"}
    assert order[4:] == ["pd", "zero", "random"]
    cs = sc.cost_scores(ok)
    assert all(cs[p]["score"] is not None for p in order)


# ---------------------------------------------------------------------- verification
def _v1(name="pd"):
    path = ROOT / "results" / "v1" / f"{name}.json"
    r = json.loads(path.read_text())
    r["_path"] = str(path)
    return r


def test_committed_v1_files_are_accepted():
    files = sorted((ROOT / "results" / "v1").glob("*.json"))
    files += sorted((ROOT / "results" / "v1" / "agents").glob("*.json"))
    files += sorted((sc.REFERENCES_DIR / "v1").glob("*.json"))
    ok, apart = sc.screen(sc.load_results(files))
    assert apart == [] and len(ok) == len(files)


def _tamper(kind: str) -> dict:
    r = _v1()
    e = r["entries"]["paper2022"]
    if kind == "max_steps":
        r["max_steps"] = 20
    elif kind == "short_episodes":
        e["steps"] = [20] * len(e["seeds"])
    elif kind == "other_seeds":
        e["seeds"] = [s + 1 for s in e["seeds"]]
    elif kind == "fewer_seeds":
        e["seeds"] = e["seeds"][:5]
    elif kind == "episode_length":
        e["horizon_steps"] = 20
    elif kind == "edited_mean":
        e["metrics"]["itae"]["mean"] *= 0.5
    elif kind == "edited_n":
        e["metrics"]["itae"]["n"] = 3
    elif kind == "impossible_ci":
        e["metrics"]["itae"]["ci95"] = [0.0, 1.0]
    elif kind == "out_of_range":
        e["per_seed"]["success"] = [1.5] * len(e["seeds"])
        e["metrics"]["success"].update(mean=1.5, ci95=[1.5, 1.5])
    elif kind == "negative_energy":
        e["per_seed"]["control_energy"] = [-1.0] * len(e["seeds"])
        e["metrics"]["control_energy"].update(mean=-1.0, ci95=[-1.0, -1.0])
    elif kind == "split":
        r["suite"]["split"] = "train"
    elif kind == "unknown_entry":
        r["entries"]["extra"] = copy.deepcopy(e)
    return r


TAMPERED = {
    "max_steps": "truncated episodes: evaluated with max_steps=20",
    "short_episodes": "seed 100000: the episode ran 20 of 2000 steps without diverging",
    "other_seeds": "seeds differ from the suite's 'test' seeds",
    "fewer_seeds": "seeds differ from the suite's 'test' seeds (5 seeds",
    "episode_length": "episode length 20 steps differs from the suite's 2000",
    "edited_mean": "metric 'itae': mean",
    "edited_n": "metric 'itae': 20 per-seed values for 20 seeds",
    "impossible_ci": "95 % CI [0, 1] is impossible",
    "out_of_range": "metric 'success': value 1.5 is out of range",
    "negative_energy": "metric 'control_energy': value -1 is out of range",
    "split": "split 'train' differs from the board's split 'test'",
    "unknown_entry": "entry 'extra' is not in suite 'v1'",
}


@pytest.mark.parametrize("kind", sorted(TAMPERED))
def test_each_tampered_kind_is_set_apart_with_a_one_line_reason(kind):
    r = _tamper(kind)
    why = sc.verify_result(r, "test")
    assert why is not None and "\n" not in why
    assert TAMPERED[kind] in why, why
    ok, apart = sc.screen([_v1("rfc-a"), r], split="test")
    assert [x["policy"]["policy_id"] for x in ok] == ["rfc-a"] and apart[0][1] == why


def test_a_result_reusing_a_reference_id_is_set_apart(tmp_path):
    fake = _v1("pd")
    fake["policy"]["policy_id"] = "fntsmc"
    p = tmp_path / "fntsmc.json"
    p.write_text(json.dumps(fake))
    apart: list = []
    res = sc.with_references(sc.load_results([ROOT / "results" / "v1" / "rfc-a.json", p]),
                             apart=apart)
    (r, why), = apart
    assert r["_path"] == str(p) and "policy id 'fntsmc' is a reference's id" in why
    fnt = [x for x in res if x["policy"]["policy_id"] == "fntsmc"]
    assert len(fnt) == 1 and fnt[0].get("_reference")  # the packaged one
    # the packaged reference itself, passed again, is kept
    real = sc.REFERENCES_DIR / "v1" / "fntsmc.json"
    apart = []
    res = sc.with_references(sc.load_results([real]), apart=apart)
    assert apart == [] and sum(x["policy"]["policy_id"] == "fntsmc" for x in res) == 1


def test_the_v1_hash_is_pinned():
    assert SUITE_V1.hash == V1_HASH, "suite v1 must not change (results/v1 would be void)"


#: the hash every committed v1 result carries (results/v1, the packaged references)
V1_HASH = "47786306024deae0d80dc620e9590ecae85960894b09cffb5f9c9f865b24a215"


def test_rescored_v1_files_reproduce_the_committed_ones():
    """results/v1/rescored re-ran the committed results/v1 policies with this code: same
    seeds, the same successes, ITAE and energy per seed within 1 % (in fact ≤ 1e-3), and
    the packaged references/v1/rescored are copies of the rescored references."""
    for f in sorted((ROOT / "results" / "v1").glob("*.json")):
        new = json.loads((ROOT / "results" / "v1" / "rescored" / f.name).read_text())
        assert sc._same_values(new, json.loads(f.read_text())), f.name
    for f in sorted((sc.REFERENCES_DIR / "v1").glob("*.json")):
        new = sc.REFERENCES_DIR / "v1" / "rescored" / f.name
        assert sc._same_values(json.loads(new.read_text()), json.loads(f.read_text()))
        assert new.read_bytes() == (ROOT / "results" / "v1" / "rescored" / f.name).read_bytes()


def test_cli_sets_tampered_files_apart_with_one_line_each(tmp_path, capsys):
    from uav_attitude_env.cli import main

    bad = tmp_path / "truncated.json"
    bad.write_text(json.dumps(_tamper("max_steps")))
    good = ROOT / "results" / "v1" / "rfc-a.json"
    assert main(["leaderboard", str(good), str(bad), "--out", str(tmp_path / "b"),
                 "--no-plots"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert err == [f"uav-attitude leaderboard: set apart {bad}: truncated episodes: evaluated "
                   "with max_steps=20 (the suite runs every episode to its horizon)"]
    page = (tmp_path / "b" / "index.html").read_text()
    assert "Set apart (1)" in page and "truncated.json" in page
    # nothing rankable: one line, exit 2, no board written
    with pytest.raises(SystemExit) as e:
        main(["leaderboard", str(bad), "--out", str(tmp_path / "c"), "--no-plots"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no result file can be ranked" in err
    assert not (tmp_path / "c" / "index.html").exists()


def test_expert_gain_sweep_is_a_front_and_is_cached(tmp_path):
    """The sweep on a small suite: one file per multiplier with its time scale recorded, a
    faster loop (larger multiplier) spends more energy for less ITAE, the files are
    ordinary verified results, and a second call reuses them."""
    from uav_attitude_env.evaluation import leaderboard as lb
    from uav_attitude_env.evaluation.gain_sweep import expert_gain_sweep
    from uav_attitude_env.suites import Suite, SuiteEntry

    small = Suite("sweep-test", (SuiteEntry("paper", "paper2022", {"horizon": 4.0}, (0,),
                                            (700, 701)),))
    files = expert_gain_sweep(small, tmp_path, (0.5, 2.0), progress=False)
    assert [f.name for f in files] == ["fntsmc-gain-x0.5.json", "fntsmc-gain-x2.json"]
    res = sc.load_results(files)
    ok, apart = sc.screen(res)
    assert apart == []
    assert [r["policy"]["gain_sweep"]["time_scale"] for r in res] == [0.5, 2.0]
    (slow, fast) = res
    e = {k: [sc.entry_mean(r, "paper", k) for r in res] for k in ("control_energy", "itae")}
    assert e["control_energy"][1] > e["control_energy"][0] and e["itae"][1] < e["itae"][0]
    pts, lines = lb.pareto_points([slow], res, "paper", "itae")
    assert [m for m, _, _ in lines["fntsmc"]] == [0.5, 2.0]  # sorted by energy
    mtimes = [f.stat().st_mtime_ns for f in files]
    again = expert_gain_sweep(small, tmp_path, (0.5, 2.0), progress=False)
    assert [f.stat().st_mtime_ns for f in again] == mtimes
    with pytest.raises(ValueError, match="multipliers"):
        expert_gain_sweep(small, tmp_path, (0.0,), progress=False)
