"""API contracts of the PettingZoo and Gymnasium environments (behaviour: test_env_behaviour.py).

PettingZoo's and Gymnasium's own checkers come first, then what they do not check: our
bit-exact determinism over hundreds of steps and pickling mid-episode.
"""

from __future__ import annotations

import pickle
import warnings

import matplotlib

matplotlib.use("Agg")  # headless: "human" rendering must not open a window in tests

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from env_helpers import (  # noqa: E402
    STEP_INFO_KEYS,
    assert_equal_tree,
    noisy,
)
from pettingzoo.test import (  # noqa: E402
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    state_test,
)

import uav_attitude_env as U  # noqa: E402
from uav_attitude_env import coop_attitude_v0  # noqa: E402
from uav_attitude_env.scenario import (  # noqa: E402
    SensorNoise,
    list_scenarios,
)

NAMES = list_scenarios()
# PettingZoo's api tests call reset(options={"options": 1}); the env ignores unknown option
# keys with this warning (it raises for malformed known keys).
EXPECTED_OPTIONS_WARNING = "ignoring unknown key(s) ['options']"


def _unexpected(records, allowed=()):
    return [str(w.message) for w in records
            if not any(a in str(w.message) for a in allowed)]


class _Recorder:
    def __enter__(self):
        self._cm = warnings.catch_warnings(record=True)
        self.records = self._cm.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


# ====================================================================== PettingZoo suites
@pytest.mark.parametrize("name", NAMES)
def test_parallel_api_test(name):
    env = U.parallel_env(name)
    horizon = env.family.horizon
    with _Recorder() as rec:
        parallel_api_test(env, num_cycles=300)
    assert _unexpected(rec.records, [EXPECTED_OPTIONS_WARNING]) == []
    assert any(EXPECTED_OPTIONS_WARNING in str(w.message) for w in rec.records)
    # parallel_api_test sets env.max_cycles; our horizon lives in the scenario and is untouched
    assert env.max_cycles == 300 and env.family.horizon == horizon


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("n", [1, 4])
def test_parallel_api_test_to_episode_end(name, n):
    """Short horizon so that the suite sees agents leave (truncation or divergence)."""
    env = U.parallel_env(name, num_followers=n, horizon=0.2 if name != "quadrotor" else 0.04)
    with _Recorder() as rec:
        parallel_api_test(env, num_cycles=1000)
    assert _unexpected(rec.records, [EXPECTED_OPTIONS_WARNING]) == []
    assert env.agents == []


@pytest.mark.parametrize("name", NAMES)
def test_aec_api_test(name):
    """The AEC suite is the one that checks obs dtype and ``observation_space.contains``."""
    with _Recorder() as rec:
        api_test(U.env(name, horizon=0.5 if name != "quadrotor" else 0.1), num_cycles=200)
        api_test(coop_attitude_v0.env(name, num_followers=3), num_cycles=100)
    assert _unexpected(rec.records, [EXPECTED_OPTIONS_WARNING]) == []


def test_parallel_seed_test():
    with _Recorder() as rec:
        parallel_seed_test(lambda: U.parallel_env("randomized"), num_cycles=100)
        parallel_seed_test(lambda: U.parallel_env("paper2022"), num_cycles=100)
    assert _unexpected(rec.records) == []


def test_max_cycles_test_on_the_versioned_module():
    """PettingZoo's ``max_cycles_test`` on ``coop_attitude_v0`` as it is (``max_cycles`` sets
    the horizon to ``max_cycles · control_dt``), and the conflict with ``horizon`` is refused."""
    max_cycles_test(coop_attitude_v0)
    env = coop_attitude_v0.parallel_env(max_cycles=7)
    assert env.max_cycles == 7 and env.family.num_steps == 7
    assert env.family.horizon == pytest.approx(7 * env.family.control_dt)
    with pytest.raises(ValueError, match="max_cycles and horizon both given"):
        coop_attitude_v0.parallel_env(max_cycles=7, horizon=1.0)
    with pytest.raises(ValueError, match="max_cycles: must be an integer >= 1"):
        coop_attitude_v0.parallel_env(max_cycles=0)
    g = gym.make("uav_attitude_env/CoopAttitude-v0", max_cycles=3).unwrapped
    g.reset(seed=0)
    assert [g.step(np.zeros(12, np.float32))[3] for _ in range(3)] == [False, False, True]


def test_space_dicts_are_the_space_methods():
    env = U.parallel_env("paper2022")
    for a in env.possible_agents:
        assert env.observation_spaces[a] is env.observation_space(a)
        assert env.action_spaces[a] is env.action_space(a)


def test_render_test_and_state_test():
    with _Recorder() as rec:
        render_test(lambda render_mode=None: U.env("paper2022", render_mode=render_mode))
        state_test(U.env("paper2022"), U.parallel_env("paper2022"))
        state_test(U.env("randomized", num_followers=5), U.parallel_env("randomized",
                                                                         num_followers=5))
    assert _unexpected(rec.records) == []


