"""D4RL-style tiers: each tier's policy scores what its card says, the normalised score
uses the suite's references, the card's size and checksum are those of the files, and
the expert tier gives behaviour cloning exactly the expert's observations and actions."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from uav_attitude_env.data import tiers as tiers_mod
from uav_attitude_env.data.generate import generate_tier
from uav_attitude_env.data.tiers import (
    MEDIUM_EPSILON,
    TIER_SCORE_RANGES,
    TIER_SETTINGS,
    TIERS,
    EpsilonExpert,
    StaleReferenceError,
    normalized_score,
    reference_returns,
    references,
    tier_entries,
    write_random_reference,
)
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import run_episode
from uav_attitude_env.scenario import make_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_references_are_the_suites_result_files():
    rnd = json.loads((ROOT / "results/v1/random.json").read_text())
    ref = json.loads((ROOT / "uav_attitude_env/evaluation/references/v1/fntsmc.json").read_text())
    for entry in ("paper2022", "inertia-30", "saturation-15"):
        r0, r1 = reference_returns(entry)
        assert r0 == rnd["entries"][entry]["metrics"]["episode_return"]["mean"]
        assert r1 == ref["entries"][entry]["metrics"]["episode_return"]["mean"]
        assert normalized_score(r0, entry) == 0.0 and normalized_score(r1, entry) == 100.0
        assert np.isclose(normalized_score((r0 + r1) / 2, entry), 50.0)
    with pytest.raises(ValueError, match="not a core entry"):
        reference_returns("ladder-1")


def test_stale_references_are_refused(tmp_path, monkeypatch):
    """A reference file made on another definition of the suite (its hash) is refused,
    naming the file; a random reference rewritten from a result file of the current
    hash is accepted and equals that result."""
    rnd = json.loads((ROOT / "results/v1/random.json").read_text())
    out = write_random_reference(ROOT / "results/v1/random.json", tmp_path / "random-v1.json")
    monkeypatch.setattr(tiers_mod, "_REFS", tmp_path)
    assert reference_returns("inertia-30")[0] == \
        rnd["entries"]["inertia-30"]["metrics"]["episode_return"]["mean"]
    stale = json.loads(out.read_text())
    stale["suite_hash"] = "0" * 64
    out.write_text(json.dumps(stale))
    with pytest.raises(StaleReferenceError, match="random-v1.json: made for suite v1 "
                                                  "000000000000….*stale"):
        references("paper2022")
    rnd["suite"]["hash"] = "1" * 64
    (tmp_path / "old.json").write_text(json.dumps(rnd))
    with pytest.raises(StaleReferenceError, match="old.json"):
        write_random_reference(tmp_path / "old.json", tmp_path / "x.json")
    with pytest.raises(ValueError, match="'files' or 'recompute'"):
        references("paper2022", source="guess")


def test_v2_tier_entries_leave_out_the_held_out_graphs():
    assert tier_entries("v2") == ["pinned", "comm-delay", "comm-loss", "switching", "motor-lag",
                                  "sensor-delay", "realistic", "realistic-quadrotor"]
    assert "graph-cycle-n6" not in tier_entries("v2")
    with pytest.raises(ValueError, match="tiers exist for these core entries of suite v2"):
        generate_tier("expert", "graph-cycle-n6", 1, "/nonexistent", suite="v2")


@pytest.fixture(scope="module")
def tiers(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiers")
    out = {}
    for t in TIERS:  # 4 full 20 s episodes of suite v1's paper2022 entry per tier
        generate_tier(t, "paper2022", 4, root / t, batch=4, progress=False)
        out[t] = root / t
    return out


def test_each_tier_scores_what_its_card_says(tiers):
    scores = {}
    for t, d in tiers.items():
        card = json.loads((d / "card.json").read_text())
        assert card["what"]["tier"] == t and card["what"]["entry"] == "paper2022"
        assert card["what"]["joint_transitions"] == 4 * 2000
        sc = card["normalized_score"]
        lo, hi = TIER_SCORE_RANGES[t]
        assert lo <= sc["mean"] <= hi, (t, sc)
        scores[t] = sc["mean"]
        cfg = card["how"]["policy"]["config"]
        if t in ("random", "expert"):
            assert card["how"]["policy"]["policy_id"] == {"random": "random",
                                                          "expert": "fntsmc"}[t]
        else:
            assert cfg["policy"] == "epsilon-expert" and cfg["tier"] == t
            assert MEDIUM_EPSILON in (cfg["epsilon"], cfg["low"])
        # size and checksum are those of the files, recomputed here
        files = [d / "meta.json", *sorted(d.glob("ep*.h5"))]
        lines = "".join(f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}\n"
                        for p in files)
        assert card["checksum"]["sha256"] == hashlib.sha256(lines.encode()).hexdigest()
        assert card["size"]["bytes"] == sum(p.stat().st_size for p in files)
        assert card["size"]["bytes_per_joint_transition"] <= 250
        md = (d / "card.md").read_text()
        assert card["checksum"]["sha256"] in md and f"tier: {t}" in md
    assert scores["random"] < scores["medium-replay"] < scores["medium"] \
        < scores["medium-expert"] < scores["expert"]


def test_epsilon_expert_is_the_expert_at_zero():
    sc = make_scenario("paper2022", horizon=2.0)
    a = run_episode(sc, EpsilonExpert("fntsmc", 0.0), seed=3, record=("observations",))
    b = run_episode(sc, make_policy("fntsmc"), seed=3, record=("observations",))
    assert np.array_equal(a.observations, b.observations)


@pytest.mark.parametrize("scenario,expert,eps,seed", [("paper2022", "fntsmc", 0.4, 3),
                                                      ("pinned", "fntsmc-do", 0.5, 4)])
def test_epsilon_expert_replaces_the_stated_fraction(scenario, expert, eps, seed):
    """Replay a degraded episode's observations beside a plain expert kept in sync with
    the applied torque: the follower-steps whose torque differs from the expert's own
    command are a fraction ε of all (binomial, 4 σ), and on suite v2 (messages in the
    action) the message columns are the plain expert's at every step."""
    sc = make_scenario(scenario, horizon=1.0)
    obs = run_episode(sc, EpsilonExpert(expert, eps), seed=seed,
                      record=("observations",)).observations
    nom = sc.nominal()
    lim = np.asarray(nom.torque_limit)
    pol, ref = EpsilonExpert(expert, eps), make_policy(expert)
    pol.reset_batch([nom], [seed])
    ref.reset_batch([nom], [seed])
    diff = total = 0
    for k in range(obs.shape[0] - 1):
        u = pol.act_batch(obs[k][None])
        u_ref = ref.act_batch(obs[k][None])
        assert u.shape[-1] == 3 + sc.communication.message_dim
        assert np.array_equal(u[..., 3:], u_ref[..., 3:]), k
        ref.correct_applied_torque(np.clip(u[..., :3], -lim, lim)
                                   - np.clip(u_ref[..., :3], -lim, lim))
        diff += int(np.sum(np.any(u[0, :, :3] != u_ref[0, :, :3], axis=1)))
        total += u.shape[1]
    assert abs(diff - eps * total) < 4 * np.sqrt(total * eps * (1 - eps)), (diff, total)
    assert (sc.communication.message_dim > 0) == (scenario == "pinned")  # v2: messages


