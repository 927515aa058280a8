"""Roll a policy out and record trajectories: the project's one rollout loop.

:func:`rollout_batched` runs one episode per seed, all seeds in one batched env
(:class:`~uav_attitude_env.batched.BatchedCoopAttitude`), with any
:class:`~uav_attitude_env.policy.Policy`; :func:`run_episode` is the same loop with one
seed. Evaluation, data generation and the reproduction all use them. Torques (N·m) are
turned into env actions by :func:`~uav_attitude_env.policy.torques_to_actions`, so a
batch of B episodes equals B single-env episodes bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.batched import BatchedCoopAttitude, batch_seeds
from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.policy import Policy, torques_to_actions
from uav_attitude_env.scenario import Scenario

__all__ = ["Trajectory", "run_episode", "rollout_batched", "RECORDABLE", "plot_trajectory"]

#: per-step quantities a rollout can record (Trajectory field names)
RECORDABLE = ("attitude", "angular_velocity", "attitude_error_deg", "observations",
              "leader_attitude", "actions", "torque", "rewards", "lumped_disturbance",
              "disturbance", "saturated", "terms", "internals")
#: state-like records have T+1 rows (the first at t = 0)
_STATE_LIKE = ("attitude", "angular_velocity", "attitude_error_deg", "observations",
               "leader_attitude")


@dataclass
class Trajectory:
    """One episode, T control steps, N followers. Times in s, angles in deg, torques N·m.

    ``t``, ``attitude``, ``angular_velocity``, ``attitude_error_deg``, ``observations``
    and ``leader_attitude`` have T+1 rows (including the initial state); per-step
    quantities (``actions``, ``torque``, ``rewards``, ``lumped_disturbance``,
    ``disturbance``, ``saturated``, ``terms``, ``internals``) have T rows. Fields
    that were not recorded are None (``terms``/``internals``: empty).
    """

    seed: int | None
    scenario: Scenario
    t: NDArray
    terminated: bool
    truncated: bool
    attitude: NDArray | None = None  # (T+1, N, 4)
    angular_velocity: NDArray | None = None  # (T+1, N, 3)
    attitude_error_deg: NDArray | None = None  # (T+1, N)
    observations: NDArray | None = None  # (T+1, N, D) float32
    leader_attitude: NDArray | None = None  # (T+1, 4)
    actions: NDArray | None = None  # (T, N, 3) env actions as passed to step
    torque: NDArray | None = None  # (T, N, 3) applied
    rewards: NDArray | None = None  # (T, N)
    lumped_disturbance: NDArray | None = None  # (T, N, 3)
    disturbance: NDArray | None = None  # (T, N, 3)
    saturated: NDArray | None = None  # (T, N) bool
    terms: dict[str, NDArray] = field(default_factory=dict)  # reward-term name -> (T, N)
    internals: dict[str, NDArray] = field(default_factory=dict)  # name -> (T, N, ...)

    @property
    def num_steps(self) -> int:
        return int(len(self.t) - 1)

    @property
    def dt(self) -> float:
        return self.scenario.control_dt

    @property
    def returns(self) -> NDArray:
        """``(N,)`` undiscounted per-agent returns (needs ``rewards``)."""
        return self.rewards.sum(axis=0)


def rollout_batched(
    scenario: str | Scenario | BatchedCoopAttitude,
    policy: Policy,
    seeds: Sequence[int | None] | int,
    num_envs: int | None = None,
    max_steps: int | None = None,
    record: Sequence[str] = RECORDABLE,
    options: dict | None = None,
    internals: Sequence[str] | None = None,
    **overrides: Any,
) -> list[Trajectory]:
    """Roll out ``policy`` for one episode per seed, all in one batch.

    Args:
        scenario: scenario name / :class:`Scenario` (with ``overrides``), or a
            :class:`BatchedCoopAttitude` (its ``num_envs`` must equal ``len(seeds)``).
        policy: any :class:`Policy`; it is reset with the episodes' nominal models and seeds.
        seeds: one seed per episode, or an int ``s`` with ``num_envs`` (seeds ``s + b``).
        num_envs: B when ``seeds`` is an int.
        max_steps: stop after this many steps (not counted as truncation).
        record: names from :data:`RECORDABLE` to keep (memory ``T·B·…``).
        options: reset options of the batch (``(B, N, 4)`` attitudes …).
        internals: with ``"internals"`` recorded, keep only these of the policy's
            :meth:`~uav_attitude_env.policy.Policy.internals_batch` (default: all).

    Returns:
        One :class:`Trajectory` per seed, in order.
    """
    if isinstance(seeds, (int, np.integer)):
        if num_envs is None:
            raise ValueError("rollout_batched: num_envs is required when seeds is an int")
        seed_list = batch_seeds(int(seeds), num_envs)
    else:
        seed_list = batch_seeds(list(seeds), len(list(seeds)))
    B = len(seed_list)
    if isinstance(scenario, BatchedCoopAttitude):
        env = scenario
        if env.num_envs != B:
            raise ValueError(f"rollout_batched: env has {env.num_envs} envs for {B} seeds")
    else:
        env = BatchedCoopAttitude(scenario, B, autoreset=False, **overrides)
    obs, info = env.reset(seed=seed_list, options=options)
    return _loop(env, policy, seed_list, obs, info, max_steps, record, internals)


def run_episode(
    env: CoopAttitudeParallelEnv | str | Scenario,
    policy: Policy,
    seed: int | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
    record: Sequence[str] = RECORDABLE,
    internals: Sequence[str] | None = None,
    **overrides: Any,
) -> Trajectory:
    """Roll out ``policy`` (torques in N·m) for one episode: :func:`rollout_batched` with B = 1.

    Args:
        env: an env (it is reset with ``seed``/``options`` and stepped to the end of the
            episode), or a scenario name / :class:`Scenario` (with ``overrides``).
        policy: any :class:`Policy`; it is reset with ``seed`` and the episode's nominal model.
        seed: reset seed of the environment (and the policy).
        options: reset options (initial state override, ``(N, 4)`` / ``(N, 3)``).
        max_steps: stop early after this many steps (not counted as truncation).
        record, internals: see :func:`rollout_batched`.
    """
    if not isinstance(env, CoopAttitudeParallelEnv):
        env = CoopAttitudeParallelEnv(env, **overrides)
    obs_d, _ = env.reset(seed=seed, options=options)
    obs = np.stack([obs_d[a] for a in env.possible_agents])[None]
    return _loop(env.core, policy, [seed], obs, env.core.state_info(), max_steps, record,
                 internals)[0]


#: record name -> the :class:`~uav_attitude_env.batch_step.BatchStep` field it is read from
_STEP_FIELD = {"attitude": "attitude", "angular_velocity": "angular_velocity",
               "attitude_error_deg": "attitude_error_deg", "observations": "final_obs",
               "torque": "torque", "rewards": "reward",
               "lumped_disturbance": "lumped_disturbance", "disturbance": "disturbance",
               "saturated": "saturated", "leader_attitude": "leader_attitude"}


class _Series:
    """Rows ``(B, ...)`` of one recorded quantity, written in place into one array of
    ``rows`` rows allocated at the first write (what ``np.stack`` of per-step copies
    gives, without the copies: same shape, dtype promoted as ``np.stack`` promotes)."""

    __slots__ = ("name", "rows", "buf", "count")

    def __init__(self, name: str, rows: int) -> None:
        self.name, self.rows, self.buf, self.count = name, rows, None, 0

    def put(self, k: int, value: Any) -> None:
        v = np.asarray(value)
        buf = self.buf
        if buf is None:
            buf = self.buf = np.empty((self.rows,) + v.shape, dtype=v.dtype)
        elif v.shape != buf.shape[1:]:
            raise ValueError(f"{self.name}: rows of shape {v.shape} after {buf.shape[1:]}")
        elif v.dtype != buf.dtype and np.result_type(buf.dtype, v.dtype) != buf.dtype:
            buf = self.buf = buf.astype(np.result_type(buf.dtype, v.dtype))
        buf[k] = v
        self.count += 1


def _loop(env: BatchedCoopAttitude, policy: Policy, seeds: list[int | None], obs: NDArray,
          info: dict[str, NDArray], max_steps: int | None, record: Sequence[str],
          internals: Sequence[str] | None = None) -> list[Trajectory]:
    bad = set(record) - set(RECORDABLE)
    if bad:
        raise ValueError(f"record: unknown name(s) {sorted(bad)}; valid are {list(RECORDABLE)}")
    if not isinstance(policy, Policy):
        raise TypeError(f"policy: expected a uav_attitude_env.policy.Policy, got "
                        f"{type(policy).__name__}")
    B = env.num_envs
    scenarios = list(env.scenarios)
    policy.reset_batch(env.nominal_models(), seeds)
    steps = env.family.num_steps if max_steps is None else min(max_steps, env.family.num_steps)
    lim = env.torque_limits[:, None, :]
    mode = env.action_mode
    length = np.zeros(B, dtype=np.int64)
    term = np.zeros(B, dtype=bool)
    trunc = np.zeros(B, dtype=bool)
    live = np.ones(B, dtype=bool)
    rec = set(record)
    # state-like rows k = 0..T (row 0 the reset state), per-step rows k = 0..T-1
    series = {k: _Series(k, steps + 1 if k in _STATE_LIKE else steps)
              for k in RECORDABLE if k in rec and k not in ("terms", "internals")}
    first = {"attitude": info["attitude"], "angular_velocity": info["angular_velocity"],
             "attitude_error_deg": info["attitude_error_deg"], "observations": obs,
             "leader_attitude": info["leader_attitude"]}
    for k, sr in series.items():
        if k in _STATE_LIKE:
            sr.put(0, first[k])
    # (series, BatchStep field, row offset) written after every step
    writes = [(sr, _STEP_FIELD[k], 1 if k in _STATE_LIKE else 0)
              for k, sr in series.items() if k != "actions"]
    act_series = series.get("actions")
    want_terms, want_ints = "terms" in rec, "internals" in rec
    keep = None if internals is None else set(internals)
    terms: dict[str, _Series] = {}
    ints: dict[str, _Series] = {}
    msg_bound = env.family.communication.message_bound
    everyone = True  # no episode has ended yet (the common case: no masks needed)
    n = 0
    for n in range(steps):
        u = np.asarray(policy.act_batch(obs), dtype=np.float64)
        if want_ints:
            for k, v in policy.internals_batch().items():
                if keep is None or k in keep:
                    (ints.get(k) or ints.setdefault(k, _Series(f"internals[{k!r}]", steps))
                     ).put(n, v)
        act = torques_to_actions(u, lim, mode, env.message_dim, msg_bound)
        r = env.step(act, mask=None if everyone else live)
        if everyone:
            length += 1
            term |= r.terminated
            trunc |= r.truncated
        else:
            length[live] += 1
            term |= r.terminated & live
            trunc |= r.truncated & live
        if act_series is not None:
            act_series.put(n, act)
        if n:  # the env's fields keep their shapes and dtypes: plain row writes
            for sr, fld, off in writes:
                sr.buf[n + off] = getattr(r, fld)
        else:
            for sr, fld, off in writes:
                sr.put(off, getattr(r, fld))
        if want_terms:
            for k, v in r.term_info().items():
                name = k.split("/", 1)[1]
                (terms.get(name) or terms.setdefault(name, _Series(f"terms[{name!r}]",
                                                                   steps))).put(n, v)
        done = r.terminated | r.truncated
        if done.any():
            live &= ~done
            everyone = False
            if not live.any():
                break
        obs = r.obs
    ran = n + 1 if steps else 0
    for sr in (*terms.values(), *ints.values()):
        if sr.count != ran:
            raise ValueError(f"{sr.name}: given at {sr.count} of {ran} steps")
    stacked = {k: sr.buf for k, sr in series.items() if sr.buf is not None}
    terms_s = {k: sr.buf for k, sr in terms.items()}
    ints_s = {k: sr.buf for k, sr in ints.items()}
    out = []
    for b, seed in enumerate(seeds):
        T = int(length[b])
        sc = scenarios[b]
        kw = {k: v[:T + 1, b] if k in _STATE_LIKE else v[:T, b] for k, v in stacked.items()}
        if "observations" in kw:
            kw["observations"] = kw["observations"].astype(np.float32)
        if "actions" in kw:
            kw["actions"] = kw["actions"].astype(np.float32)
        out.append(Trajectory(
            seed=seed, scenario=sc, t=np.arange(T + 1) * sc.control_dt,
            terminated=bool(term[b]), truncated=bool(trunc[b]),
            terms={k: v[:T, b] for k, v in terms_s.items()},
            internals={k: v[:T, b] for k, v in ints_s.items()}, **kw))
    return out


def plot_trajectory(traj: Trajectory, path: str | Path, title: str = "") -> Path:
    """Save a PNG with attitude error, rate error and torque of every follower."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uav_attitude_env.task import OBS_SLICES

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    n = traj.attitude.shape[1]
    rate_err = traj.observations[:, :, OBS_SLICES["rate_error"]]
    for i in range(n):
        axs[0].semilogy(traj.t, np.maximum(traj.attitude_error_deg[:, i], 1e-6),
                        label=f"follower_{i}")
        axs[1].plot(traj.t, np.linalg.norm(rate_err[:, i], axis=-1))
        axs[2].plot(traj.t[1:], np.linalg.norm(traj.torque[:, i], axis=-1))
    axs[0].set_ylabel("attitude error [deg]")
    axs[1].set_ylabel("‖ω̃‖ [rad/s]")
    axs[2].set_ylabel("‖u‖ [N·m]")
    axs[2].set_xlabel("t [s]")
    axs[0].legend(fontsize=7)
    axs[0].set_title(title or f"{traj.scenario.name}, seed {traj.seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
