"""Scoring policies: the suite runner and the leaderboard.

* :mod:`~uav_attitude_env.evaluation.runner` – :func:`evaluate` any policy on a suite
  (parallel, any backend), with bootstrap CIs, into a strict-JSON result file.
* :mod:`~uav_attitude_env.evaluation.scoring` – result verification, the ranking and every
  score (the one definition).
* :mod:`~uav_attitude_env.evaluation.leaderboard` – scores → Markdown, an HTML page, plots.
* :mod:`~uav_attitude_env.evaluation.gain_sweep` – the expert's gain sweep (Pareto front).

What they use lives below them: the metrics in :mod:`uav_attitude_env.metrics`, the
versioned suites, seed splits and the test-seed guard in :mod:`uav_attitude_env.suites`.
"""

from __future__ import annotations

__all__ = ["evaluate", "write_result"]


def __getattr__(name: str):
    # the runner imports the rollout machinery; keep `import uav_attitude_env.evaluation` light
    if name in __all__:
        from uav_attitude_env.evaluation import runner

        return getattr(runner, name)
    raise AttributeError(name)
