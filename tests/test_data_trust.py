"""Datasets cannot be mixed, tampered with or made to allocate what they do not hold:
crafted episode files and meta.json files, the writer lock, stale temporary files and a
corrupted compressed file (issue 20, item 5; issue 21: corruption is refused by name)."""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from uav_attitude_env.cli import main
from uav_attitude_env.data.generate import generate_native
from uav_attitude_env.data.native import (
    dataset_lock,
    load_dataset,
    read_episode,
    write_episode,
    write_meta,
)
from uav_attitude_env.scenario import make_scenario

SHORT = {"horizon": 0.5}  # 50 steps


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    out = tmp_path_factory.mktemp("trust") / "good"
    generate_native("fntsmc", "paper2022", 3, out, overrides=SHORT, seed_start=20,
                    progress=False, batch=3)
    return out


def _copy(good: Path, tmp_path: Path) -> Path:
    d = tmp_path / "ds"
    shutil.copytree(good, d)
    (d / ".lock").unlink(missing_ok=True)
    return d


def _episode(good: Path):
    ds = load_dataset(good)
    return ds.meta, ds[0]


def _rewrite(d: Path, index: int, arrays: dict, *, seed: int, policy: dict | None = None,
             name: str | None = None) -> Path:
    meta = json.loads((d / "meta.json").read_text())
    p = write_episode(d, index, arrays, seed, make_scenario("paper2022", **SHORT),
                      policy or meta["policy"], meta["package_version"])
    if name:
        p = p.rename(d / name)
    return p


def _refused(d: Path, name: str, needle: str) -> None:
    with pytest.warns(UserWarning):
        ds = load_dataset(d)
    bad = {p.name: why for p, why in ds.problems.items()}
    assert name in bad and needle in bad[name], bad
    assert name not in [p.name for p in ds.episode_files]


# ------------------------------------------------------------------ crafted episodes
def test_episode_checked_against_meta_json(good, tmp_path):
    meta, ep = _episode(good)
    arrays = dict(ep.arrays)
    cases = []
    d = _copy(good, tmp_path)
    # an episode whose seed is not meta.json's seed for its index
    _rewrite(d, 1, arrays, seed=999)
    cases.append(("ep000001.h5", "attribute 'seed': 999, meta.json says 21"))
    # a suite test seed (meta.json lists seed 22 at index 2; the file claims a test seed)
    _rewrite(d, 2, arrays, seed=100_000)
    cases.append(("ep000002.h5", "attribute 'seed': 100000"))
    for name, needle in cases:
        _refused(d, name, needle)

    d = _copy(good, tmp_path / "b")
    # an episode of another policy copied in (two datasets mixed)
    _rewrite(d, 1, arrays, seed=21, policy={**meta["policy"], "policy_id": "rfc-a"})
    _refused(d, "ep000001.h5", "another policy than meta.json's 'fntsmc'")
    # a wrong observation width
    _rewrite(d, 2, {**arrays, "observations": arrays["observations"][..., :20]}, seed=22)
    _refused(d, "ep000002.h5", "field 'observations': stored shape (4, 20, 51)")
    # a wrong number of agents
    _rewrite(d, 0, {k: v[:, :3] for k, v in arrays.items()}, seed=20)
    _refused(d, "ep000000.h5", "field 'rewards': stored shape (3, 50), expected (4, 50)")

    d = _copy(good, tmp_path / "c")
    # an index outside meta.json's episodes, and a duplicate index under another name
    _rewrite(d, 7, arrays, seed=20)
    _refused(d, "ep000007.h5", "outside the 3 requested episodes")
    shutil.copy(d / "ep000001.h5", d / "ep0000001.h5")
    _refused(d, "ep000001.h5", "duplicate episode index")
    # a float64 array where the schema says float32; a missing field; an unknown one
    d = _copy(good, tmp_path / "d")
    _rewrite(d, 0, {**arrays, "rewards": arrays["rewards"].astype(np.float64)}, seed=20)
    _refused(d, "ep000000.h5", "field 'rewards': dtype float64, expected float32")
    _rewrite(d, 1, {k: v for k, v in arrays.items() if k != "truncations"}, seed=21)
    _refused(d, "ep000001.h5", "missing field(s) ['truncations']")
    _rewrite(d, 2, {**arrays, "payload": arrays["rewards"]}, seed=22)
    _refused(d, "ep000002.h5", "unexpected field(s) ['payload']")


