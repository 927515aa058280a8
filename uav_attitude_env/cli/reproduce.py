"""``uav-attitude reproduce``: the corrected paper's table and figures
(:mod:`uav_attitude_env.reproduction`)."""

from __future__ import annotations

from pathlib import Path

from uav_attitude_env.reproduction import DEFAULT_CONTROLLERS, EXTENDED_CONTROLLERS, reproduce


def _cli(args) -> int:
    controllers = list(args.controllers.split(",")) if args.controllers else list(DEFAULT_CONTROLLERS)
    if args.extended:
        controllers += [c for c in EXTENDED_CONTROLLERS if c not in controllers]
    seeds = _parse_seeds(args.seeds)
    dts = [float(x) for x in args.dts.split(",")]
    res = reproduce(list(args.scenario), Path(args.out), seeds, dts, controllers, args.jobs,
                    args.horizon, not args.no_figures)
    print((Path(args.out) / "table.md").read_text())
    print(f"wrote {args.out}/table.md, table.json and figures ({len(res['episodes'])} episodes)")
    return 0


def _parse_seeds(s: str) -> list[int]:
    if "-" in s and "," not in s:
        a, b = s.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in s.split(",")]


def register(sub) -> None:
    """Add the ``reproduce`` sub-command."""
    p = sub.add_parser("reproduce", help="reproduce the corrected paper (docs/spec.md (c)): table + figures")
    p.add_argument("scenario", nargs="+", choices=["paper2022", "paper2022-tv"],
                   help="scenario(s) to run")
    p.add_argument("--out", default="out/reproduction")
    p.add_argument("--seeds", default="0-4", help="'0-4' or '0,1,2'")
    p.add_argument("--dts", default="0.001,0.01", help="control periods, s")
    p.add_argument("--controllers", default=None,
                   help=f"comma-separated baseline names (default {','.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--extended", action="store_true",
                   help=f"also run {','.join(EXTENDED_CONTROLLERS)}")
    p.add_argument("--jobs", type=int, default=2, help="worker processes")
    p.add_argument("--horizon", type=float, default=None, help="override the 30 s horizon")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(func=_cli)
