"""Hostile saved agents: crafted agent directories (oversized declarations, wrong dtypes,
non-finite values, symlinks out of the directory, missing fields, compressed or padded
weight files) are refused with one ``AgentFileError`` naming the file, quickly and without
allocating what they declare; plus hypothesis fuzzing over agent.json and policy.pt.

Every case here was accepted, crashed with a traceback, or allocated what it declared on
the code before issue 20 (the loader built the network before comparing shapes)."""

from __future__ import annotations

import copy
import json
import os
import resource
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from uav_attitude_env.agents.saved.format import (
    AGENT_FORMAT,
    MAX_AGENT_PARAMS,
    AgentFileError,
    expected_tensors,
    read_agent,
)
from uav_attitude_env.agents.saved.loading import load_policy

from uav_attitude_env.task import OBS_DIM

SIZES = [OBS_DIM, 8, 3]


def good_meta(sizes=SIZES, **kw):
    return {"format": AGENT_FORMAT, "method": "actor", "layout": "shared", "policy_id": "x",
            "frame_stack": 1, "actor": {"sizes": list(sizes), "activation": "tanh",
                                        "output": "clip"}, "obs_norm": None, **kw}


def good_tensors(sizes=SIZES, dtype=torch.float32):
    g = torch.Generator().manual_seed(0)
    return {k: torch.randn(shape, generator=g).to(dtype)
            for k, (shape, _) in expected_tensors(sizes).items()}


def write_agent(d: Path, meta, tensors) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "agent.json").write_text(meta if isinstance(meta, str) else json.dumps(meta))
    if isinstance(tensors, bytes):
        (d / "policy.pt").write_bytes(tensors)
    else:
        torch.save(tensors, d / "policy.pt")
    return d


def _huge(sizes):
    """agent.json declaring ``sizes``; policy.pt holds tiny tensors under the right names."""
    return good_meta(sizes), {k: torch.zeros(1) for k in expected_tensors(sizes)}


