"""``uav-attitude rollout``: one episode of a policy, with a plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _cli(args) -> int:
    from uav_attitude_env.registry import make_policy
    from uav_attitude_env.rollout import plot_trajectory, run_episode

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
    p.add_argument("--policy", default="fntsmc", help="registered policy name")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dt", type=float, default=None, help="override control_dt (s)")
    p.add_argument("--out", default="out")
    p.set_defaults(func=_cli)
