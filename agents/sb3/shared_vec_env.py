"""SB3 ``VecEnv`` for parameter sharing: B environments × N followers as B·N slots.

Slot ``s = b·N + i`` is follower ``i`` of environment ``b``; all slots share one policy.
Observations ``(B·N, 21)`` float32, actions ``(B·N, 3)`` in the env's action mode
(default: fractions of the per-axis torque limit), rewards ``(B·N,)`` per agent. It is a
thin shell over :class:`uav_attitude_env.batched.BatchedCoopAttitude`, so one ``step_wait``
advances all B environments in one array call, and env ``b`` reproduces a single
:class:`~uav_attitude_env.env.CoopAttitudeParallelEnv` reset with the same seed bit for bit.

End of episode (SB3 conventions). When environment ``b`` ends, all its N slots report
``done`` and carry ``info["terminal_observation"]`` (that follower's last observation) and
``info["TimeLimit.truncated"]`` (True for a time-limit end that was not a divergence), so
SB3 bootstraps the value on truncation. The environment is reset in the same step and the
returned observation is the first of the new episode.

Seeding. :meth:`SharedPolicyVecEnv.seed` gives environment ``b`` the seed ``seed + b`` and
stores it in ``VecEnv._seeds`` for each of its N slots; the next :meth:`reset` uses the
seed of each environment's first slot (``_seeds[b·N]``), then clears the seeds (SB3's
semantics: seeds apply at the next reset only). ``PPO(..., seed=s)`` thus seeds env b with
``s + b``.

Example::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from uav_attitude_env.agents.sb3.shared_vec_env import SharedPolicyVecEnv

    venv = VecMonitor(SharedPolicyVecEnv("randomized", num_envs=64))
    PPO("MlpPolicy", venv, n_steps=64, seed=0).learn(100_000)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.scenario import Scenario

__all__ = ["SharedPolicyVecEnv"]


class SharedPolicyVecEnv(VecEnv):
    """Parameter-sharing SB3 vector env over B batched environments of N followers.

    Args:
        scenario: scenario name or :class:`Scenario` (a family if randomized).
        num_envs: B, the number of simulated environments (SB3 sees ``B·N`` slots).
        action_mode: ``"normalized"`` or ``"torque"`` (see the ParallelEnv manual).
        **overrides: scenario field overrides.

    Attributes:
        core: the :class:`~uav_attitude_env.batched.BatchedCoopAttitude` being stepped.
        num_batch_envs, num_followers: B and N (``num_envs = B·N`` is SB3's slot count).
    """

    def __init__(self, scenario: str | Scenario = "paper2022", num_envs: int = 1,
                 action_mode: str = "normalized", **overrides: Any) -> None:
        self.core = BatchedCoopAttitude(scenario, num_envs, action_mode, **overrides)
        self.num_batch_envs = self.core.num_envs
        self.num_followers = self.core.num_followers
        self._actions: NDArray | None = None
        super().__init__(self.num_batch_envs * self.num_followers,
                         self.core.single_observation_space, self.core.single_action_space)

    # ------------------------------------------------------------------ seeding
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed env ``b`` with ``seed + b`` at the next reset (all its slots carry it)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        N = self.num_followers
        self._seeds = [int(seed) + s // N for s in range(self.num_envs)]
        return self._seeds

    def _env_seeds(self) -> list[int | None]:
        N = self.num_followers
        return [self._seeds[b * N] for b in range(self.num_batch_envs)]

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> NDArray[np.float32]:
        if any(self._options):
            raise ValueError("SharedPolicyVecEnv.reset: reset options are not supported "
                             f"(got {[o for o in self._options if o][:1]})")
        obs, _ = self.core.reset(seed=self._env_seeds())
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: NDArray) -> None:
        self._actions = actions

    def _batch_actions(self, actions: Any) -> Any:
        B, N, A = self.num_batch_envs, self.num_followers, self.core.single_action_space.shape[0]
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            return actions
        if a.shape == (B * N, A):
            return a.reshape(B, N, A)
        if a.ndim == 2 and a.shape[0] == B * N:
            raise ValueError(f"actions: slot 0 (env 0, agent 'follower_0'): expected shape "
                             f"({A},), got ({a.shape[1]},) (batch shape {a.shape}, expected "
                             f"{(B * N, A)})")
        if a.ndim == 2 and a.shape[1] == A:
            s = min(a.shape[0], B * N)
            raise ValueError(f"actions: slot {s} (env {s // N}, agent 'follower_{s % N}'): "
                             f"{'missing' if a.shape[0] < B * N else 'unexpected'} action "
                             f"(got {a.shape[0]} slots, expected {B * N})")
        raise ValueError(f"actions: expected shape {(B * N, A)}, got {a.shape}")

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions, self._actions = self._actions, None
        r = self.core.step(self._batch_actions(actions))
        B, N = self.num_batch_envs, self.num_followers
        obs = r.obs.reshape(B * N, -1)
        rewards = r.reward.reshape(-1).astype(np.float32)
        done = r.done
        dones = np.repeat(done, N)
        infos: list[dict[str, Any]] = [{} for _ in range(B * N)]
        for b in np.flatnonzero(done):
            tl = bool(r.truncated[b] and not r.terminated[b])
            for i in range(N):
                infos[b * N + i] = {"terminal_observation": r.final_obs[b, i].copy(),
                                    "TimeLimit.truncated": tl}
        return obs, rewards, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of the shared batched core, once per requested slot."""
        return [getattr(self.core, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the shared core (the same for every slot)."""
        setattr(self.core, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call a method of the shared core once; the result is repeated per slot."""
        out = getattr(self.core, method_name)(*method_args, **method_kwargs)
        return [out] * len(list(self._get_indices(indices)))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs
