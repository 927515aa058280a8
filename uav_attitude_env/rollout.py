"""Run a policy for one episode and record the trajectory as arrays.

This is the single rollout loop of the project: reproduction, evaluation and data
generation all call :func:`run_episode`. The ``rollout`` CLI command runs the paper
scenario and writes a plot.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.env import CoopAttitudeParallelEnv
from uav_attitude_env.policy import Policy, torques_to_actions
from uav_attitude_env.scenario import Scenario

__all__ = ["Trajectory", "run_episode", "register"]


@dataclass
class Trajectory:
    """One episode, T control steps, N followers. Times in s, angles in deg, torques N·m.

    ``t``, ``attitude``, ``angular_velocity``, ``attitude_error_deg`` and ``observations``
    have T+1 rows (including the initial state); per-step quantities (``torque``,
    ``actions``, ``rewards``, ``lumped_disturbance``, ``disturbance``, ``saturated``,
    ``reward_terms``, ``internals``) have T rows.
    """

    seed: int | None
    scenario: Scenario
    t: NDArray
    attitude: NDArray  # (T+1, N, 4)
    angular_velocity: NDArray  # (T+1, N, 3)
    attitude_error_deg: NDArray  # (T+1, N)
    observations: NDArray  # (T+1, N, 21) float32
    actions: NDArray  # (T, N, 3) env actions as passed to step
    torque: NDArray  # (T, N, 3) applied
    rewards: NDArray  # (T, N)
    lumped_disturbance: NDArray  # (T, N, 3)
    disturbance: NDArray  # (T, N, 3)
    saturated: NDArray  # (T, N) bool
    reward_terms: dict[str, NDArray]  # name -> (T, N)
    terminated: bool
    truncated: bool
    leader_attitude: NDArray  # (T+1, 4)
    internals: dict[str, NDArray] = field(default_factory=dict)  # name -> (T, N, ...)

    @property
    def num_steps(self) -> int:
        return int(self.torque.shape[0])

    @property
    def dt(self) -> float:
        return self.scenario.control_dt


def run_episode(
    env: CoopAttitudeParallelEnv | str | Scenario,
    policy: Policy,
    seed: int | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
    **overrides: Any,
) -> Trajectory:
    """Roll out ``policy`` (torques in N·m) in ``env`` for one episode.

    Args:
        env: an env, or a scenario name / :class:`Scenario` (with ``overrides``).
        policy: any :class:`Policy`; it is reset with ``seed`` and the episode's nominal model.
        seed: reset seed of the environment (and the policy).
        options: reset options (initial state override).
        max_steps: stop early after this many steps (not counted as truncation).

    If the policy has an ``internals()`` method returning a dict of ``(N, ...)`` arrays
    (the expert's ``s_i``, ``σ_i``, ``ΔM̂_i``), they are recorded per step.
    """
    if not isinstance(env, CoopAttitudeParallelEnv):
        env = CoopAttitudeParallelEnv(env, **overrides)
    obs, infos = env.reset(seed=seed, options=options)
    policy.reset(seed=seed, nominal=env.nominal_model)
    agents = list(env.possible_agents)
    lim = env.scenario.torque_limit
    steps = env.scenario.num_steps if max_steps is None else min(max_steps, env.scenario.num_steps)
    n = len(agents)
    s = env._state
    att = [s.Q[0].copy()]
    rate = [s.W[0].copy()]
    qd = [s.Qd[0].copy()]
    err = [np.array([infos[a]["attitude_error_deg"] for a in agents])]
    obs_l = [np.stack([obs[a] for a in agents])]
    acts, torque, rew, lumped, dist, sat = [], [], [], [], [], []
    terms: dict[str, list] = {}
    internals: dict[str, list] = {}
    getint = getattr(policy, "internals", None)
    term = trunc = False
    for _ in range(steps):
        u = policy.act(obs)
        if callable(getint):
            for k, v in getint().items():
                internals.setdefault(k, []).append(np.array(v, copy=True))
        a = torques_to_actions(u, lim, env.action_mode)
        obs, r, te, tr, infos = env.step(a)
        acts.append(np.stack([a[x] for x in agents]))
        torque.append(np.stack([infos[x]["torque"] for x in agents]))
        rew.append([r[x] for x in agents])
        lumped.append(np.stack([infos[x]["lumped_disturbance"] for x in agents]))
        dist.append(np.stack([infos[x]["disturbance"] for x in agents]))
        sat.append([infos[x]["saturated"] for x in agents])
        for k in infos[agents[0]]["reward_terms"]:
            terms.setdefault(k, []).append([infos[x]["reward_terms"][k] for x in agents])
        s = env._state
        att.append(s.Q[0].copy())
        rate.append(s.W[0].copy())
        qd.append(s.Qd[0].copy())
        err.append(np.array([infos[x]["attitude_error_deg"] for x in agents]))
        obs_l.append(np.stack([obs[x] for x in agents]) if obs else np.full_like(obs_l[-1], np.nan))
        term, trunc = any(te.values()), any(tr.values())
        if term or trunc:
            break
    T = len(torque)
    return Trajectory(
        seed=seed,
        scenario=env.scenario,
        t=np.arange(T + 1) * env.scenario.control_dt,
        attitude=np.array(att),
        angular_velocity=np.array(rate),
        attitude_error_deg=np.array(err),
        observations=np.array(obs_l, dtype=np.float32),
        actions=np.array(acts, dtype=np.float32).reshape(T, n, 3),
        torque=np.array(torque).reshape(T, n, 3),
        rewards=np.array(rew, dtype=np.float64).reshape(T, n),
        lumped_disturbance=np.array(lumped).reshape(T, n, 3),
        disturbance=np.array(dist).reshape(T, n, 3),
        saturated=np.array(sat, dtype=bool).reshape(T, n),
        reward_terms={k: np.array(v) for k, v in terms.items()},
        terminated=bool(term),
        truncated=bool(trunc),
        leader_attitude=np.array(qd),
        internals={k: np.array(v) for k, v in internals.items()},
    )


def plot_trajectory(traj: Trajectory, path: str | Path, title: str = "") -> Path:
    """Save a PNG with attitude error, rate error and torque of every follower."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axs = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    n = traj.attitude.shape[1]
    rate_err = traj.observations[:, :, 4:7]
    for i in range(n):
        axs[0].semilogy(traj.t, np.maximum(traj.attitude_error_deg[:, i], 1e-6), label=f"follower_{i}")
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


def _cli(args) -> int:
    from uav_attitude_env.registry import make_policy

    policy = make_policy(args.policy)
    overrides = {"control_dt": args.dt} if args.dt else {}
    traj = run_episode(args.scenario, policy, seed=args.seed, **overrides)
    out = Path(args.out)
    png = plot_trajectory(traj, out / f"rollout_{args.scenario}_{args.policy}_seed{args.seed}.png")
    final = traj.attitude_error_deg[-1]
    print(f"{args.scenario} / {args.policy} / seed {args.seed}: {traj.num_steps} steps, "
          f"final attitude error [deg] = {np.array2string(final, precision=4)}")
    print(f"wrote {png}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("rollout", help="roll out one episode and write a plot")
    p.add_argument("--scenario", default="paper2022")
    p.add_argument("--policy", default="fntsmc", help="baseline name (see baselines.BASELINES)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dt", type=float, default=None, help="override control_dt (s)")
    p.add_argument("--out", default="out")
    p.set_defaults(func=_cli)
