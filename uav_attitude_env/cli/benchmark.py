"""``uav-attitude benchmark``: print simulation speed (:mod:`uav_attitude_env.benchmark`)."""

from __future__ import annotations

import argparse
import os

import numpy as np

from uav_attitude_env.benchmark import (
    COMM_BENCH,
    Timing,
    bench_batched,
    bench_communication,
    bench_rollouts,
    bench_single,
)
from uav_attitude_env.cli.args import guard, int_list, int_range, positive_float
from uav_attitude_env.scenario import list_scenarios


def _fmt_rate(B: int, N: int, t: Timing) -> str:
    return f"{B * N / t.best / 1e6:6.2f}M ({B * N / t.median / 1e6:5.2f}M) [{B * N / t.cpu / 1e6:5.2f}M]"


def _cli(args: argparse.Namespace) -> int:
    import numba

    from uav_attitude_env.budget import check_benchmark

    # four timed columns per size (batched) or four timed kernels (single env)
    check_benchmark(args.seconds, args.repeats,
                    6 if args.communication else 4 * (len(args.sizes) if args.batched else 1))

    cores = ("one core, serial kernels" if not args.communication else
             "serial kernels, except the rows marked threaded")
    print(f"numpy {np.__version__}, numba {numba.__version__}; {cores}; "
          f"best (median) of {args.repeats} runs of ~{args.seconds:.2f} s")
    if args.communication:
        B = args.sizes[-1] if args.batched else 1024
        out = bench_communication(args.scenario, B, args.seconds, args.repeats)
        N = 4 if args.scenario == "paper2022" else None
        print(f"\n{args.scenario}: communication stage off vs on ({COMM_BENCH['communication']}), "
              "zero actions, off and on in alternating runs; best wall (median wall) "
              "[best CPU time]; on/off: the median of the runs' paired ratios of wall time")
        for tag in ("off", "on"):
            t = out[f"single {tag}"]
            print(f"  ParallelEnv.step, {tag:3s}       {t.best * 1e6:8.1f} µs/step "
                  f"({t.median * 1e6:.1f}) [{t.cpu * 1e6:.1f}]")
        on, off = out["single on"], out["single off"]
        print(f"  single env on/off: {out['single ratio']:.2f}x paired (best/best "
              f"{on.best / off.best:.2f}x, CPU {on.cpu / off.cpu:.2f}x)")
        n = N or 4
        th = out["threads"]
        for name, label in (("batched", "serial (threads=1, the default)"),
                            ("threaded", f"threaded (threads={th}, "
                                         f"{os.cpu_count()} cores here)")):
            print(f"  batched B={B}, {label}: wall [CPU time of all threads]")
            for tag in ("off", "on"):
                t = out[f"{name} {tag}"]
                print(f"    {tag:3s}  {_fmt_rate(B, n, t)} agent-steps/s")
            print(f"    on/off {out[f'{name} ratio']:.2f}x paired")
        return 0
    if not args.batched:
        out = bench_single(args.scenario, args.seconds, args.repeats)
        print(f"\n{args.scenario}, 4 followers, zero actions: best wall (median wall) "
              "[best CPU time]")
        t = out["parallel_env.step"]
        print(f"  ParallelEnv.step            {1 / t.best:10,.0f} steps/s   "
              f"{t.best * 1e6:7.1f} µs/step  ({t.median * 1e6:.1f}) [{t.cpu * 1e6:.1f}]")
        for name in ("simulator.step (B=1)", "RK4 kernel (4 bodies)", "numpy RK4 (4 bodies)"):
            t = out[name]
            print(f"  {name:26s}  {t.best * 1e6:9.2f} µs/step  ({t.median * 1e6:.2f}) "
                  f"[{t.cpu * 1e6:.2f}]")
        return 0
    sizes = list(args.sizes)
    rows = bench_batched(sizes, args.scenario, args.seconds, args.repeats, not args.no_expert)
    print(f"\n{args.scenario}, N = {rows[0]['N']}: agent-steps/s = B·N / (s per batched step), "
          "best wall (median wall) [best CPU time]")
    w = 29
    print(f"{'B':>6}  {'env, zero actions':>{w}}  {'env + expert':>{w}}  "
          f"{'numpy RK4 (physics only)':>{w}}  {'numba RK4 kernel':>{w}}  {'zero/numpy':>10}  "
          f"{'max|Δ| np-numba':>15}")
    for r in rows:
        B, N = r["B"], r["N"]
        exp = _fmt_rate(B, N, r["expert"]) if "expert" in r else "n/a"
        ratio = r["numpy"].cpu / r["zero"].cpu
        print(f"{B:>6}  {_fmt_rate(B, N, r['zero']):>{w}}  {exp:>{w}}  "
              f"{_fmt_rate(B, N, r['numpy']):>{w}}  {_fmt_rate(B, N, r['kernel']):>{w}}  "
              f"{ratio:>10.2f}  {r['max_diff']:>15.1e}")
    if args.rollouts:
        t = bench_rollouts(args.rollouts, args.scenario)
        print(f"\n{args.rollouts} fntsmc episodes of 500 steps: run_episode loop "
              f"{t['run_episode']:.2f} s, rollout_batched {t['rollout_batched']:.2f} s "
              f"(x{t['run_episode'] / t['rollout_batched']:.1f})")
    print("\n'env' columns are full batched env steps (validation, RK4 of followers and "
          "leader, observations,\nrewards, termination, auto-reset); 'numpy RK4' and "
          "'RK4 kernel' are the follower physics only;\nzero/numpy = env speed over numpy "
          "physics speed, both in CPU time.")
    return 0


def register(sub) -> None:
    """Add the ``benchmark`` sub-command."""
    p = sub.add_parser("benchmark", help="print simulation speed (single env, or --batched)")
    p.add_argument("--batched", action="store_true",
                   help="batched env: agent-steps/s for several batch sizes")
    p.add_argument("--sizes", type=int_list(1, 1_000_000), default=[1, 64, 1024, 8192],
                   help="batch sizes for --batched, e.g. 1,64,1024")
    p.add_argument("--scenario", default="paper2022", choices=list_scenarios())
    p.add_argument("--seconds", type=positive_float, default=0.5,
                   help="approx. seconds per timing run")
    p.add_argument("--repeats", type=int_range(1, 1000), default=3,
                   help="timing runs per configuration")
    p.add_argument("--communication", action="store_true",
                   help="time the single and batched env with the communication stage off "
                        "and on (50 ms delay, 10%% loss, 4-float messages)")
    p.add_argument("--no-expert", action="store_true", help="skip the expert-in-the-loop column")
    p.add_argument("--rollouts", type=int_range(0, 100_000), default=0, metavar="N",
                   help="with --batched: also time N expert episodes, run_episode vs "
                        "rollout_batched")
    p.set_defaults(func=guard("uav-attitude benchmark", _cli))
