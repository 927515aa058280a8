"""D4RL-style tiers: each tier's policy scores what its card says, the normalised score
uses the suite's references, the card's size and checksum are those of the files, and
the expert tier gives behaviour cloning exactly the expert's observations and actions."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from uav_attitude_env.data.generate import generate_tier
from uav_attitude_env.data.tiers import (
    MEDIUM_EPSILON,
    TIER_SCORE_RANGES,
    TIERS,
    EpsilonExpert,
    normalized_score,
    reference_returns,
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


def test_epsilon_expert_replaces_the_stated_fraction():
    sc = make_scenario("paper2022", horizon=2.0)
    # ε = 0 is the expert, bit for bit
    a = run_episode(sc, EpsilonExpert("fntsmc", 0.0), seed=3, record=("observations",))
    b = run_episode(sc, make_policy("fntsmc"), seed=3, record=("observations",))
    assert np.array_equal(a.observations, b.observations)
    # replay a degraded episode's observations beside a plain expert kept in sync with the
    # applied torque: the follower-steps whose torque differs from the expert's own
    # command are a fraction ε of all (binomial, 4 σ)
    eps = 0.4
    obs = run_episode(sc, EpsilonExpert("fntsmc", eps), seed=3,
                      record=("observations",)).observations
    nom = sc.nominal()
    lim = np.asarray(nom.torque_limit)
    pol, ref = EpsilonExpert("fntsmc", eps), make_policy("fntsmc")
    pol.reset_batch([nom], [3])
    ref.reset_batch([nom], [3])
    diff = total = 0
    for k in range(obs.shape[0] - 1):
        u = pol.act_batch(obs[k][None])
        u_ref = ref.act_batch(obs[k][None])
        ref.correct_applied_torque(np.clip(u, -lim, lim) - np.clip(u_ref, -lim, lim))
        diff += int(np.sum(np.any(u[0] != u_ref[0], axis=1)))
        total += u.shape[1]
    assert abs(diff - eps * total) < 4 * np.sqrt(total * eps * (1 - eps)), (diff, total)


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
        (["--tier", "medium", "--entry", "ladder-1"], "not a core entry of suite v1"),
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
