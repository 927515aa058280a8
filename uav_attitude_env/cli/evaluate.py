"""``uav-attitude evaluate`` and ``uav-attitude leaderboard``."""

from __future__ import annotations

from pathlib import Path


def _evaluate(args) -> int:
    from uav_attitude_env.evaluation.runner import evaluate, write_result

    try:
        res = evaluate(args.policy, args.suite, split=args.split, workers=args.workers,
                       entries=args.entries or None, progress=not args.no_progress,
                       batch=args.batch)
    except (ValueError, TypeError, RuntimeError) as e:  # bad POLICY/suite/split: no traceback
        raise SystemExit(f"uav-attitude evaluate: error: {e}") from None
    path = write_result(res, args.out)
    n, w = res["run"]["episodes"], res["run"]["wall_time_s"]
    print(f"{res['policy']['policy_id']}: {n} episodes in {w:.1f} s; wrote {path}")
    return 0


def _leaderboard(args) -> int:
    from uav_attitude_env.evaluation.leaderboard import ResultFileError, write_leaderboard

    try:
        out = write_leaderboard([Path(p) for p in args.results], args.out, metric=args.metric,
                                plots=not args.no_plots)
    except ResultFileError as e:
        raise SystemExit(f"uav-attitude leaderboard: error: {e}") from None
    for k, p in out.items():
        print(f"wrote {k}: {p}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="evaluate a policy on a scenario suite")
    p.add_argument("policy", help="baseline name, import path 'module:attr', or agent file (.zip)")
    p.add_argument("--suite", default="v1")
    p.add_argument("--split", default="test", choices=["train", "test"])
    p.add_argument("--out", required=True, help="result JSON path")
    p.add_argument("--workers", type=int, default=1, help="worker processes")
    p.add_argument("--batch", type=int, default=10,
                   help="seeds of one entry simulated together in a batched env "
                        "(bit-identical to run_episode; 1 disables)")
    p.add_argument("--entries", nargs="*", help="only these suite entries (default: all)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_evaluate)

    q = sub.add_parser("leaderboard", help="render result files as Markdown + HTML")
    q.add_argument("results", nargs="+", help="result JSON files")
    q.add_argument("--out", required=True, help="output directory")
    q.add_argument("--metric", default="itae", help="metric of the normalised score")
    q.add_argument("--no-plots", action="store_true")
    q.set_defaults(func=_leaderboard)
