"""Evaluation: per-episode metrics, the versioned scenario suite, the runner and the leaderboard.

* :mod:`~uav_attitude_env.evaluation.metrics` – metrics with formulas and units.
* :mod:`~uav_attitude_env.evaluation.suite` – suite ``v1``, train/test seeds, the
  test-seed guard (:func:`training_context`) and the suite hash.
* :mod:`~uav_attitude_env.evaluation.runner` – :func:`evaluate` any policy, in parallel.
* :mod:`~uav_attitude_env.evaluation.leaderboard` – Markdown/HTML leaderboard.
"""

from __future__ import annotations

from uav_attitude_env.evaluation.metrics import METRIC_INFO, episode_metrics
from uav_attitude_env.evaluation.suite import (
    SUITES,
    Suite,
    SuiteEntry,
    TestSeedAccessError,
    get_suite,
    in_training_context,
    training_context,
)

__all__ = [
    "METRIC_INFO",
    "episode_metrics",
    "SUITES",
    "Suite",
    "SuiteEntry",
    "TestSeedAccessError",
    "get_suite",
    "training_context",
    "in_training_context",
    "evaluate",
]


def __getattr__(name: str):
    # the runner imports the rollout machinery; keep `import evaluation` light
    if name == "evaluate":
        from uav_attitude_env.evaluation.runner import evaluate

        return evaluate
    raise AttributeError(name)