def test_expert_tier_gives_bc_the_experts_data(tmp_path):
    pytest.importorskip("torch")
    from uav_attitude_env.agents.methods.bc import dataset_arrays

    generate_tier("expert", "paper2022", 2, tmp_path / "e", seed_start=5,
                  overrides={"horizon": 1.0}, progress=False)
    X, Y = dataset_arrays(tmp_path / "e")
    xs, ys = [], []
    for seed in (5, 6):
        tr = run_episode("paper2022", make_policy("fntsmc"), seed=seed, horizon=1.0)
        T = tr.num_steps
        xs.append(tr.observations[:T].reshape(T, -1))
        ys.append(np.clip(tr.actions, -1.0, 1.0).reshape(T, -1))
    assert X.dtype == Y.dtype == np.float32
    assert np.array_equal(X, np.concatenate(xs)) and np.array_equal(Y, np.concatenate(ys))


def test_tier_arguments_are_refused_in_one_line(tmp_path, capsys):
    from uav_attitude_env.cli import main

    out = str(tmp_path / "d")
    for argv, needle in (
        (["--tier", "mediocre"], "--tier: unknown tier 'mediocre'"),
        (["--tier", "medium", "--policy", "pd"], "give --tier or --policy"),
        (["--tier", "medium", "--entry", "ladder-1"], "not a tier entry of any suite"),
        (["--tier", "medium", "--entry", "pinned", "--suite", "v1"],
         "not a core entry of suite v1 with tiers"),
        (["--suite", "v2"], "it needs --tier"),
        (["--references", "recompute"], "it needs --tier"),
        (["--tier", "medium", "--scenario", "paper2022"], "drop --scenario"),
        (["--tier", "medium", "--entry", "inertia-30", "--minari"], "nested overrides"),
    ):
        with pytest.raises(SystemExit) as e:
            main(["generate-data", "--episodes", "2", "--out", out, *argv])
        err = capsys.readouterr().err.strip().splitlines()
        assert e.value.code == 2 and len(err) == 1 and needle in err[0], (argv, err)
    assert not (tmp_path / "d").exists()


def test_no_score_when_the_entry_conditions_are_changed(tmp_path):
    generate_tier("expert", "paper2022", 1, tmp_path / "e", overrides={"horizon": 1.0},
                  progress=False)
    card = json.loads((tmp_path / "e" / "card.json").read_text())
    assert card["normalized_score"] is None and card["what"]["entry"] is None
    assert card["what"]["requested_entry"] == "paper2022"
    assert "no normalised score" in (tmp_path / "e" / "card.md").read_text()


V2_ENTRY = "pinned"  # the entry the v2 medium ε was tuned on


