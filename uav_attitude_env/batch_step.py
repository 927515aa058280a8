"""The result of one batched step (:meth:`BatchedCoopAttitude.step
<uav_attitude_env.batched.BatchedCoopAttitude.step>`): arrays over ``(B, N, ...)``."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.task import DEFAULT_TASK, Task, term_info

__all__ = ["BatchStep"]


@dataclass(eq=False)
class BatchStep:
    """Result of :meth:`BatchedCoopAttitude.step` for B environments of N followers.

    Attributes:
        obs: ``(B, N, D)`` float32 observations to act on next; for environments that
            were auto-reset this step (``done``) the first observation of their new episode.
        reward: ``(B, N)`` per-agent rewards of the step.
        team_reward: ``(B,)`` sum over agents (the centralised reward).
        terminated: ``(B,)`` divergence (non-finite state or ``|ω| > max_rate``).
        truncated: ``(B,)`` time limit reached (``scenario.num_steps`` steps).
        final_obs: ``(B, N, D)`` float32 observation at the end of the step, before any
            auto-reset (equal to ``obs`` where not ``done``).
        attitude: ``(B, N, 4)`` true attitude at the end of the step (before auto-reset).
        angular_velocity: ``(B, N, 3)`` body rates, rad/s, same time.
        torque: ``(B, N, 3)`` applied (clipped) torque, body frame, N·m.
        saturated: ``(B, N)`` a torque axis was clipped.
        disturbance: ``(B, N, 3)`` true ``d_i(t_k)``, N·m (step start).
        lumped_disturbance: ``(B, N, 3)`` exact ``ΔM_i(t_k)``, N·m (docs/spec.md §B.5).
        terms: ``(B, N, K)`` the unweighted values of the task's per-step reward terms
            (columns in ``task.step_terms`` order); ``cost`` in release 0.2.
        attitude_error_deg: ``(B, N)`` error angle to the leader at the step end, deg.
        t: ``(B,)`` time at the step end, s.
        divergence: ``(B,)`` the divergence term ``π²·(horizon − t_k)`` (0 unless diverged).
        active: ``(B,)`` environments that were advanced (all unless ``step(mask=...)``).
        leader_attitude: ``(B, 4)`` leader attitude at the step end.
        link_age: ``(B, N, N+1)`` steps since the packet in use on each in-link was sent
            (``[..., 0]`` the leader link), −1 where there is none; ``None`` with perfect
            information (docs/communication.md).
    """

    obs: NDArray[np.float32]
    reward: NDArray[np.float64]
    team_reward: NDArray[np.float64]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    final_obs: NDArray[np.float32]
    attitude: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    torque: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    disturbance: NDArray[np.float64]
    lumped_disturbance: NDArray[np.float64]
    terms: NDArray[np.float64]
    attitude_error_deg: NDArray[np.float64]
    t: NDArray[np.float64]
    divergence: NDArray[np.float64]
    active: NDArray[np.bool_]
    leader_attitude: NDArray[np.float64]
    task: Task = DEFAULT_TASK
    link_age: NDArray[np.int64] | None = None

    @property
    def done(self) -> NDArray[np.bool_]:
        """``terminated | truncated``, ``(B,)``."""
        return self.terminated | self.truncated

    def term_info(self) -> dict[str, NDArray[np.float64]]:
        """``{"reward/<term>": (B, N)}``: the unweighted terms (the infos' ``reward/*``)."""
        return term_info(self.task, self.terms, self.divergence)

    @property
    def cost(self) -> NDArray[np.float64]:
        """Release 0.2's name of :attr:`terms` (``DeprecationWarning``)."""
        _renamed("cost", "terms")
        return self.terms

    def reward_info(self) -> dict[str, NDArray[np.float64]]:
        """Release 0.2's name of :meth:`term_info` (``DeprecationWarning``)."""
        _renamed("reward_info()", "term_info()")
        return self.term_info()


def _renamed(old: str, new: str) -> None:
    warnings.warn(f"BatchStep.{old} is renamed {new}", DeprecationWarning, stacklevel=3)