def test_declared_lengths_are_checked_against_the_bytes_stored(good, tmp_path):
    d = _copy(good, tmp_path)
    meta = json.loads((d / "meta.json").read_text())
    p = d / "ep000001.h5"
    with h5py.File(p, "r+") as h:
        attrs = dict(h.attrs)
        for k in list(h.keys()):
            del h[k]
    # a 12-KB file declaring 10^9 steps: 16 GB of rewards, in chunks never written
    T = 1_000_000_000
    with h5py.File(p, "w") as h:
        h.attrs.update(attrs)
        n = len(meta["agents"])
        for k, shape, dt in (("observations", (n, 21, T + 1), "f4"), ("actions", (n, 3, T), "f4"),
                             ("rewards", (n, T), "f4"), ("terminations", (n, T), "bool"),
                             ("truncations", (n, T), "bool")):
            h.create_dataset(k, shape=shape, dtype=dt, chunks=shape[:-1] + (4096,),
                             compression="gzip")
    assert p.stat().st_size < 50_000
    meta_big = {**meta, "max_steps": 2 * T}
    write_meta(d, {k: v for k, v in meta_big.items() if k != "format"})
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    _refused(d, "ep000001.h5", "declares 16000000000 bytes but stores 0")
    with pytest.raises(ValueError, match="ep000001.h5: unreadable episode file"):
        read_episode(p, meta_big)
    assert time.perf_counter() - t0 < 5
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 200_000  # kB
    # with meta.json's own bound, the step count alone refuses it
    write_meta(d, {k: v for k, v in meta.items() if k != "format"})
    _refused(d, "ep000001.h5", "1000000000 steps declared, meta.json allows at most 50")