@pytest.fixture(scope="module")
def v2_tiers(tmp_path_factory):
    """The five tiers on suite v2's pinned entry, 2 full episodes each; the references
    from the packaged files, or recomputed once on the entry's test seeds where a file
    is of another v2 hash (the card records the source)."""
    root = tmp_path_factory.mktemp("v2tiers")
    try:
        refs = references(V2_ENTRY, "v2")
    except StaleReferenceError:
        refs = references(V2_ENTRY, "v2", "recompute")
    for t in TIERS:
        generate_tier(t, V2_ENTRY, 2, root / t, suite="v2", references=refs, batch=2,
                      progress=False)
    return root, refs


def test_v2_tiers_score_what_their_cards_say(v2_tiers):
    from uav_attitude_env.suites import get_suite

    root, refs = v2_tiers
    s = get_suite("v2")
    assert refs["suite_hash"] == s.hash and refs["expert_policy"] == "fntsmc-do"
    assert refs["random"] < refs["expert"]
    scores = {}
    for t in TIERS:
        card = json.loads((root / t / "card.json").read_text())
        w, sc = card["what"], card["normalized_score"]
        assert (w["suite"], w["entry"], w["tier"]) == ("v2", V2_ENTRY, t)
        assert w["action_width"] == 3 + s.entry(V2_ENTRY).build().communication.message_dim
        assert sc["suite"] == "v2" and sc["references"] == refs
        # the score is D4RL's formula on the card's own returns and references
        r = card["episode_return"]["mean"]
        assert np.isclose(sc["mean"], 100 * (r - refs["random"]) / (refs["expert"] - refs["random"]))
        lo, hi = TIER_SETTINGS["v2"].score_ranges[t]
        assert lo <= sc["mean"] <= hi, (t, sc["mean"])
        scores[t] = sc["mean"]
        pol = card["how"]["policy"]
        if t in ("random", "expert"):
            assert pol["policy_id"] == {"random": "random", "expert": "fntsmc-do"}[t]
        else:
            assert pol["config"]["expert"]["policy"] == "fntsmc-do"
            assert TIER_SETTINGS["v2"].medium_epsilon in (pol["config"]["epsilon"],
                                                          pol["config"]["low"])
        md = (root / t / "card.md").read_text()
        assert f"suite v2 entry `{V2_ENTRY}`" in md
        assert ("recomputed" if refs["source"] == "recompute" else "fntsmc-do.json") in md
    assert scores["random"] < scores["medium"] < scores["medium-expert"] < scores["expert"]


@pytest.mark.slow
@pytest.mark.parametrize("entry,suite", [("saturation-15", "v1"), ("pinned", "v2")])
def test_recomputed_references_equal_the_files(entry, suite):
    """The packaged references are what the evaluation runner gives on the test seeds
    (or are refused as stale)."""
    b = references(entry, suite, source="recompute")
    try:
        a = references(entry, suite)
    except StaleReferenceError:  # a file of another hash: the random one must be fresh
        a = json.loads((ROOT / f"uav_attitude_env/data/references/random-{suite}.json"
                        ).read_text())
        assert a["suite_hash"] == b["suite_hash"]
        assert a["episode_return"][entry] == b["random"]
        return
    assert a["random"] == b["random"] and a["expert"] == b["expert"]


@pytest.mark.slow
def test_bc_on_the_expert_tier_beats_zero_and_medium(tmp_path):
    """Offline BC (no DAgger) as in docs/datasets.md (20 expert-tier episodes of paper2022,
    6,000 gradient steps; 4 episodes and 2,000 steps are not enough: BC then scores below
    the zero policy): on 4 other training seeds its normalised score beats the zero
    policy's and the medium tier policy's by at least 25 points."""
    pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    from uav_attitude_env.agents import load_policy

    from uav_attitude_env.cli import main
    from uav_attitude_env.data.tiers import episode_return, tier_policy
    from uav_attitude_env.rollout import rollout_batched

    generate_tier("expert", "paper2022", 20, tmp_path / "expert", batch=20, progress=False)
    assert main(["train", "--method", "bc", "--algo", "ppo", "--scenario", "paper2022",
                 "--horizon", "20", "--timesteps", "6000", "--net-arch", "256,256",
                 "--bc-episodes", "20", "--checkpoint-freq", "6000", "--dataset",
                 str(tmp_path / "expert"), "--out", str(tmp_path / "bc"),
                 "--no-progress"]) == 0
    sc = make_scenario("paper2022", horizon=20.0)
    seeds = [50, 51, 52, 53]  # training seeds the dataset (0–19) does not hold

    def score(policy):
        trajs = rollout_batched(sc, policy, seeds, record=("rewards",))
        return float(normalized_score(np.mean([episode_return(t.rewards) for t in trajs]),
                                      "paper2022"))

    bc = score(load_policy(tmp_path / "bc"))
    zero, medium = score(make_policy("zero")), score(tier_policy("medium"))
    assert bc > max(zero, medium) + 25, (bc, zero, medium)
