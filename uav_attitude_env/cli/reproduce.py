"""``uav-attitude reproduce``: the corrected paper's table and figures
(:mod:`uav_attitude_env.reproduction`)."""

from __future__ import annotations

from uav_attitude_env.cli.args import (
    fail,
    float_list,
    guard,
    int_range,
    name_list,
    positive_float,
    seed_list,
    writable_dir,
)
from uav_attitude_env.reproduction import DEFAULT_CONTROLLERS, EXTENDED_CONTROLLERS, reproduce

PROG = "uav-attitude reproduce"


def _cli(args) -> int:
    from uav_attitude_env.registry import list_policies

    controllers = list(args.controllers) if args.controllers else list(DEFAULT_CONTROLLERS)
    if args.extended:
        controllers += [c for c in EXTENDED_CONTROLLERS if c not in controllers]
    bad = [c for c in controllers if c not in list_policies()]
    if bad:
        fail(PROG, f"--controllers: unknown polic{'y' if len(bad) == 1 else 'ies'} {bad}; "
                   f"registered are {list_policies()}")
    if len(set(args.scenario)) != len(args.scenario):
        fail(PROG, f"scenario: given twice in {args.scenario}")
    dts = sorted(set(args.dts))
    for dt in dts:
        if args.horizon is not None and args.horizon < dt:
            fail(PROG, f"--horizon {args.horizon} s is shorter than --dts {dt} s")
    out = writable_dir(PROG, args.out)
    res = reproduce(list(args.scenario), out, list(args.seeds), dts, controllers, args.jobs,
                    args.horizon, not args.no_figures, progress=not args.no_progress,
                    backend=args.backend, address=args.address)
    print((out / "table.md").read_text())
    print(f"wrote {out}/table.md, table.json and figures ({len(res['episodes'])} episodes)")
    return 0


def register(sub) -> None:
    """Add the ``reproduce`` sub-command."""
    p = sub.add_parser("reproduce",
                       help="reproduce the corrected paper (docs/spec.md (c)): table + figures")
    p.add_argument("scenario", nargs="+", choices=["paper2022", "paper2022-tv"],
                   help="scenario(s) to run")
    p.add_argument("--out", default="out/reproduction")
    p.add_argument("--seeds", type=seed_list, default=[0, 1, 2, 3, 4], help="'0-4' or '0,1,2'")
    p.add_argument("--dts", type=float_list(), default=[0.001, 0.01], help="control periods, s")
    p.add_argument("--controllers", type=name_list(), default=None,
                   help=f"comma-separated policy names (default {','.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--extended", action="store_true",
                   help=f"also run {','.join(EXTENDED_CONTROLLERS)}")
    p.add_argument("--jobs", type=int_range(1, 256), default=2, help="worker processes")
    p.add_argument("--horizon", type=positive_float, default=None,
                   help="override the 30 s horizon")
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=guard(PROG, _cli))
