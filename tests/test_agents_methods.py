"""Method and layout: the closed choices and their allowed pairs (agents/constants.py), their
validation in TrainConfig, the deprecated ``mode`` (one mapping, ``split_mode``), and the
saved-agent format 2 with the migration of format-1 files — the committed
``results/pretrained/`` agents are read as they are and act as they did."""

from __future__ import annotations

import copy
import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

from uav_attitude_env.agents.config import TrainConfig, config_from_record, recipe  # noqa: E402
from uav_attitude_env.agents.constants import (  # noqa: E402
    LAYOUTS,
    LEGACY_MODES,
    METHOD_LAYOUTS,
    METHODS,
    split_mode,
    upgrade_settings,
)
from uav_attitude_env.agents.saved.format import (  # noqa: E402
    AGENT_FORMAT,
    AGENT_FORMAT_V1,
    AgentFileError,
    read_agent,
    upgrade_agent_v1,
)
from uav_attitude_env.agents.saved.loading import load_policy  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from test_hostile_agents import good_tensors, write_agent  # noqa: E402

from uav_attitude_env.task import OBS_DIM  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "results" / "pretrained"
#: what each old word meant, as docs/agents.md described it before the split (format 1):
#: centralized/shared were RL actors in that layout, gains and bc centralised, residual
#: either layout (its own field)
MEANING = {"centralized": ("actor", "centralized"), "shared": ("actor", "shared"),
           "gains": ("gains", "centralized"), "bc": ("bc", "centralized")}


def test_the_choices_and_their_pairs():
    assert set(METHOD_LAYOUTS) == set(METHODS) and set(LEGACY_MODES) >= set(MEANING)
    for method, layouts in METHOD_LAYOUTS.items():
        assert layouts and set(layouts) <= set(LAYOUTS)
        for layout in LAYOUTS:  # TrainConfig accepts exactly the allowed pairs
            if layout in layouts:
                cfg = TrainConfig(method=method, layout=layout)
                assert (cfg.method, cfg.layout) == (method, layout)
            else:
                with pytest.raises(ValueError, match=rf"^layout: method '{method}' allows"):
                    TrainConfig(method=method, layout=layout)
    with pytest.raises(ValueError, match=r"^method: .*'ppo'.*valid methods are \['actor'"):
        TrainConfig(method="ppo")
    with pytest.raises(ValueError, match=r"^layout: .*valid layouts are \['centralized', "):
        TrainConfig(layout=3)


@pytest.mark.parametrize("mode", sorted(LEGACY_MODES))
def test_split_mode_keeps_what_every_old_mode_did(mode):
    """Each old mode gives the (method, layout) it meant, and the config built from it has
    the defaults it had: policy ids as in results/ (``ppo-shared``, ``bc`` …), the
    residual's default layout (shared) and exploration (log std −1.5)."""
    method, layout = split_mode(mode)
    if mode in MEANING:
        assert (method, layout) == MEANING[mode]
    else:
        assert (mode, method, layout) == ("residual", "residual", "shared")
    cfg = TrainConfig(method=method, layout=layout)
    assert cfg.policy_id == ("bc" if mode == "bc" else f"ppo-{mode}")
    assert cfg.log_std_init == (-1.5 if mode == "residual" else None)
    with pytest.warns(DeprecationWarning, match=f"mode='{mode}' is deprecated"):
        old = TrainConfig.from_dict({"mode": mode})
    assert old == cfg


def test_split_mode_refuses_what_the_old_format_refused():
    assert split_mode("residual", "centralized") == ("residual", "centralized")
    with pytest.raises(ValueError, match="mode 'shared' means layout 'shared'"):
        split_mode("shared", "centralized")
    with pytest.raises(ValueError, match="mode 'gains' means layout 'centralized'"):
        split_mode("gains", "shared")
    with pytest.raises(ValueError, match=r"^mode: 'actor' not in \['centralized'"):
        split_mode("actor")
    with pytest.raises(ValueError, match="cannot be given together with method"):
        upgrade_settings({"mode": "shared", "method": "actor"})
    with pytest.raises(ValueError, match="recipe 'ppo-shared-paper2022': mode: 'x' not in"):
        recipe("ppo-shared-paper2022", mode="x")


def test_a_deprecated_mode_overrides_a_recipe_and_records_the_new_names(tmp_path):
    with pytest.warns(DeprecationWarning):
        cfg = recipe("ppo-shared-paper2022", mode="centralized", out=str(tmp_path))
    assert (cfg.method, cfg.layout) == ("actor", "centralized")
    assert "mode" not in cfg.to_dict() and cfg.to_dict()["method"] == "actor"


