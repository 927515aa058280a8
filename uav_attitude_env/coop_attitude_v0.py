"""Versioned PettingZoo shim: ``from uav_attitude_env import coop_attitude_v0``."""

from uav_attitude_env import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
