"""The rollout loop's recording: selected policy internals, and policies whose internals
change from step to step (the episodes themselves are checked against single-env runs in
tests/test_vector.py)."""

from __future__ import annotations

import numpy as np
import pytest

from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import rollout_batched


def test_internals_keeps_only_the_named_ones_with_the_same_values():
    seeds = [3, 4]
    full = rollout_batched("paper2022", make_policy("fntsmc"), seeds, max_steps=30,
                           record=("internals", "torque"))
    some = rollout_batched("paper2022", make_policy("fntsmc"), seeds, max_steps=30,
                           record=("internals", "torque"), internals=("dM_hat",))
    for a, b in zip(full, some):
        assert set(a.internals) >= {"dM_hat", "s", "sigma"}
        assert set(b.internals) == {"dM_hat"}
        assert b.internals["dM_hat"].shape == (30, 4, 3)
        np.testing.assert_array_equal(a.internals["dM_hat"], b.internals["dM_hat"])
        np.testing.assert_array_equal(a.torque, b.torque)


class _Flaky(Policy):
    """Zero torque; reports the internal 'late' from its third step on."""

    def reset_batch(self, nominals, seeds=None):
        self._k = 0

    def act_batch(self, obs):
        self._k += 1
        return np.zeros(obs.shape[:-1] + (3,))

    def internals_batch(self):
        n = self._k
        return {"late": np.full((1, 4), float(n))} if n >= 3 else {}


def test_an_internal_given_at_only_some_steps_is_refused_by_name():
    with pytest.raises(ValueError, match=r"internals\['late'\]: given at 8 of 10 steps"):
        rollout_batched("paper2022", _Flaky(), [0], max_steps=10, record=("internals",))
    # not recorded: no complaint
    tr = rollout_batched("paper2022", _Flaky(), [0], max_steps=10, record=("torque",))[0]
    assert tr.internals == {} and tr.torque.shape == (10, 4, 3)
