"""Datasets: native round trip, Minari offline load, interrupted runs, seed guard."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from uav_attitude_env.data.generate import generate_native
from uav_attitude_env.data.native import EPISODE_KEYS, load_dataset
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import run_episode
from uav_attitude_env.scenario import Scenario

SHORT = {"horizon": 1.0}  # 100 steps


def _reference(seed, **overrides):
    return run_episode("paper2022", make_policy("fntsmc"), seed=seed,
                       **{**SHORT, **overrides})


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "native"
    rep = generate_native("fntsmc", "paper2022", 3, out, overrides=SHORT, seed_start=7,
                          progress=False, batch=1)
    assert rep.generated == 3 and rep.transitions == 300
    return out


@pytest.fixture(scope="module")
def native_extras(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "extras"
    generate_native("fntsmc", "paper2022", 3, out, overrides=SHORT, seed_start=7,
                    progress=False, batch=3, extras=True)
    return out


def _f4(x):
    return np.asarray(x, dtype=np.float32)


def test_round_trip_matches_independent_rollouts(native, native_extras):
    for path, extras in ((native, False), (native_extras, True)):
        ds = load_dataset(path)
        assert ds.complete and len(ds) == 3 and ds.seeds == [7, 8, 9]
        assert ds.agents == [f"follower_{i}" for i in range(4)]
        assert ds.num_transitions == 300
        for ep in ds:
            tr = _reference(ep.seed)
            term = np.zeros((tr.num_steps, 4), bool)
            trunc = term.copy()
            trunc[-1] = True  # 1 s horizon: truncation on the last step only
            want = {"observations": tr.observations, "actions": tr.actions,
                    "rewards": _f4(tr.rewards), "terminations": term, "truncations": trunc}
            if extras:
                want.update(torque=_f4(tr.torque), lumped_disturbance=_f4(tr.lumped_disturbance),
                            attitude_error_deg=_f4(tr.attitude_error_deg))
            assert set(ep.arrays) == set(want)  # every field, each bit for bit
            for k, v in want.items():
                assert ep[k].dtype == v.dtype and np.array_equal(ep[k], v), k
            if extras:
                assert set(ep.internals) == set(tr.internals) >= {"s", "sigma", "dM_hat"}
                for k, v in tr.internals.items():
                    assert np.array_equal(ep.internals[k], _f4(v)), k
                a2 = ep.agent("follower_2")
                assert np.array_equal(a2["internals.dM_hat"], _f4(tr.internals["dM_hat"][:, 2]))
            else:
                assert ep.internals == {}
            assert np.array_equal(ep.agent("follower_2")["observations"], tr.observations[:, 2])
            assert Scenario.from_dict(ep.scenario).to_dict() == tr.scenario.to_dict()
            assert ep.policy == ds.meta["policy"] and ep.policy["policy_id"] == "fntsmc"
            assert ep.package_version
        assert ds.meta["policy"]["config"] and ds.meta["scenario_name"] == "paper2022"
        assert ds.meta["extras"] is extras and ds.meta["max_steps"] == 100


def test_batched_generation_is_bit_identical(native, native_extras):
    # native: one episode per task; native_extras: three in one batched env
    for a, b in zip(load_dataset(native), load_dataset(native_extras)):
        assert a.seed == b.seed
        for k in EPISODE_KEYS:
            assert np.array_equal(a[k], b[k]), k


def test_minari_dataset_loads_offline(native, native_extras, tmp_path):
    minari = pytest.importorskip("minari")
    import h5py

    from uav_attitude_env.data.minari_export import export_minari, minari_datasets_path

    root = tmp_path / "minari"
    did = export_minari(native_extras, root)
    ds_native = load_dataset(native_extras)
    main = root.joinpath(*did.split("/"), "data", "main_data.hdf5")
    with h5py.File(main) as h:  # compressed as the native format, every array
        obs = h["episode_0/observations"]
        assert obs.compression == "gzip" and obs.shuffle and obs.fletcher32
    with minari_datasets_path(root):
        d = minari.load_dataset(did)  # local only (download defaults to False)
        assert d.total_episodes == 3 and d.total_steps == 300
        eps = list(d.iterate_episodes())
        for ep_m, ep_n in zip(eps, ds_native):
            # the team is one agent: per-agent blocks of the joint observation and action
            T, N = ep_n["rewards"].shape
            assert ep_m.id == ep_n.index and ep_m.observations.shape == (T + 1, 21 * N)
            for i, name in enumerate(ds_native.agents):
                own = ep_n.agent(name)
                assert np.array_equal(ep_m.observations[:, 21 * i:21 * i + 21],
                                      own["observations"])
                assert np.array_equal(ep_m.actions[:, 3 * i:3 * i + 3], own["actions"])
                assert np.array_equal(ep_m.infos["agent_rewards"][1:, i], own["rewards"])
            assert np.allclose(ep_m.rewards, ep_n["rewards"].sum(axis=1), rtol=1e-6)
            assert np.array_equal(ep_m.truncations, ep_n["truncations"].any(axis=1))
            assert np.array_equal(ep_m.infos["internals_dM_hat"][1:], ep_n.internals["dM_hat"])
        # recover_environment + reset(seed) + the recorded actions replay the whole episode
        env = d.recover_environment()
        for ep_m, ep_n in zip(eps[:2], ds_native):
            obs, _ = env.reset(seed=ep_n.seed)
            assert np.array_equal(obs, ep_m.observations[0])
            for k in range(ep_m.actions.shape[0]):
                obs, r, term, trunc, info = env.step(ep_m.actions[k])
                assert np.array_equal(obs, ep_m.observations[k + 1]), k
                assert np.isclose(r, ep_m.rewards[k], rtol=1e-5, atol=1e-9), k
            assert trunc and not term
        env.close()
    # a dataset without extras exports too (agent rewards only in infos)
    did2 = export_minari(native, root, dataset_id="uav_attitude_env/plain-v0")
    with minari_datasets_path(root):
        ep = next(minari.load_dataset(did2).iterate_episodes())
        assert set(ep.infos) == {"agent_rewards"}


def test_interrupted_run_leaves_exactly_the_complete_episodes(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "uav_attitude_env.cli", "generate-data", "--policy", "fntsmc",
           "--scenario", "paper2022", "--episodes", "30", "--out", str(out), "--workers", "1",
           "--batch", "1", "--format", "native", "--set", "horizon=20", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    nat = out / "native"
    t0 = time.time()
    try:
        while time.time() - t0 < 90:
            if nat.exists() and len(list(nat.glob("ep*.h5"))) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "generation finished before it could be interrupted"
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    # a worker killed while writing leaves a temp file; simulate one explicitly too
    (nat / ".ep000029.h5.tmp12345").write_bytes(b"\x89HDF\r\n truncated")
    files = sorted(p.name for p in nat.glob("ep*.h5"))
    with pytest.warns(UserWarning, match=f"{len(files)} of 30 requested episodes complete"):
        ds = load_dataset(nat)
    assert 2 <= ds.num_episodes == len(files) < 30 and not ds.complete
    assert len(ds.partial_files) >= 1
    assert [p.name for p in ds.episode_files] == files
    for ep in ds:  # every listed episode is complete
        assert ep.num_steps == 2000 and ep["observations"].shape == (2001, 4, 21)
    last = ds[len(ds) - 1]
    ref = _reference(last.seed, horizon=20.0)
    assert np.array_equal(last["observations"], ref.observations)
    # a corrupt episode file is reported, not returned
    (nat / "ep000099.h5").write_bytes(b"not hdf5")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds2 = load_dataset(nat)
    assert ds2.num_episodes == ds.num_episodes and len(ds2.unreadable_files) == 1
    os.remove(nat / "ep000099.h5")
    # re-running resumes, removes the stale temporary files and completes the dataset
    rep = generate_native("fntsmc", "paper2022", 30, nat, overrides={"horizon": 20}, progress=False,
                          batch=8)
    assert rep.generated == 30 - len(files) and load_dataset(nat).complete
    assert rep.cleaned == len(ds.partial_files) and not list(nat.glob(".ep*"))


def test_test_seeds_and_foreign_directory_are_refused(native, tmp_path):
    with pytest.raises(ValueError, match="are suite test seeds"):
        generate_native("zero", "paper2022", 2, tmp_path / "x", seed_start=100_000, progress=False)
    with pytest.raises(ValueError, match="holds a different dataset"):
        generate_native("zero", "paper2022", 3, native, overrides=SHORT, seed_start=7,
                        progress=False)