# ====================================================================== Gymnasium / SB3
@pytest.mark.parametrize("gym_id", sorted(U.GYM_IDS))
def test_gymnasium_check_env(gym_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(gym_id)
    with _Recorder() as rec:
        check_env(env.unwrapped)
    assert _unexpected(rec.records) == [], "gymnasium check_env warned"
    env.close()


@pytest.mark.parametrize("gym_id", sorted(U.GYM_IDS))
def test_sb3_check_env(gym_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(gym_id).unwrapped
    with _Recorder() as rec:
        check_env(env, warn=True)
    assert _unexpected(rec.records) == [], "SB3 check_env warned"


def test_gym_env_step_contract():
    env = gym.make("uav_attitude_env/CoopAttitude-v0").unwrapped
    obs, info = env.reset(seed=0)
    assert obs.shape == (4 * 21,) and obs.dtype == np.float32
    assert info["attitude"].shape == (4, 4)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert isinstance(r, float) and r == pytest.approx(float(np.sum(info["agent_rewards"])))
    assert env.observation_space.contains(obs)
    assert set(info) >= STEP_INFO_KEYS | {"agent_rewards"}
    with pytest.raises(ValueError, match=r"action: expected shape \(12,\)"):
        env.step(np.zeros(3, np.float32))
    # the centralised obs is the concatenation of the per-follower observations
    par = U.parallel_env("paper2022")
    pobs, _ = par.reset(seed=0)
    gobs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(gobs, np.concatenate([pobs[a] for a in par.agents]))


# ====================================================================== makes and steps
@pytest.mark.parametrize("n", [1, 4, 9])
@pytest.mark.parametrize("gym_id", sorted(U.GYM_IDS))
def test_every_gym_id_makes_and_steps(gym_id, n):
    env = gym.make(gym_id, num_followers=n)
    obs, _ = env.reset(seed=n)
    assert obs.shape == (21 * n,) and env.action_space.shape == (3 * n,)
    for _ in range(5):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(r)
    assert info["attitude"].shape == (n, 4)
    env.close()


@pytest.mark.parametrize("n", [1, 4, 9])
@pytest.mark.parametrize("name", NAMES)
def test_every_scenario_makes_and_steps(name, n):
    env = U.parallel_env(name, num_followers=n)
    obs, infos = env.reset(seed=n)
    assert env.agents == [f"follower_{i}" for i in range(n)]
    for _ in range(5):
        obs, rew, term, trunc, infos = env.step(
            {a: env.action_space(a).sample() for a in env.agents})
        for a in env.agents:
            assert obs[a].dtype == np.float32 and env.observation_space(a).contains(obs[a])
            assert np.isfinite(rew[a])
    st = env.state()
    assert st.shape == (7 * n + 8,) and env.state_space.contains(st)


# ====================================================================== pickle, determinism
def _rollout(env, steps, seed_actions=123, first_obs=None):
    rng = np.random.default_rng(seed_actions)
    out = [] if first_obs is None else [first_obs]
    for _ in range(steps):
        if not env.agents:
            break
        acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
        out.append(env.step(acts))
    return out


@pytest.mark.parametrize("name", ["paper2022", "randomized"])
def test_pickle_round_trip_mid_episode(name):
    env = U.parallel_env(name, sensor_noise=SensorNoise(0.01, 0.01))
    env.reset(seed=5)
    _rollout(env, 50, seed_actions=1)
    clone = pickle.loads(pickle.dumps(env))
    a = _rollout(env, 100, seed_actions=2)
    b = _rollout(clone, 100, seed_actions=2)
    assert len(a) == 100
    assert_equal_tree(a, b)
    genv = gym.make("uav_attitude_env/CoopAttitudeRandomized-v0").unwrapped
    genv.reset(seed=1)
    for _ in range(10):
        genv.step(np.full(12, 0.1, np.float32))
    gclone = pickle.loads(pickle.dumps(genv))
    assert_equal_tree(genv.step(np.full(12, 0.2, np.float32)),
                       gclone.step(np.full(12, 0.2, np.float32)))


@pytest.mark.parametrize("name", ["paper2022", "paper2022-tv", "randomized"])
def test_bit_exact_determinism_over_600_steps(name):
    """Same seed → identical obs, rewards, flags and infos at every one of 600 steps, with
    every random stream on (domain randomisation, held disturbance noise, sensor noise)."""
    scen = noisy(name)
    runs = []
    for seed in (11, 11, 12):
        env = U.parallel_env(scen)
        first = env.reset(seed=seed)
        runs.append(_rollout(env, 600, first_obs=first))
    assert len(runs[0]) == 601
    assert_equal_tree(runs[0], runs[1])
    # a different seed differs at reset and all the way along
    o_a, o_c = runs[0][0][0], runs[2][0][0]
    assert not np.array_equal(o_a["follower_0"], o_c["follower_0"])
    last_a, last_c = runs[0][-1][0], runs[2][-1][0]
    assert all(not np.array_equal(last_a[k], last_c[k]) for k in last_a)
    # reset(seed=s) on a used env replays the episode; reset() continues the stream
    env = U.parallel_env(scen)
    env.reset(seed=11)
    _rollout(env, 20)
    again = env.reset(seed=11)
    assert_equal_tree(again, runs[0][0])
    nxt = env.reset()
    assert not np.array_equal(nxt[0]["follower_0"], again[0]["follower_0"])


def test_unseeded_envs_differ():
    """The RNG is created in reset(), so independent unseeded envs do not replay each other."""
    o1, _ = U.parallel_env("paper2022").reset()
    o2, _ = U.parallel_env("paper2022").reset()
    assert not np.array_equal(o1["follower_0"], o2["follower_0"])
    # vectorising wrappers clone envs before the first reset (supersuit uses cloudpickle)
    import copy

    proto = U.parallel_env("randomized")
    c1, c2 = copy.deepcopy(proto), pickle.loads(pickle.dumps(proto))
    o1, _ = c1.reset()
    o2, _ = c2.reset()
    assert not np.array_equal(o1["follower_0"], o2["follower_0"])
