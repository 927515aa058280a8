"""``uav-attitude generate-data`` and ``uav-attitude inspect-data``."""

from __future__ import annotations

import json
import time
from pathlib import Path


def _parse_sets(items: list[str] | None) -> dict:
    out = {}
    for it in items or []:
        if "=" not in it:
            raise SystemExit(f"--set {it!r}: expected key=value (value as JSON, e.g. horizon=10)")
        k, v = it.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _generate(args) -> int:
    from uav_attitude_env.data.generate import generate_native

    fmts = {f.strip() for f in args.format.split(",") if f.strip()}
    bad = fmts - {"native", "minari"}
    if bad or not fmts:
        raise SystemExit(f"--format: unknown format(s) {sorted(bad)}; use native and/or minari")
    out = Path(args.out)
    overrides = _parse_sets(args.set)
    if "minari" in fmts:  # fail before generating if the scenario cannot be exported
        from uav_attitude_env.data.minari_export import gym_env_spec

        try:
            gym_env_spec(args.scenario, overrides)
        except ValueError as e:
            raise SystemExit(f"uav-attitude generate-data: error: {e}") from None
    try:
        rep = generate_native(args.policy, args.scenario, args.episodes, out / "native",
                              overrides=overrides, seed_start=args.seed_start,
                              workers=args.workers, progress=not args.no_progress,
                              allow_test_seeds=args.allow_test_seeds, batch=args.batch)
    except (ValueError, TypeError, RuntimeError) as e:
        raise SystemExit(f"uav-attitude generate-data: error: {e}") from None
    print(f"native: {rep.episodes} episodes in {rep.path} ({rep.generated} generated now, "
          f"{rep.transitions} joint transitions in {rep.wall_time_s:.2f} s = "
          f"{rep.transitions_per_s:,.0f} joint transitions/s, workers={args.workers}, "
          f"batch={args.batch})")
    if "minari" in fmts:
        from uav_attitude_env.data.minari_export import export_minari

        t0 = time.perf_counter()
        did = export_minari(out / "native", out / "minari", args.dataset_id)
        print(f"minari: dataset {did!r} in {out / 'minari'} ({time.perf_counter() - t0:.1f} s); "
              f"load with MINARI_DATASETS_PATH={(out / 'minari').resolve()} and "
              f"minari.load_dataset({did!r})")
    return 0


def _inspect(args) -> int:
    from uav_attitude_env.data.native import load_dataset

    ds = load_dataset(args.path, warn=False)
    m = ds.meta
    print(f"{ds.path}: {ds.summary()}")
    print(f"  scenario {m['scenario_name']} {m.get('overrides') or ''}, policy "
          f"{m['policy']['policy_id']}, agents {len(ds.agents)}, package {m['package_version']}")
    return 0 if ds.complete else 1


def register(sub) -> None:
    p = sub.add_parser("generate-data", help="roll out a policy into native / Minari datasets")
    p.add_argument("--policy", default="fntsmc", help="baseline name, module:attr or agent file")
    p.add_argument("--scenario", default="paper2022")
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--out", required=True, help="output directory (native/ and minari/ inside)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--batch", type=int, default=8,
                   help="episodes simulated together per task in a batched env (1: run_episode)")
    p.add_argument("--format", default="native,minari", help="comma list: native, minari")
    p.add_argument("--seed-start", type=int, default=0)
    p.add_argument("--set", action="append", metavar="KEY=JSON",
                   help="scenario override, e.g. --set horizon=10 (repeatable)")
    p.add_argument("--dataset-id", default=None, help="Minari id (default uav_attitude_env/<scenario>-<policy>-v0)")
    p.add_argument("--allow-test-seeds", action="store_true",
                   help="permit seeds that are suite v1 test seeds (refused by default)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_generate)

    q = sub.add_parser("inspect-data", help="summarise a native dataset directory")
    q.add_argument("path")
    q.set_defaults(func=_inspect)