def crafted_cases(tmp: Path) -> dict[str, Path]:
    """Agent directories that must be refused, by name (also used to measure refusal time
    and memory, docs/agents.md)."""
    cases: dict[str, tuple] = {
        # oversized declarations: 3.4 GB and 258 GB of float32 before the fix
        "declares-3.4GB": _huge([2, 29_000, 29_000, 3]),
        "declares-258GB": _huge([65_536] * 16),
        "declares-just-over-cap": _huge([1, 4097, 4096, 1]),
        # dtypes and values
        "float64-weights": (good_meta(), good_tensors(dtype=torch.float64)),
        "float64-overflowing": (good_meta(), {k: v.double() * 1e300
                                              for k, v in good_tensors().items()}),
        "float16-weights": (good_meta(), good_tensors(dtype=torch.float16)),
        "int-weights": (good_meta(), good_tensors(dtype=torch.int32)),
        "complex-weights": (good_meta(), good_tensors(dtype=torch.complex64)),
        "nan-weight": (good_meta(), {**good_tensors(), "net.2.bias": torch.full((3,), np.nan)}),
        "inf-weight": (good_meta(), {**good_tensors(), "net.0.weight":
                                     torch.full((8, OBS_DIM), np.inf)}),
        "sparse-weight": (good_meta(), {**good_tensors(),
                                        "net.2.bias": torch.zeros(3).to_sparse()}),
        "wrong-shape": (good_meta(), {**good_tensors(), "net.0.weight": torch.zeros(8, 5)}),
        "extra-tensor": (good_meta(), {**good_tensors(), "evil": torch.zeros(1)}),
        "missing-tensor": (good_meta(), {k: v for k, v in good_tensors().items()
                                         if k != "net.2.bias"}),
        "norm-var-negative": (good_meta(obs_norm={"clip": 10.0, "epsilon": 1e-8}),
                              {**good_tensors(), "obs_norm.mean": torch.zeros(OBS_DIM),
                               "obs_norm.var": -torch.ones(OBS_DIM)}),
        "norm-float16": (good_meta(obs_norm={"clip": 10.0, "epsilon": 1e-8}),
                         {**good_tensors(), "obs_norm.mean": torch.zeros(OBS_DIM).half(),
                          "obs_norm.var": torch.ones(OBS_DIM).half()}),
        # files
        "not-a-zip": (good_meta(), b"\x80\x02}q\x00."),
        "json-bad-utf8": (b"\xff\xfe{".decode("latin-1"), good_tensors()),
        "json-deep": ("[" * 100_000 + "]" * 100_000, good_tensors()),
        # fields (tracebacks before)
        "residual-no-scale": (good_meta(method="residual", layout="shared",
                                        actor={"sizes": [OBS_DIM + 3, 8, 3],
                                               "activation": "tanh", "output": "clip"}),
                              good_tensors([OBS_DIM + 3, 8, 3])),
        "residual-nan-scale": (good_meta(method="residual", residual_scale=float("inf"),
                                         actor={"sizes": [OBS_DIM + 3, 8, 3],
                                                "activation": "tanh", "output": "clip"}),
                               good_tensors([OBS_DIM + 3, 8, 3])),
        "expert-kwargs-unknown": (good_meta(method="gains", layout="centralized",
                                            expert_kwargs={"no_such_gain": 1}),
                                  good_tensors()),
        "expert-kwargs-list": (good_meta(method="gains", layout="centralized", expert_kwargs=[1, 2]), good_tensors()),
        "gain-bounds-string": (good_meta(method="gains", layout="centralized",
                                         gain_bounds={"k1": "big"}),
                               good_tensors()),
        "actor-missing": ({k: v for k, v in good_meta().items() if k != "actor"},
                          good_tensors()),
    }
    out = {}
    for name, (meta, tensors) in cases.items():
        if name == "json-bad-utf8":
            d = write_agent(tmp / name, "{}", tensors)
            (d / "agent.json").write_bytes(b"\xff\xfe{")
        elif name == "sparse-weight":
            d = tmp / name
            d.mkdir(parents=True)
            (d / "agent.json").write_text(json.dumps(meta))
            torch.save(tensors, d / "policy.pt")
        else:
            d = write_agent(tmp / name, meta, tensors)
        out[name] = d
    # a zip whose added entry inflates from ~20 KB to 20 MB
    d = write_agent(tmp / "zip-bomb", good_meta(), good_tensors())
    with zipfile.ZipFile(d / "policy.pt", "a", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("archive/data/99", b"\0" * (20 << 20))
    out["zip-bomb"] = d
    # a valid agent padded with 100 MB of junk
    d = write_agent(tmp / "padded", good_meta(), good_tensors())
    with open(d / "policy.pt", "ab") as f:
        f.truncate((d / "policy.pt").stat().st_size + (100 << 20))
    out["padded"] = d
    # symlinks out of the directory
    secret = tmp / "outside.pt"
    torch.save(good_tensors(), secret)
    d = write_agent(tmp / "symlink-out", good_meta(), good_tensors())
    (d / "policy.pt").unlink()
    (d / "policy.pt").symlink_to(secret)
    out["symlink-out"] = d
    d = write_agent(tmp / "symlink-json-out", good_meta(), good_tensors())
    (tmp / "outside.json").write_text(json.dumps(good_meta()))
    (d / "agent.json").unlink()
    (d / "agent.json").symlink_to(tmp / "outside.json")
    out["symlink-json-out"] = d
    d = write_agent(tmp / "fifo", good_meta(), good_tensors())
    (d / "policy.pt").unlink()
    os.mkfifo(d / "policy.pt")
    out["fifo"] = d
    return out


def test_every_crafted_agent_is_refused_fast_and_small(tmp_path):
    cases = crafted_cases(tmp_path)
    assert len(cases) >= 30
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for name, d in cases.items():
        t0 = time.perf_counter()
        with pytest.raises(AgentFileError) as e:
            load_policy(d)
        msg = str(e.value)
        assert "\n" not in msg and ("agent.json" in msg or "policy.pt" in msg), (name, msg)
        assert time.perf_counter() - t0 < 2.0, name
    # nothing declared was allocated: the 258 GB and 3.4 GB agents cost (almost) nothing
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    assert grown_mb < 300, grown_mb


def test_messages_name_the_field(tmp_path):
    cases = crafted_cases(tmp_path)
    expect = {"declares-258GB": "actor.sizes", "float64-weights": "float32",
              "complex-weights": "float32", "nan-weight": "net.2.bias",
              "residual-no-scale": "residual_scale", "expert-kwargs-list": "expert_kwargs",
              "gain-bounds-string": "gain_bounds", "actor-missing": "'actor'",
              "symlink-out": "symlink", "zip-bomb": "compressed", "fifo": "regular file",
              "expert-kwargs-unknown": "agent.json"}
    for name, word in expect.items():
        with pytest.raises(AgentFileError, match=word):
            load_policy(cases[name])


def test_a_symlink_inside_the_directory_and_the_cap_itself_are_accepted(tmp_path):
    d = write_agent(tmp_path / "a", good_meta(), good_tensors())
    os.replace(d / "policy.pt", d / "weights.bin")
    (d / "policy.pt").symlink_to("weights.bin")
    meta, module, norm = read_agent(d)
    assert norm is None and sum(p.numel() for p in module.parameters()) == 8 * OBS_DIM + 8 + 27
    # the largest allowed actor loads (the cap counts weights and biases)
    n = 4094  # 1·n + n + n·n + n + n·1 + 1 ≤ 2**24
    sizes = [1, n, n, 1]
    assert sum(np.prod(s) for s, _ in expected_tensors(sizes).values()) <= MAX_AGENT_PARAMS
    write_agent(tmp_path / "cap", good_meta(sizes), {
        k: torch.zeros(s) for k, (s, _) in expected_tensors(sizes).items()})
    read_agent(tmp_path / "cap")


# ---------------------------------------------------------------------- fuzzing

_FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])
_junk = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                  st.lists(st.integers(-5, 70000), max_size=20),
                  st.dictionaries(st.text(max_size=6), st.integers(), max_size=3))
