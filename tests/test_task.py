"""The task definition is the one place for observations and reward terms: a modified task
with a new reward term and a new observation entry runs in every env form, and the docs
tables are generated from the definition."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import uav_attitude_env as U
from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.task import (
    DEFAULT_TASK,
    OBS_SLICES,
    REWARD_TERMS,
    ObsEntry,
    RewardTerm,
    RewardWeights,
    Task,
    markdown_tables,
)


def _spin(ctx):
    """‖ω_i‖², rad²/s²: a new cost on the true body rate."""
    return np.sum(ctx.angular_velocity**2, axis=-1)


def _time_to_go(ctx):
    """A new observation entry: ‖ω_i‖ as one number per follower."""
    return np.linalg.norm(ctx.angular_velocity, axis=-1, keepdims=True)


SPIN = RewardTerm("spin", 0.5, "`‖ω_i‖²`", "rad²/s²", compute=_spin)
RATE_NORM = ObsEntry("rate_norm", 1, "`‖ω_i‖`", "body", "rad/s", "rate", compute=_time_to_go)
TASK = DEFAULT_TASK.extend(observation=(RATE_NORM,), reward_terms=(SPIN,))


def test_a_new_reward_term_and_observation_entry_run_everywhere():
    base = U.parallel_env("paper2022")
    env = U.parallel_env("paper2022", task=TASK)
    assert env.observation_space("follower_0").shape == (22,)
    obs0, inf0 = base.reset(seed=3)
    obs, inf = env.reset(seed=3)
    assert "reward/spin" in inf["follower_0"]  # the same keys at reset ...
    for a in env.agents:
        np.testing.assert_array_equal(obs[a][:21], obs0[a])
        assert obs[a][21] == pytest.approx(np.linalg.norm(inf[a]["angular_velocity"]), rel=1e-6)
    acts = {a: np.full(3, 0.2, np.float32) for a in env.agents}
    o0, r0, *_ = base.step(acts)
    o, r, _, _, inf = env.step(acts)
    for a in env.agents:
        w2 = float(np.sum(inf[a]["angular_velocity"] ** 2))
        assert inf[a]["reward/spin"] == pytest.approx(w2, rel=1e-12)  # ... and at every step
        # the term enters the reward with its weight: r = r_default − dt·w·spin
        assert r[a] == pytest.approx(r0[a] - 0.01 * 0.5 * w2, rel=1e-12)
        np.testing.assert_array_equal(o[a][:21], o0[a])
    # the batched form and the Gymnasium forms take the same task
    core = BatchedCoopAttitude("paper2022", 2, task=TASK)
    core.reset(seed=3)
    res = core.step(np.full((2, 4, 3), 0.2, np.float32))
    assert res.obs.shape == (2, 4, 22) and "reward/spin" in res.term_info()
    np.testing.assert_allclose(res.reward[0], [r[a] for a in env.possible_agents], rtol=1e-12)


def test_tasks_are_validated():
    with pytest.raises(ValueError, match="duplicate reward term"):
        Task(DEFAULT_TASK.observation, DEFAULT_TASK.reward_terms + (DEFAULT_TASK.reward_terms[0],))
    with pytest.raises(ValueError, match="needs a compute function"):
        DEFAULT_TASK.extend(reward_terms=(RewardTerm("x", 1.0, "", ""),))
    bad = Task(DEFAULT_TASK.observation[1:], DEFAULT_TASK.reward_terms)
    with pytest.raises(ValueError, match="must start with DEFAULT_TASK's compiled entries"):
        U.parallel_env("paper2022", task=bad)
    with pytest.raises(TypeError, match="expected a uav_attitude_env.task.Task"):
        U.parallel_env("paper2022", task="default")


def test_weights_derive_from_the_task_definition():
    assert tuple(f for f in RewardWeights.__dataclass_fields__) == REWARD_TERMS
    assert RewardWeights().attitude_abs == 0.0  # off by default: the benchmark reward
    with pytest.raises(ValueError, match="reward_weights.rate: must be finite"):
        RewardWeights(rate=float("nan"))
    env = U.parallel_env("paper2022", reward_weights={"attitude_abs": 2.0})
    assert env.family.reward_weights.attitude_abs == 2.0


def test_manual_tables_come_from_the_definition():
    tables = markdown_tables()
    env_doc = U.CoopAttitudeParallelEnv.__doc__
    assert tables["observation"] in env_doc and tables["reward"] in env_doc
    docs = (Path(__file__).parent.parent / "docs" / "environment.md").read_text()
    for name in OBS_SLICES:
        assert f"`{name}`" in docs, name
    for t in REWARD_TERMS:
        assert f"`{t}`" in docs, t


def test_observation_clipping_matches_numpy():
    """``clip32_row`` (every env form's float32 observations): the float32 value clipped
    to ``±hi``, NaN → 0, ±inf and float64 values past float32's range → ±hi, checked
    against NumPy's clip on the same rows."""
    from uav_attitude_env.task import clip32_row

    rng = np.random.default_rng(3)
    hi = rng.uniform(0.5, 4.0, 64).astype(np.float32)
    hi[:4] = np.float32(np.finfo(np.float32).max)
    o = rng.normal(scale=3.0, size=64)
    o[4:14] = [np.nan, np.inf, -np.inf, 1e300, -1e300, -0.0, 0.0, hi[11], -hi[12], 5e-324]
    o[:4] = [np.inf, -np.inf, 1e39, np.nan]
    got = np.empty(64, np.float32)
    clip32_row(o, hi, got)
    with np.errstate(over="ignore"):
        want = np.clip(o.astype(np.float32), -hi, hi)
    want[np.isnan(o)] = 0.0
    np.testing.assert_array_equal(got, want)
    assert np.signbit(got[9]) and not np.signbit(got[10])  # -0.0 and 0.0 kept
    assert got[5] == hi[5] and got[6] == -hi[6] and got[4] == 0.0
