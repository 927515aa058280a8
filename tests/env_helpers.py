"""Helpers shared by the environment tests (test_env_api.py, test_env_behaviour.py)."""

from __future__ import annotations

import numpy as np

from uav_attitude_env.scenario import SensorNoise, make_scenario

REWARD_TERMS = {"attitude", "rate", "effort", "disagreement", "attitude_abs", "divergence"}
# flat, and the same at reset and at every step (TorchRL/BenchMARL build specs from reset)
STEP_INFO_KEYS = {"attitude", "angular_velocity", "torque", "attitude_error_deg", "disturbance",
                  "lumped_disturbance", "saturated", "t"} | {f"reward/{k}" for k in REWARD_TERMS}
RESET_INFO_KEYS = STEP_INFO_KEYS


def zeros(env):
    """Zero actions for every live agent."""
    return {a: np.zeros(3, np.float32) for a in env.agents}


def assert_equal_tree(a, b, path="root"):
    """``a`` and ``b`` are equal to the bit (dicts, sequences, arrays, scalars)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            assert_equal_tree(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_equal_tree(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b), path  # bit-exact
    else:
        assert a == b and type(a) is type(b), path


def noisy(name):
    """Scenario ``name`` with disturbance noise and sensor noise on."""
    s = make_scenario(name)
    d = s.disturbance
    from uav_attitude_env.disturbances import DisturbanceModel

    dist = DisturbanceModel(**{**d.to_dict(), "noise_std": 0.05})
    return s.replace(disturbance=dist, sensor_noise=SensorNoise(0.005, 0.002))