def test_a_config_json_from_before_the_split_is_read_without_warning():
    """The train_config a format-1 agent recorded (a ``mode`` key, run metadata beside it)
    is today's config with ``mode`` replaced by method and layout."""
    meta = json.loads((PRETRAINED / "ppo-residual-paper2022" / "agent.json").read_text())
    old = {**meta["train_config"], "status": "done", "num_timesteps": 5}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cfg = config_from_record(old)
    assert (cfg.method, cfg.layout) == ("residual", "shared")
    new = cfg.to_dict()
    for k, v in meta["train_config"].items():
        if k not in ("mode", "out"):
            assert new[k] == v, k


# ----------------------------------------------------------------------------- format
def _v1(**kw):
    return {"format": AGENT_FORMAT_V1, "mode": "shared", "layout": "shared", "policy_id": "x",
            "frame_stack": 1, "actor": {"sizes": [OBS_DIM, 8, 3], "activation": "tanh",
                                        "output": "clip"}, "obs_norm": None, **kw}


def test_upgrade_agent_v1_changes_only_the_names():
    meta = _v1(train_config={"algo": "ppo", "mode": "shared", "layout": "shared"})
    before = copy.deepcopy(meta)
    up = upgrade_agent_v1(meta)
    assert meta == before  # not modified
    assert up["format"] == AGENT_FORMAT and up["upgraded_from"] == AGENT_FORMAT_V1
    assert (up["method"], up["layout"]) == ("actor", "shared") and "mode" not in up
    assert up["train_config"] == {"algo": "ppo", "method": "actor", "layout": "shared"}
    rest = {k for k in meta if k not in ("format", "mode", "train_config")}
    assert all(up[k] == meta[k] for k in rest)


@pytest.mark.parametrize("meta,needle", [
    (_v1(layout="centralized"), "mode 'shared' means layout 'shared'"),
    (_v1(mode="actor"), "field 'mode'/'layout': mode: 'actor' not in"),
    ({k: v for k, v in _v1().items() if k != "mode"}, "missing field 'mode'"),
    (_v1(method="actor"), "field 'method' belongs to format 'uav-attitude-agent/2'"),
    (_v1(train_config={"mode": "centralized", "layout": "centralized"}),
     "field 'train_config': mode/layout 'centralized'/'centralized' disagree"),
    ({**_v1(format=AGENT_FORMAT), "method": "actor"},
     "field 'mode' belongs to format 'uav-attitude-agent/1'"),
    ({k: v for k, v in _v1(format=AGENT_FORMAT, method="gains").items() if k != "mode"},
     "field 'layout': method 'gains' allows ['centralized'], got 'shared'"),
    ({k: v for k, v in _v1(format=AGENT_FORMAT, method="rl").items() if k != "mode"},
     "field 'method': 'rl' not in ['actor', 'residual', 'gains', 'bc']"),
    ({k: v for k, v in _v1(format=AGENT_FORMAT, method="actor",
                           train_config={"method": "bc"}).items() if k != "mode"},
     "field 'train_config': method/layout 'bc'/None disagree"),
    (_v1(format="uav-attitude-agent/3"), "format 'uav-attitude-agent/3', expected "
                                         "'uav-attitude-agent/2' (or the earlier"),
])
def test_unknown_versions_and_inconsistent_fields_are_refused(tmp_path, meta, needle):
    d = write_agent(tmp_path / "a", meta, good_tensors())
    with pytest.raises(AgentFileError) as e:
        load_policy(d)
    assert needle in str(e.value) and "agent.json" in str(e.value), str(e.value)


def test_a_format_1_bc_agent_loads_as_a_centralised_actor(tmp_path):
    """No committed agent is a BC one: a format-1 file as the old exporter wrote it."""
    sizes = [OBS_DIM * 4, 8, 12]
    d = write_agent(tmp_path / "bc", _v1(mode="bc", layout="centralized", policy_id="bc",
                                         actor={"sizes": sizes, "activation": "tanh",
                                                "output": "clip"}), good_tensors(sizes))
    pol = load_policy(d)
    assert type(pol).__name__ == "ActorPolicy" and pol.layout == "centralized"
    assert pol.config()["method"] == "bc"


def _mlp(tensors, x):
    """The exported actor by hand: tanh hidden layers, clip to [−1, 1] (format docs)."""
    n = len([k for k in tensors if k.endswith(".weight")])
    for k in range(n):
        x = x @ tensors[f"net.{2 * k}.weight"].double().numpy().T \
            + tensors[f"net.{2 * k}.bias"].double().numpy()
        x = np.tanh(x) if k < n - 1 else np.clip(x, -1, 1)
    return x