_FIELDS = ("format", "method", "mode", "layout", "policy_id", "frame_stack", "actor", "obs_norm",
           "residual_scale", "residual_gate", "expert", "expert_kwargs", "gain_bounds",
           "actor.sizes", "actor.activation", "actor.output")


def _set(meta, path, value):
    meta = copy.deepcopy(meta)
    parts = path.split(".")
    tgt = meta
    for p in parts[:-1]:
        tgt = tgt.setdefault(p, {}) if isinstance(tgt.get(p), dict) else tgt
    tgt[parts[-1]] = value
    return meta


@_FUZZ
@given(st.lists(st.tuples(st.sampled_from(_FIELDS), _junk), max_size=4),
       st.lists(st.sampled_from(_FIELDS), max_size=2),
       st.sampled_from([("actor", "shared"), ("residual", "shared"), ("gains", "centralized")]))
def test_fuzz_agent_json(tmp_path_factory, edits, drops, method_layout):
    method, layout = method_layout
    meta = good_meta(method=method, layout=layout)
    if method == "residual":
        meta = good_meta(method=method, residual_scale=0.3,
                         actor={"sizes": [OBS_DIM + 3, 8, 3], "activation": "tanh",
                                "output": "clip"})
    tensors = good_tensors(meta["actor"]["sizes"])
    for path, v in edits:
        meta = _set(meta, path, v)
    for path in drops:
        meta.pop(path.split(".")[0], None)
    d = write_agent(tmp_path_factory.mktemp("a"), meta, tensors)
    try:
        load_policy(d)
    except AgentFileError as e:
        assert "\n" not in str(e) and ("agent.json" in str(e) or "policy.pt" in str(e)), str(e)


@_FUZZ
@given(st.dictionaries(st.sampled_from(["net.0.weight", "net.0.bias", "net.2.weight",
                                        "net.2.bias", "obs_norm.mean", "x"]),
                       st.tuples(st.lists(st.integers(0, 30), min_size=0, max_size=3),
                                 st.sampled_from([torch.float32, torch.float64, torch.int64,
                                                  torch.bool, torch.complex64]),
                                 st.sampled_from([0.0, 1.0, np.nan, np.inf, 1e300])),
                       max_size=6),
       st.binary(max_size=64))
def test_fuzz_policy_pt(tmp_path_factory, spec, junk):
    tensors = {k: torch.full(shape, fill, dtype=torch.float64).to(dtype) if dtype != torch.bool
               else torch.zeros(shape, dtype=dtype) for k, (shape, dtype, fill) in spec.items()}
    d = write_agent(tmp_path_factory.mktemp("p"), good_meta(), tensors)
    if junk:
        with open(d / "policy.pt", "ab") as f:
            f.write(junk)
    try:
        _, module, _ = read_agent(d)
    except AgentFileError as e:
        assert "\n" not in str(e) and "policy.pt" in str(e), str(e)
        return
    for p in module.parameters():  # accepted: exactly the declared float32, finite tensors
        assert p.dtype == torch.float32 and torch.isfinite(p).all()


def test_export_removes_temporaries_a_killed_writer_left(tmp_path):
    from uav_attitude_env.agents.saved import save_agent

    stale = [tmp_path / ".policy.pt.k1ll3d.tmp", tmp_path / ".agent.json.x.tmp"]
    for p in stale:
        p.write_bytes(b"half a file")
    (tmp_path / "notes.tmp").write_text("keep")
    meta = good_meta()
    save_agent(tmp_path, {k: meta[k] for k in ("method", "layout", "policy_id", "frame_stack")},
               meta["actor"], good_tensors())
    assert not any(p.exists() for p in stale) and (tmp_path / "notes.tmp").exists()
    read_agent(tmp_path)
