"""``uav-attitude generate-data`` and ``uav-attitude inspect-data``.

Arguments are checked before any episode runs (output paths included); user errors are
one-line messages with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import time

from uav_attitude_env.cli.args import (
    existing_path,
    fail,
    guard,
    int_range,
    printable,
    writable_dir,
)

GEN = "uav-attitude generate-data"
INSPECT = "uav-attitude inspect-data"


def _parse_sets(items: list[str] | None) -> dict:
    out = {}
    for it in items or []:
        if "=" not in it or not it.split("=", 1)[0]:
            fail(GEN, f"--set {it!r}: expected KEY=VALUE (VALUE as JSON, e.g. horizon=10)")
        k, v = it.split("=", 1)
        if k in out:
            fail(GEN, f"--set {k}: given twice")
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def _generate(args: argparse.Namespace) -> int:
    from uav_attitude_env.budget import check_generate
    from uav_attitude_env.data.generate import generate_native, generate_tier
    from uav_attitude_env.data.tiers import TIERS, suite_of_entry, tier_entries
    from uav_attitude_env.scenario import make_scenario
    from uav_attitude_env.suites import SUITES

    fmts = [f.strip() for f in args.format.split(",") if f.strip()]
    if args.minari and "minari" not in fmts:
        fmts.append("minari")
    bad = sorted(set(fmts) - {"native", "minari"})
    if bad or not fmts:
        fail(GEN, f"--format: unknown format(s) {bad}; use native and/or minari")
    if args.address is not None and args.backend != "ray":
        fail(GEN, "--address needs --backend ray")
    if args.address is not None:  # a head that answers, before any work (ValueError: one line)
        from uav_attitude_env.ray_backend import check_address

        check_address(args.address)
    overrides = _parse_sets(args.set)
    scenario = args.scenario
    if args.tier is not None and args.policy is not None:
        fail(GEN, "--tier chooses the policy (docs/datasets.md); give --tier or --policy")
    if args.tier is not None and args.tier not in TIERS:
        fail(GEN, f"--tier: unknown tier {args.tier!r}; tiers are {', '.join(TIERS)}")
    if args.suite is not None and args.tier is None:
        fail(GEN, "--suite picks the tiers' suite; it needs --tier")
    if args.references != "files" and args.tier is None:
        fail(GEN, "--references is the normalised score's source for a tier; it needs --tier")
    if args.entry is not None or args.tier is not None:
        entry = args.entry or ("paper2022" if args.suite in (None, "v1") else "pinned")
        if args.suite is not None:
            suite = args.suite
        else:
            try:
                suite = suite_of_entry(entry)
            except ValueError as e:
                fail(GEN, f"--entry: {e}")
        if entry not in tier_entries(suite):
            fail(GEN, f"--entry: {entry!r} is not a core entry of suite {suite} with tiers "
                      f"({', '.join(tier_entries(suite))})")
        if args.scenario is not None:
            fail(GEN, "--entry (or --tier) sets the scenario; drop --scenario")
        e = SUITES[suite].entry(entry)
        scenario, overrides = e.scenario, {**dict(e.overrides), **overrides}
    scenario = scenario or "paper2022"
    scen = make_scenario(scenario, **overrides)  # must build (ValueError → one line)
    check_generate(args.episodes, scen.num_steps, scen.num_followers, args.batch, args.workers)
    if "minari" in fmts:  # fail before generating if the scenario cannot be exported
        from uav_attitude_env.data.minari_export import gym_env_spec

        gym_env_spec(scenario, overrides)
    out = writable_dir(GEN, args.out)
    common = dict(seed_start=args.seed_start, workers=args.workers,
                  progress=not args.no_progress, allow_test_seeds=args.allow_test_seeds,
                  batch=args.batch, backend=args.backend, address=args.address,
                  extras=args.extras)
    if args.tier is not None:
        rep = generate_tier(args.tier, entry, args.episodes, out / "native", suite=suite,
                            references=args.references, overrides=_parse_sets(args.set),
                            **common)
    else:
        extra = {"entry": args.entry} if args.entry else None
        rep = generate_native(args.policy or "fntsmc", scenario, args.episodes, out / "native",
                              overrides=overrides, meta_extra=extra, **common)
    print(f"native: {rep.episodes} episodes in {rep.path} ({rep.generated} generated now, "
          f"{rep.transitions} joint transitions in {rep.wall_time_s:.2f} s = "
          f"{rep.transitions_per_s:,.0f} joint transitions/s, workers={args.workers}, "
          f"batch={args.batch})")
    card = json.loads((rep.path / "card.json").read_text()) if (rep.path / "card.json").exists() else None
    if card:
        sc = card["normalized_score"]
        print(f"card: {rep.path / 'card.md'} ({card['size']['bytes']:,} bytes, "
              f"{card['size']['bytes_per_joint_transition']:.0f} B per joint transition"
              + (f", normalised score {sc['mean']:.1f} ± {sc['std']:.1f} on {sc['entry']}"
                 + f" of suite {sc['suite']} (references: {sc['references']['source']})"
                 if sc else "") + f", sha256 {card['checksum']['sha256'][:16]}…)")
    if "minari" in fmts:
        from uav_attitude_env.data.minari_export import export_minari

        t0 = time.perf_counter()
        did = export_minari(out / "native", out / "minari", args.dataset_id)
        print(f"minari: dataset {did!r} in {out / 'minari'} ({time.perf_counter() - t0:.1f} s); "
              f"load with MINARI_DATASETS_PATH={(out / 'minari').resolve()} and "
              f"minari.load_dataset({did!r})")
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from uav_attitude_env.data.native import load_dataset

    existing_path(INSPECT, args.path, "path", "dir")
    ds = load_dataset(args.path, warn=False)
    m = ds.meta
    pol = m.get("policy") if isinstance(m.get("policy"), dict) else {}
    print(printable(f"{ds.path}: {ds.summary()}"))
    tier = (f", tier {m['tier']} on suite {m.get('suite', 'v1')} entry {m.get('entry')}"
            if m.get("tier") else "")
    print("  " + printable(f"scenario {m.get('scenario_name')} {m.get('overrides') or ''}, "
                           f"policy {pol.get('policy_id')}{tier}, agents {len(ds.agents)}, "
                           f"extras {'yes' if m.get('extras') else 'no'}, package "
                           f"{m.get('package_version')}"))
    card = ds.path / "card.json"
    if card.is_file():
        try:
            c = json.loads(card.read_text())
            sc = c.get("normalized_score") or {}
            print(f"  card: {c['size']['bytes']:,} bytes, sha256 {c['checksum']['sha256']}"
                  + (f", normalised score {sc['mean']:.1f}" if sc else ""))
        except (ValueError, KeyError, TypeError):
            print(f"  card: {card} is malformed (regenerate it by re-running generate-data)")
    for p, why in ds.problems.items():
        print("  " + printable(f"unreadable {p.name}: {why}"))
    return 0 if ds.complete else 1


def register(sub) -> None:
    p = sub.add_parser("generate-data", help="roll out a policy into native / Minari datasets")
    p.add_argument("--policy", default=None,
                   help="registered name, module:attr or agent dir (default fntsmc)")
    p.add_argument("--scenario", default=None, help="scenario-table name (default paper2022)")
    p.add_argument("--tier", default=None, metavar="TIER",
                   help="D4RL-style tier: random, medium, expert, medium-replay, medium-expert "
                        "(on --entry; docs/datasets.md)")
    p.add_argument("--entry", default=None,
                   help="a core entry of suite v1 or v2 (its scenario and overrides; default "
                        "paper2022 with --tier, pinned with --suite v2)")
    p.add_argument("--suite", choices=["v1", "v2"], default=None,
                   help="the suite of --entry (default: the one that has it) whose expert, "
                        "ε and references the tier uses")
    p.add_argument("--references", choices=["files", "recompute"], default="files",
                   help="normalised score's references: the suite's reference files "
                        "(hash-checked; default) or recomputed now on the entry's test seeds")
    p.add_argument("--episodes", type=int_range(1, 1_000_000), required=True)
    p.add_argument("--out", required=True, help="output directory (native/ and minari/ inside)")
    p.add_argument("--workers", type=int_range(1, 256), default=1)
    p.add_argument("--batch", type=int_range(1, 1000), default=8,
                   help="episodes simulated together per task in a batched env")
    p.add_argument("--format", default="native",
                   help="comma list: native, minari (default native: one copy of the data)")
    p.add_argument("--minari", action="store_true",
                   help="also export a (compressed) Minari dataset; same as --format native,minari")
    p.add_argument("--extras", action="store_true",
                   help="also store torque, lumped disturbance, error angle and the policy's "
                        "internals (about 3× the size)")
    p.add_argument("--seed-start", type=int_range(0, 2**31 - 1), default=0)
    p.add_argument("--set", action="append", metavar="KEY=JSON",
                   help="scenario override, e.g. --set horizon=10 (repeatable)")
    p.add_argument("--dataset-id", default=None,
                   help="Minari id (default uav_attitude_env/<scenario>-<policy>-v0)")
    p.add_argument("--allow-test-seeds", action="store_true",
                   help="permit seeds that are suite test seeds (refused by default)")
    p.add_argument("--backend", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=guard(GEN, _generate))

    q = sub.add_parser("inspect-data", help="summarise a native dataset directory")
    q.add_argument("path")
    q.set_defaults(func=guard(INSPECT, _inspect))

