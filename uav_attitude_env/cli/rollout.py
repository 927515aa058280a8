"""``uav-attitude rollout``: one episode of a policy, with a plot."""

from __future__ import annotations

import numpy as np

from uav_attitude_env.cli.args import guard, int_range, positive_float, writable_dir

PROG = "uav-attitude rollout"


def _cli(args) -> int:
    from uav_attitude_env.registry import resolve_policy
    from uav_attitude_env.rollout import plot_trajectory, run_episode
    from uav_attitude_env.scenario import make_scenario

    overrides = {"control_dt": args.dt} if args.dt else {}
    make_scenario(args.scenario, **overrides)  # bad scenario / dt: one line, before work
    policy = resolve_policy(args.policy)()
    out = writable_dir(PROG, args.out)
    traj = run_episode(args.scenario, policy, seed=args.seed, **overrides)
    png = plot_trajectory(traj, out / f"rollout_{args.scenario}_{args.policy}_seed{args.seed}.png")
    final = traj.attitude_error_deg[-1]
    print(f"{args.scenario} / {args.policy} / seed {args.seed}: {traj.num_steps} steps, "
          f"final attitude error [deg] = {np.array2string(final, precision=4)}")
    print(f"wrote {png}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("rollout", help="roll out one episode and write a plot")
    p.add_argument("--scenario", default="paper2022")
    p.add_argument("--policy", default="fntsmc",
                   help="registered policy name, module:attr or an exported agent directory")
    p.add_argument("--seed", type=int_range(0, 2**31 - 1), default=0)
    p.add_argument("--dt", type=positive_float, default=None, help="override control_dt (s)")
    p.add_argument("--out", default="out")
    p.set_defaults(func=guard(PROG, _cli))