def test_every_committed_agent_loads_as_it_is():
    agents = sorted(p.parent for p in PRETRAINED.glob("*/agent.json"))
    modes = set()
    for d in agents:
        raw = json.loads((d / "agent.json").read_text())
        meta, _, _ = read_agent(d)
        assert meta["format"] == AGENT_FORMAT
        if raw["format"] == AGENT_FORMAT_V1:  # committed files are not rewritten
            modes.add(raw["mode"])
            assert meta["upgraded_from"] == AGENT_FORMAT_V1
            assert (meta["method"], meta["layout"]) == split_mode(raw["mode"], raw["layout"])
        else:  # agents saved in today's format since (the v2 study's)
            assert raw["format"] == AGENT_FORMAT and "upgraded_from" not in meta
            assert (meta["method"], meta["layout"]) == (raw["method"], raw["layout"])
        load_policy(d)
    assert modes >= {"centralized", "shared", "residual", "gains"}


@pytest.mark.parametrize("name", ["ppo-centralized-paper2022", "ppo-shared-paper2022"])
def test_committed_actor_agents_act_as_their_weights_say(name):
    import torch

    from uav_attitude_env.scenario import make_scenario

    d = PRETRAINED / name
    tensors = torch.load(d / "policy.pt", weights_only=True)
    pol = load_policy(d)
    nom = make_scenario("paper2022").nominal()
    pol.reset_batch([nom, nom])
    obs = np.random.default_rng(1).normal(0, 0.5, (2, 4, OBS_DIM)).astype(np.float32)
    u = pol.act_batch(obs)
    x = obs.astype(np.float64).reshape(8 if "shared" in name else 2, -1)
    ref = _mlp(tensors, x).reshape(2, 4, 3) * np.asarray(nom.torque_limit)
    np.testing.assert_allclose(u, ref, rtol=1e-5, atol=1e-4)  # float32 network


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ppo-centralized-paper2022", "ppo-shared-paper2022",
                                  "ppo-residual-paper2022", "ppo-gains-paper2022"])
def test_committed_agents_score_their_committed_rows(name):
    """One agent of each old mode, read through the migration, scores the per-seed
    metrics the format-1 loader committed in results/v1. Float tolerance: another machine's
    BLAS wrote them (float32 networks; over 2000 steps the gain agent's ITAE drifts by up
    to 1.5e-5 relative here), while a wrong method or layout changes them by far more."""
    from uav_attitude_env.evaluation import evaluate

    ref = json.loads((ROOT / "results/v1/agents" / f"{name}.json").read_text())
    res = evaluate(str(PRETRAINED / name), "v1", split="test", entries=["paper2022"],
                   batch=10, progress=False, bootstrap_resamples=10)
    got, want = res["entries"]["paper2022"]["per_seed"], ref["entries"]["paper2022"]["per_seed"]
    assert set(want) <= set(got)  # metrics added since are not in the committed rows
    for k in want:
        np.testing.assert_allclose(np.asarray(got[k], float), np.asarray(want[k], float),
                                   rtol=1e-4, atol=1e-6, err_msg=k)


def test_a_run_from_before_the_split_resumes_and_loads(tmp_path):
    """A run whose config.json says ``mode`` (written before the split) resumes under the
    new names, refuses another layout, and its SB3 model loads (trusted) as before."""
    pytest.importorskip("stable_baselines3")
    from uav_attitude_env.agents.train import train

    def cfg(**kw):
        base = dict(algo="ppo", method="residual", timesteps=64, n_envs=1, net_arch=[8],
                    out=str(tmp_path / "run"), checkpoint_freq=64,
                    scenario_overrides={"horizon": 0.5},
                    algo_kwargs={"n_steps": 32, "batch_size": 32, "n_epochs": 1})
        return TrainConfig(**{**base, **kw})

    train(cfg(), progress=False)
    f = tmp_path / "run" / "config.json"
    old = json.loads(f.read_text())
    old["mode"] = old.pop("method")  # residual, with its layout beside it, as format 1 had
    f.write_text(json.dumps(old))
    with pytest.raises(ValueError, match="trained with layout='shared', not 'centralized'"):
        train(cfg(timesteps=128, layout="centralized"), resume=True, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        pol = load_policy(tmp_path / "run" / "model.zip", trust_pickle=True)
        model = train(cfg(timesteps=128), resume=True, progress=False)
    assert pol.config()["method"] == "residual" and pol.layout == "shared"
    assert model.num_timesteps >= 128
