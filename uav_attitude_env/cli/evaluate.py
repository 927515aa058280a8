"""``uav-attitude evaluate`` and ``uav-attitude leaderboard``.

Every argument is checked before any episode runs (the output path too); user errors are
one-line messages with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uav_attitude_env.cli.args import (
    existing_path,
    fail,
    guard,
    int_range,
    printable,
    writable_dir,
    writable_file,
)

EVAL = "uav-attitude evaluate"
BOARD = "uav-attitude leaderboard"
TIME = "uav-attitude time-suites"


def _evaluate(args: argparse.Namespace) -> int:
    from uav_attitude_env.evaluation.runner import evaluate, write_result
    from uav_attitude_env.suites import SUITES

    suite = SUITES[args.suite]
    if args.entries is not None:
        if not args.entries:
            fail(EVAL, "--entries: expected at least one entry name")
        bad = [e for e in args.entries if e not in suite.entry_names]
        if bad:
            fail(EVAL, f"--entries: unknown entr{'y' if len(bad) == 1 else 'ies'} {bad}; "
                       f"suite {suite.name!r} has {suite.entry_names}")
        if len(set(args.entries)) != len(args.entries):
            fail(EVAL, f"--entries: duplicate names in {args.entries}")
    if args.address is not None and args.backend != "ray":
        fail(EVAL, "--address needs --backend ray")
    if args.address is not None:  # a head that answers, before any work (ValueError: one line)
        from uav_attitude_env.ray_backend import check_address

        check_address(args.address)
    out = writable_file(EVAL, args.out)
    res = evaluate(args.policy, suite, split=args.split, workers=args.workers,
                   entries=args.entries, progress=not args.no_progress, batch=args.batch,
                   backend=args.backend, address=args.address, trust_pickle=args.trust_pickle)
    path = write_result(res, out)
    n, w = res["run"]["episodes"], res["run"]["wall_time_s"]
    print(f"{printable(res['policy']['policy_id'])}: {n} episodes in {w:.1f} s; wrote {path}")
    return 0


def _leaderboard(args: argparse.Namespace) -> int:
    from uav_attitude_env.evaluation.leaderboard import write_leaderboard
    from uav_attitude_env.metrics import METRIC_INFO

    if args.metric not in METRIC_INFO or METRIC_INFO[args.metric][1] != "lower":
        valid = sorted(k for k, v in METRIC_INFO.items() if v[1] == "lower")
        fail(BOARD, f"--metric: {args.metric!r} is not a lower-is-better metric; valid are {valid}")
    for p in args.results + (args.fronts or []):
        existing_path(BOARD, p, "results", "file")
    out = writable_dir(BOARD, args.out)
    paths = write_leaderboard([Path(p) for p in args.results], out, metric=args.metric,
                              plots=not args.no_plots, title=args.title, split=args.split,
                              fronts=[Path(p) for p in args.fronts or []])
    for line in paths.pop("set_apart"):
        print(f"{BOARD}: set apart {line}", file=sys.stderr)
    for k, p in paths.items():
        print(f"wrote {k}: {p}")
    return 0


def _suite_run(text: str) -> tuple[str, str]:
    """``SUITE:POLICY`` of ``time-suites --run``."""
    from uav_attitude_env.suites import SUITES

    suite, sep, policy = text.partition(":")
    if not sep or not policy or suite not in SUITES:
        raise argparse.ArgumentTypeError(
            f"expected SUITE:POLICY with SUITE in {sorted(SUITES)}, got {text!r}")
    return suite, policy


def _time_suites(args: argparse.Namespace) -> int:
    import resource
    import time

    from uav_attitude_env.evaluation.runner import evaluate

    def cpu() -> float:
        own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                      resource.RUSAGE_CHILDREN))
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    runs = args.run or [("v1", "fntsmc"), ("v2", "fntsmc-do")]
    # compile (or load) every kernel first, so no run pays for it
    for suite, policy in runs:
        evaluate(policy, suite, split=args.split, max_steps=2, progress=False, batch=args.batch)
    rows = []
    for suite, policy in runs:
        w0, c0 = time.perf_counter(), cpu()
        res = evaluate(policy, suite, split=args.split, workers=args.workers, batch=args.batch,
                       progress=not args.no_progress)
        rows.append((suite, policy, res["run"]["episodes"], len(res["refused"]),
                     time.perf_counter() - w0, cpu() - c0))
    print(f"evaluate, split {args.split}, --workers {args.workers} --batch {args.batch} "
          "(wall s; CPU s of this process and its workers; ratio to the first run)")
    w1, c1 = rows[0][4], rows[0][5]
    for suite, policy, n, nref, w, c in rows:
        print(f"  {suite:4s} {printable(policy):24s} {n:5d} episodes ({nref} entries refused)  "
              f"wall {w:7.1f} s ({w / w1:4.2f}x)  CPU {c:7.1f} s ({c / c1:4.2f}x)")
    return 0


def register(sub) -> None:
    from uav_attitude_env.suites import SUITES

    p = sub.add_parser("evaluate", help="evaluate a policy on a scenario suite")
    p.add_argument("policy", help="registered policy name, import path 'module:attr', or an "
                                  "exported agent directory")
    p.add_argument("--suite", default="v1", choices=sorted(SUITES))
    p.add_argument("--split", default="test", choices=["train", "test"])
    p.add_argument("--out", required=True, help="result JSON path")
    p.add_argument("--workers", type=int_range(1, 256), default=1,
                   help="worker processes (local) or concurrent tasks (ray)")
    p.add_argument("--batch", type=int_range(1, 1000), default=20,
                   help="seeds of one entry simulated together in a batched env "
                        "(bit-identical to one at a time; 20 = every test seed of an entry)")
    p.add_argument("--entries", nargs="*", default=None, help="only these suite entries")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="where episodes run: local processes, or Ray tasks ([ray] extra)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (ray://HOST:PORT or HOST:PORT); default: a "
                        "local Ray instance")
    p.add_argument("--trust-pickle", action="store_true",
                   help="allow loading an SB3 model.zip (unpickling runs code from the file; "
                        "only for files you made yourself)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=guard(EVAL, _evaluate))

    t = sub.add_parser("time-suites", help="time evaluate over whole suites in one run "
                                           "(default: v1 with fntsmc against v2 with fntsmc-do)")
    t.add_argument("--run", action="append", type=_suite_run, metavar="SUITE:POLICY",
                   help="a suite and the policy to evaluate on it, repeatable; ratios are "
                        "to the first (default: v1:fntsmc v2:fntsmc-do)")
    t.add_argument("--split", default="test", choices=["train", "test"])
    t.add_argument("--workers", type=int_range(1, 256), default=1)
    t.add_argument("--batch", type=int_range(1, 1000), default=20)
    t.add_argument("--no-progress", action="store_true")
    t.set_defaults(func=guard(TIME, _time_suites))

    q = sub.add_parser("leaderboard", help="render result files as Markdown + an HTML page")
    q.add_argument("results", nargs="+", help="result JSON files (the packaged references "
                                              "are added when missing)")
    q.add_argument("--out", required=True, help="output directory")
    q.add_argument("--metric", default="itae", help="metric of the normalised score")
    q.add_argument("--title", default=None, help="page title (default: the suite's)")
    q.add_argument("--split", default=None, choices=["train", "test"],
                   help="the board's split (default: the first file's); files of another "
                        "split are set apart")
    q.add_argument("--fronts", nargs="+", default=None, metavar="RESULT",
                   help="result files of the expert's gain sweep, drawn as a front in the "
                        "Pareto plots (results/v1/gain-sweep/*.json)")
    q.add_argument("--no-plots", action="store_true")
    q.set_defaults(func=guard(BOARD, _leaderboard))