def test_corrupted_compressed_file_is_refused_by_name(good, tmp_path):
    d = _copy(good, tmp_path)
    p = d / "ep000002.h5"
    with h5py.File(p, "r") as h:
        info = h["observations"].id.get_chunk_info(0)
    raw = bytearray(p.read_bytes())
    mid = info.byte_offset + info.size // 2
    raw[mid:mid + 8] = bytes(b ^ 0xFF for b in raw[mid:mid + 8])
    p.write_bytes(bytes(raw))
    meta = json.loads((d / "meta.json").read_text())
    with pytest.raises(ValueError, match=r"ep000002\.h5: unreadable episode file"):
        read_episode(p, meta)
    _refused(d, "ep000002.h5", "")
    # a truncated file and garbage are refused the same way
    q = d / "ep000001.h5"
    q.write_bytes(q.read_bytes()[: q.stat().st_size // 2])
    _refused(d, "ep000001.h5", "")
    with pytest.raises(ValueError, match=r"ep000001\.h5"):
        read_episode(q, meta)
    # resuming regenerates exactly the refused episodes, bit for bit
    rep = generate_native("fntsmc", "paper2022", 3, d, overrides=SHORT, seed_start=20,
                          progress=False)
    assert rep.generated == 2
    for a, b in zip(load_dataset(good), load_dataset(d), strict=True):
        for k in a.arrays:
            assert np.array_equal(a[k], b[k]), k


# ------------------------------------------------------------------ lock, stale files
def test_writer_lock_refuses_a_second_run(good, tmp_path):
    d = _copy(good, tmp_path)
    with dataset_lock(d):
        with pytest.raises(RuntimeError, match=r"another generate-data run \(pid \d+\)"):
            generate_native("fntsmc", "paper2022", 3, d, overrides=SHORT, seed_start=20,
                            progress=False)
    # the same from the CLI in another process while this one writes: one line, exit 2
    cli = tmp_path / "cli"
    with dataset_lock(cli / "native"):
        r = subprocess.run([sys.executable, "-m", "uav_attitude_env.cli", "generate-data",
                            "--episodes", "3", "--seed-start", "20", "--set", "horizon=0.5",
                            "--out", str(cli), "--no-progress"],
                           capture_output=True, text=True, timeout=300)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "another generate-data run" in lines[0] and "Traceback" not in r.stderr
    assert sorted(p.name for p in (cli / "native").iterdir()) == [".lock"]
    # released when the holder exits, even by SIGKILL: a child takes it and is killed
    code = ("import sys, time; from uav_attitude_env.data.native import dataset_lock\n"
            f"with dataset_lock({str(d)!r}):\n    print('held', flush=True); time.sleep(60)")
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "held"
        with pytest.raises(RuntimeError, match=f"pid {child.pid}"):
            with dataset_lock(d):
                pass
    finally:
        child.kill()
        child.wait()
    with dataset_lock(d):
        pass


def test_resume_removes_stale_temporary_files(good, tmp_path):
    d = _copy(good, tmp_path)
    (d / "ep000001.h5").unlink()
    stale = [d / ".ep000001.h5.tmp4242", d / ".ep000005.h5.tmp1"]
    for p in stale:
        p.write_bytes(b"\x89HDF\r\n half an episode")
    keep = d / ".ep-notes.txt"
    keep.write_text("not ours")
    assert len(load_dataset(d, warn=False).partial_files) == 2
    rep = generate_native("fntsmc", "paper2022", 3, d, overrides=SHORT, seed_start=20,
                          progress=False)
    assert rep.cleaned == 2 and rep.generated == 1
    assert not any(p.exists() for p in stale) and keep.exists()
    assert load_dataset(d).complete


# ------------------------------------------------------------------ meta.json
def _meta_cases(meta: dict) -> list[tuple[str, str]]:
    def m(**kw):
        return json.dumps({**meta, **kw})

    drop = {k: v for k, v in meta.items() if k != "agents"}
    return [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object, got list"),
        ("\"text\"", "expected a JSON object, got str"),
        (json.dumps(drop), "field 'agents' must be list, got nothing"),
        (m(agents="follower_0"), "field 'agents' must be list, got str"),
        (m(agents=[]), "field 'agents' must be a non-empty list"),
        (m(agents=[1, 2]), "field 'agents' must be a non-empty list"),
        (m(policy=[1]), "field 'policy' must be dict, got list"),
        (m(policy={}), "field 'policy.policy_id' must be a string"),
        (m(seeds=["a"]), "field 'seeds' must be a list of non-negative integers"),
        (m(seeds=[1, 1, 2]), "field 'seeds' repeats a seed"),
        (m(seeds=[1, 2]), "field 'episodes_requested' is 3 but 'seeds' lists 2"),
        (m(seeds=[1, 2, 100_000]), "suite test seeds [100000]"),
        (m(episodes_requested="3"), "field 'episodes_requested' must be int, got str"),
        (m(episodes_requested=True), "field 'episodes_requested' must be int, got bool"),
        (m(max_steps=0), "field 'max_steps' must be ≥ 1"),
        (m(obs_dim=None), "field 'obs_dim' must be int, got NoneType"),
        (m(extras="yes"), "field 'extras' must be bool"),
        (m(format="uav-attitude-native/1"), "datasets of format 1 must be generated again"),
        (m(scenario=7), "field 'scenario' must be dict"),
    ]


def test_inspect_data_on_malformed_meta_json_is_one_line(good, tmp_path, capsys):
    meta = json.loads((good / "meta.json").read_text())
    cases = _meta_cases(meta)
    for k, (text, needle) in enumerate(cases):
        d = tmp_path / f"m{k}"
        d.mkdir()
        (d / "meta.json").write_text(text)
        with pytest.raises(SystemExit) as e:
            main(["inspect-data", str(d)])
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert e.value.code == 2 and len(lines) == 1, (text, err)
        assert "meta.json" in lines[0] and needle in lines[0], (text, err)
        assert lines[0].startswith("uav-attitude inspect-data"), err
    assert len(cases) >= 20
    # a good dataset inspects fine (exit 0, lists its episodes)
    assert main(["inspect-data", str(good)]) == 0
    assert "3 of 3 requested episodes complete" in capsys.readouterr().out
