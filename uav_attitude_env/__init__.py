"""uav-attitude-env: a benchmark for cooperative attitude control of multiple UAVs.

Entry points:

* :func:`parallel_env` – PettingZoo ParallelEnv (agents ``follower_0 … follower_{N-1}``).
* :func:`env` – the AEC form (PettingZoo's conversion plus the order-enforcing wrapper).
* :func:`raw_env` – the unwrapped parallel env class.
* Gymnasium ids ``uav_attitude_env/CoopAttitude-v0`` (and ``-TV``, ``-Randomized``,
  ``-Quadrotor``), a centralised single-agent form.
* :func:`make_scenario`, :func:`list_scenarios` – the named scenario table.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import gymnasium

from uav_attitude_env import (
    _jit_cache,  # noqa: F401  (before any kernel is defined)
    catalogue,  # registers the named scenarios (scenario.py's table)
)
from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.scenario import Scenario, list_scenarios, make_scenario

try:
    __version__ = version("uav-attitude-env")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.2.0"

__all__ = ["parallel_env", "env", "raw_env", "Scenario", "make_scenario", "list_scenarios",
           "CoopAttitudeParallelEnv", "GYM_IDS", "__version__"]

raw_env = CoopAttitudeParallelEnv


def parallel_env(scenario="paper2022", render_mode=None, **overrides) -> CoopAttitudeParallelEnv:
    """PettingZoo ParallelEnv for a named scenario (or a :class:`Scenario`) with overrides."""
    return CoopAttitudeParallelEnv(scenario, render_mode=render_mode, **overrides)


def env(scenario="paper2022", render_mode=None, **overrides):
    """AEC form: ``parallel_to_aec`` of :func:`parallel_env`, order-enforcing."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, render_mode=render_mode, **overrides))


#: Registered Gymnasium ids and the scenario each one uses (from
#: :data:`uav_attitude_env.catalogue.PUBLISHED`).
GYM_IDS = {f"uav_attitude_env/{name}-v0": scen for scen, name in catalogue.PUBLISHED.items()}

for _id, _scen in GYM_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id, entry_point="uav_attitude_env.gym_env:CoopAttitudeEnv",
            vector_entry_point="uav_attitude_env.vector_env:CoopAttitudeVectorEnv",
            kwargs={"scenario": _scen},
        )
