"""Hostile input and faults: returned arrays are the caller's, workers die with their parent,
and property-based fuzzing over actions, scenario overrides and reset options: every case
either steps to finite outputs or raises ValueError/TypeError naming the field."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import uav_attitude_env as U
from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.gym_env import CoopAttitudeEnv
from uav_attitude_env.vector_env import CoopAttitudeVectorEnv

# ---------------------------------------------------------------------- ownership


def _scribble(x):
    """Overwrite every array inside a (nested) result in place."""
    if isinstance(x, np.ndarray):
        if x.flags.writeable and x.dtype != object:
            x[...] = 7 if x.dtype != bool else True
    elif isinstance(x, dict):
        for v in x.values():
            _scribble(v)
    elif isinstance(x, (list, tuple)):
        for v in x:
            _scribble(v)


def _equal(a, b, path="out"):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _equal(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        for i, (x, y) in enumerate(zip(a, b)):
            _equal(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        for x, y in zip(a, b):
            _equal(x, y, path)
    else:
        np.testing.assert_array_equal(a, b, err_msg=path)


@pytest.mark.parametrize("name", ["paper2022", "randomized"])
def test_parallel_env_returns_arrays_the_caller_owns(name):
    envs = [U.parallel_env(name, horizon=0.05, sensor_noise={"rate_std": 0.01}) for _ in range(2)]
    outs = [e.reset(seed=4) for e in envs]
    _scribble(outs[0])
    _scribble(envs[0].state())
    rng = np.random.default_rng(0)
    for _ in range(6):  # across the end of an episode and a reset
        if not envs[0].agents:
            outs = [e.reset() for e in envs]
            _scribble(outs[0])
            continue
        acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in envs[0].agents}
        outs = [e.step(dict(acts)) for e in envs]
        _equal(outs[0], outs[1])
        _scribble(outs[0])
        _scribble(acts)
        np.testing.assert_array_equal(envs[0].state(), envs[1].state())


def test_batched_gym_and_vector_forms_return_owned_arrays():
    twins = [BatchedCoopAttitude("randomized", 3, horizon=0.03) for _ in range(2)]
    outs = [t.reset(seed=1) for t in twins]
    _scribble(outs[0])
    state = twins[0].state
    with pytest.raises(ValueError):  # the state view is read-only
        state.Q[...] = 0.0
    for k in range(5):  # auto-resets at k = 2
        a = np.full((3, 4, 3), 0.1 * k)
        r = [t.step(a.copy()) for t in twins]
        fields = [{f: getattr(x, f) for f in ("obs", "reward", "team_reward", "terminated",
                                              "truncated", "final_obs", "attitude",
                                              "angular_velocity", "torque", "saturated",
                                              "disturbance", "lumped_disturbance", "terms",
                                              "attitude_error_deg", "t", "divergence",
                                              "leader_attitude")} for x in r]
        _equal(fields[0], fields[1])
        _scribble(fields[0])
    g = [CoopAttitudeEnv("paper2022", horizon=0.03) for _ in range(2)]
    outs = [e.reset(seed=2) for e in g]
    _scribble(outs[0])
    for _ in range(4):
        outs = [e.step(np.full(12, 0.2, np.float32)) for e in g]
        _equal(outs[0], outs[1])
        _scribble(outs[0])
        if outs[1][3]:
            outs = [e.reset() for e in g]
            _scribble(outs[0])
    v = [CoopAttitudeVectorEnv("paper2022", 2, horizon=0.03) for _ in range(2)]
    outs = [e.reset(seed=2) for e in v]
    _scribble(outs[0])
    for _ in range(5):
        outs = [e.step(np.full((2, 12), 0.2, np.float32)) for e in v]
        _equal(outs[0], outs[1])
        _scribble(outs[0])


# ---------------------------------------------------------------------- orphans


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    """SIGKILL the parent of a 2-worker run: both workers are gone within seconds."""
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(f"""
        import os, time
        from uav_attitude_env.parallel import run_tasks

        def task(ctx, i):
            open(os.path.join({str(tmp_path)!r}, f"worker-{{os.getpid()}}"), "w").close()
            time.sleep(60)
            return i

        if __name__ == "__main__":
            run_tasks(task, list(range(4)), None, workers=2, progress=False)
    """))
    parent = subprocess.Popen([sys.executable, str(script)])
    try:
        deadline = time.time() + 60
        while len(list(tmp_path.glob("worker-*"))) < 2 and time.time() < deadline:
            time.sleep(0.1)
        pids = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
        assert len(pids) == 2
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.time() + 10
        alive = set(pids)
        while alive and time.time() < deadline:
            for pid in list(alive):
                try:
                    os.kill(pid, 0)
                    with open(f"/proc/{pid}/stat") as f:  # a zombie has exited
                        if f.read().split()[2] == "Z":
                            alive.discard(pid)
                except (ProcessLookupError, FileNotFoundError):
                    alive.discard(pid)
            time.sleep(0.1)
        assert not alive, f"workers {sorted(alive)} outlived their parent"
    finally:
        if parent.poll() is None:
            parent.kill()


# ---------------------------------------------------------------------- fuzzing

FUZZ = settings(max_examples=1500, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e308, -1e308, 1e-320, 1e6]))
numbers = st.one_of(floats, st.integers(-10**6, 10**6), st.booleans(),
                    st.just("1"), st.none())


def plausible(lo, hi, integer=False):
    """Half the draws in a range the env accepts (so that many cases step), half garbage."""
    good = st.integers(int(lo), int(hi)) if integer else st.floats(lo, hi)
    return st.one_of(good, good, numbers)


def _finite_step(env, acts):
    obs, rew, term, trunc, infos = env.step(acts)
    for a in obs:
        assert np.all(np.isfinite(obs[a])) and obs[a].dtype == np.float32
        assert env.observation_space(a).contains(obs[a])
    assert all(np.isfinite(r) for r in rew.values())
    return obs, rew, term, trunc, infos


_ENV = U.parallel_env("paper2022", horizon=1.0)


@FUZZ
@given(st.lists(st.lists(st.one_of(floats, st.floats(-10, 10)), min_size=0, max_size=4),
                min_size=0, max_size=5),
       st.sampled_from(["array", "lists", "dict-missing", "dict-extra", "dict"]))
def test_fuzz_actions(rows, form):
    env = _ENV
    if not env.agents:
        env.reset(seed=0)
    ags = list(env.agents)
    if form == "array":
        acts = {a: np.asarray(rows[i], dtype=np.float64) if i < len(rows) else np.zeros(3)
                for i, a in enumerate(ags)}
    elif form == "lists":
        acts = {a: rows[i] if i < len(rows) else [0.0, 0.0, 0.0] for i, a in enumerate(ags)}
    elif form == "dict-missing":
        acts = {a: [0.0, 0.0, 0.0] for a in ags[:len(rows) % len(ags)]}
    elif form == "dict-extra":
        acts = {**{a: [0.0, 0.0, 0.0] for a in ags}, f"follower_{len(rows) + 4}": [0.0] * 3}
    else:
        acts = {a: (rows[0] + [0.0] * 3)[:3] if rows else [0.0] * 3 for a in ags}
    try:
        _finite_step(env, acts)
    except ValueError as e:
        assert "actions" in str(e) and ("agent" in str(e) or "expected" in str(e)), str(e)


_FIELDS = {
    "num_followers": plausible(1, 8, integer=True), "control_dt": plausible(1e-4, 0.1),
    "horizon": plausible(0.01, 1.0), "max_rate": plausible(1e-3, 1e4),
    "physics_substeps": plausible(1, 8, integer=True),
    "torque_limit": st.one_of(plausible(1e-4, 1e9), st.lists(floats, min_size=0, max_size=4),
                              st.lists(st.floats(1e-3, 1e3), min_size=3, max_size=3)),
    "sensor_noise": st.fixed_dictionaries({}, optional={"attitude_std": plausible(0, 10),
                                                        "rate_std": plausible(0, 1e4)}),
    "disturbance": st.fixed_dictionaries({}, optional={"scale": plausible(0, 1e6),
                                                       "noise_std": plausible(0, 1e3)}),
    "reward_weights": st.fixed_dictionaries({}, optional={"attitude": plausible(0, 1e6),
                                                          "divergence": plausible(0, 1e6),
                                                          "attitude_abs": plausible(0, 1e6)}),
    "initial_state": st.fixed_dictionaries({}, optional={"max_euler_deg": plausible(0, 180),
                                                         "max_rate": plausible(0, 1e4)}),
    "name": st.one_of(st.text(min_size=1, max_size=5), numbers),
}


@FUZZ
@given(st.fixed_dictionaries({}, optional=_FIELDS), st.sampled_from(list(U.list_scenarios())))
def test_fuzz_scenario_overrides(overrides, scenario):
    try:
        env = U.parallel_env(scenario, **overrides)
    except (ValueError, TypeError) as e:
        msg = str(e)
        assert any(k in msg for k in list(overrides) + ["DisturbanceModel", "horizon"]), msg
        return
    env.reset(seed=1)
    for _ in range(3):
        if not env.agents:
            break
        _finite_step(env, {a: np.full(env.action_space(a).shape, 0.5, np.float32) for a in env.agents})


_Q = st.one_of(
    st.lists(st.lists(floats, min_size=4, max_size=4), min_size=0, max_size=5),
    st.lists(st.lists(st.floats(-1, 1), min_size=4, max_size=4), min_size=4, max_size=4).map(
        lambda q: (np.asarray(q) + [0, 0, 0, 1e-3]) / np.linalg.norm(
            np.asarray(q) + [0, 0, 0, 1e-3], axis=1, keepdims=True)))
_W = st.one_of(st.lists(st.lists(floats, min_size=3, max_size=3), min_size=0, max_size=5),
               st.lists(st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3), min_size=4,
                        max_size=4))


@pytest.mark.filterwarnings("ignore:.*ignoring unknown key")
@FUZZ
@given(st.one_of(st.none(), st.fixed_dictionaries({}, optional={
    "attitude": st.one_of(_Q, st.just("up"), numbers), "angular_velocity": st.one_of(_W, numbers),
    "options": numbers}), st.lists(numbers, max_size=2), st.text(max_size=3), numbers))
def test_fuzz_reset_options(options):
    env = _ENV
    try:
        env.reset(seed=2, options=options)
    except (ValueError, TypeError) as e:
        assert "options" in str(e), str(e)
        return
    _finite_step(env, {a: np.zeros(3, np.float32) for a in env.agents})


def test_fuzz_vector_and_gym_actions_are_checked():
    """The centralised and vector forms validate through the same shell."""
    g = CoopAttitudeEnv("paper2022")
    g.reset(seed=0)
    for bad in (np.full(12, np.nan), np.zeros(11), "x"):
        with pytest.raises((ValueError, TypeError)):
            g.step(bad)
    v = CoopAttitudeVectorEnv("paper2022", 2)
    v.reset(seed=0)
    with pytest.raises(ValueError, match="env 1"):
        a = np.zeros((2, 12))
        a[1, 0] = np.inf
        v.step(a)
    assert isinstance(v.single_observation_space, gymnasium.spaces.Box)
