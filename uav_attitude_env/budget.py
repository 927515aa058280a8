"""Memory and time budgets on products of arguments, checked before anything is allocated.

Each argument of a command has its own bounds, but products of them (followers × horizon
in ``generate-data``, envs × followers in training and in the batched env, the seconds of
``benchmark``) can still ask for more memory or time than any machine has. Every such
place calls one function of this module first; it estimates the cost from the sizes alone
and raises ``ValueError`` naming the arguments when the estimate is over budget.

The estimates (docs/architecture.md, "Budgets") are upper bounds measured on this code:

* a batched env holds about :data:`ENV_BYTES_PER_FOLLOWER` bytes per (env, follower) —
  state, observer, observations, disturbance phases, step temporaries — plus
  :data:`ENV_BYTES_PER_LINK` per env and ordered follower pair (graph terms); measured
  peaks: 4.7 kB per (env, follower) at 4096 × 4, 7.5 kB at 64 × 64 (tracemalloc over
  construction, reset and three steps);
* a recorded rollout holds about :data:`RECORD_BYTES_PER_STEP` bytes per follower and
  control step plus :data:`RECORD_BYTES_PER_ENV_STEP` per env and step (observations,
  actions, rewards, states, internals; measured: 0.6 kB per follower-step at 32
  followers, 3.7 kB at 4 followers, for ``generate-data``);
* a simulated follower step takes at least :data:`SECONDS_PER_FOLLOWER_STEP` seconds of
  CPU (the batched kernels' best case), so ``work / that`` is a lower bound on the time.

The limits are :data:`MAX_MEMORY_BYTES` (8 GiB; environment variable
``UAV_ATTITUDE_MAX_MEMORY_GB`` overrides it) and :data:`MAX_SECONDS` (24 h;
``UAV_ATTITUDE_MAX_HOURS``).
"""

from __future__ import annotations

import math
import os

__all__ = ["MAX_MEMORY_BYTES", "MAX_SECONDS", "ENV_BYTES_PER_FOLLOWER", "RECORD_BYTES_PER_STEP",
           "SECONDS_PER_FOLLOWER_STEP", "ENV_BYTES_PER_LINK", "RECORD_BYTES_PER_ENV_STEP",
           "memory_limit", "time_limit", "env_bytes",
           "check_budget", "check_env_batch", "check_generate", "check_training",
           "check_benchmark"]

#: default memory budget, bytes
MAX_MEMORY_BYTES = 8 * 2**30
#: default time budget, seconds
MAX_SECONDS = 24 * 3600.0
#: bytes a batched env holds per (env, follower)
ENV_BYTES_PER_FOLLOWER = 6144
#: bytes a batched env holds per env and ordered pair of followers
ENV_BYTES_PER_LINK = 64
#: bytes a recorded rollout holds per follower and control step
RECORD_BYTES_PER_STEP = 1024
#: bytes a recorded rollout holds per env and control step (whatever the followers)
RECORD_BYTES_PER_ENV_STEP = 16384
#: CPU seconds per simulated follower step, best case (a lower bound on run time)
SECONDS_PER_FOLLOWER_STEP = 5e-8


def _env_float(name: str, default: float) -> float:
    text = os.environ.get(name)
    if text is None:
        return default
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{name}: expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name}: must be finite and > 0, got {text!r}")
    return v


def memory_limit() -> float:
    """The memory budget in bytes (``UAV_ATTITUDE_MAX_MEMORY_GB`` or 8 GiB)."""
    return _env_float("UAV_ATTITUDE_MAX_MEMORY_GB", MAX_MEMORY_BYTES / 2**30) * 2**30


def time_limit() -> float:
    """The time budget in seconds (``UAV_ATTITUDE_MAX_HOURS`` or 24 h)."""
    return _env_float("UAV_ATTITUDE_MAX_HOURS", MAX_SECONDS / 3600) * 3600


def env_bytes(num_envs: int, num_followers: int) -> float:
    """Estimated bytes of a batched env with ``num_envs`` × ``num_followers``."""
    B, N = float(num_envs), float(num_followers)
    return B * N * ENV_BYTES_PER_FOLLOWER + B * N * N * ENV_BYTES_PER_LINK


def _gib(x: float) -> str:
    return f"{x / 2**30:,.1f} GiB"


def check_budget(what: str, product: str, nbytes: float = 0.0, seconds: float = 0.0) -> None:
    """Raise ``ValueError`` if ``nbytes`` or ``seconds`` exceed the budget.

    Args:
        what: the command or constructor, e.g. ``"generate-data"``.
        product: the arguments and their values, e.g. ``"followers × steps = 1024 × 10^6"``.
        nbytes: estimated peak memory, bytes.
        seconds: estimated (lower bound of the) run time, s.
    """
    mem, tim = memory_limit(), time_limit()
    if nbytes > mem:
        raise ValueError(f"{what}: {product} needs about {_gib(nbytes)} of memory, more than "
                         f"the {_gib(mem)} budget (set UAV_ATTITUDE_MAX_MEMORY_GB to raise "
                         "it)")
    if seconds > tim:
        raise ValueError(f"{what}: {product} takes at least {seconds / 3600:,.1f} h, more "
                         f"than the {tim / 3600:,.1f} h budget (set UAV_ATTITUDE_MAX_HOURS "
                         "to raise it)")


def check_env_batch(num_envs: int, num_followers: int, what: str = "BatchedCoopAttitude"
                    ) -> None:
    """The batched env constructor's budget: ``num_envs × num_followers``."""
    check_budget(what, f"num_envs × num_followers = {num_envs} × {num_followers}",
                 env_bytes(num_envs, num_followers))


def check_generate(episodes: int, steps: int, num_followers: int, batch: int,
                   workers: int = 1) -> None:
    """``generate-data``: each worker records ``batch`` episodes of ``steps`` control steps
    and ``num_followers`` followers at once; all episodes must run in the time budget."""
    per_worker = env_bytes(batch, num_followers) + float(batch) * steps * (
        num_followers * RECORD_BYTES_PER_STEP + RECORD_BYTES_PER_ENV_STEP)
    check_budget("generate-data", f"workers × batch × followers × steps = {workers} × {batch} "
                 f"× {num_followers} × {steps}", workers * per_worker,
                 float(episodes) * steps * num_followers * SECONDS_PER_FOLLOWER_STEP)


def check_training(n_envs: int, num_followers: int, timesteps: int,
                   buffer_steps: int = 0) -> None:
    """Training: ``n_envs × num_followers`` env copies, plus a rollout or replay buffer of
    ``buffer_steps`` transitions per env (observations of every follower), for
    ``timesteps`` follower steps."""
    nbytes = env_bytes(n_envs, num_followers) + (
        float(buffer_steps) * n_envs * num_followers * RECORD_BYTES_PER_STEP)
    check_budget("train", f"n_envs × followers × buffer = {n_envs} × {num_followers} × "
                 f"{buffer_steps}", nbytes, float(timesteps) * SECONDS_PER_FOLLOWER_STEP)


def check_benchmark(seconds: float, repeats: int, runs: int) -> None:
    """``benchmark``: ``runs`` timed runs of ``seconds`` each, ``repeats`` times."""
    check_budget("benchmark", f"--seconds × --repeats × runs = {seconds} × {repeats} × {runs}",
                 seconds=float(seconds) * repeats * runs)
