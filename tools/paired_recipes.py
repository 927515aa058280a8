"""Recipe a against recipe b on one entry, over training seeds, on paired test seeds.

::

    python tools/paired_recipes.py --results results/v2/study --entry pinned \\
        --a ppo-fast-graph-pinned --b ppo-fast-graph-pinned-nomsg [--json OUT.json]

Reads ``RESULTS/<recipe>/seed<S>.json`` (one ``uav-attitude evaluate`` result per
training seed, every one on the same test seeds of ``--entry``) and prints a markdown table
of :func:`agents.report.paired_seed_comparison`: each recipe's mean over training and test
seeds, the mean of the per-test-seed differences a − b of the training-seed means, its 95 %
bootstrap interval over test seeds and the two-level one (training seeds resampled too),
the test seeds on which each recipe is better and the exact sign test's p-value.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from uav_attitude_env.agents import report

METRICS = ("success", "itae", "steady_state_error_deg", "control_energy")


def seed_files(results: Path, recipe: str) -> list[Path]:
    """``RESULTS/<recipe>/seed<S>.json`` sorted by training seed S."""
    files = sorted((results / recipe).glob("seed*.json"), key=lambda p: int(p.stem[4:]))
    if not files:
        raise FileNotFoundError(f"paired_recipes: no {results / recipe}/seed*.json")
    return files


def table(cmp: dict, a: str, b: str, n_a: int, n_b: int) -> str:
    """Markdown rows of one :func:`paired_seed_comparison` result."""
    f = report.fmt
    lines = [f"`{a}` (training seeds: {n_a}) − `{b}` ({n_b}); "
             f"{next(iter(cmp.values()))['n']} paired test seeds", "",
             "| metric | a | b | a − b | 95 % CI (test seeds) | 95 % CI (+ training seeds) "
             "| a better / b better / tie | sign-test p |",
             "|---|---|---|---|---|---|---|---|"]
    for m, r in cmp.items():
        lines.append(f"| {m} | {f(r['mean_a'])} | {f(r['mean_b'])} | {f(r['mean_diff'])} | "
                     f"[{f(r['ci95'][0])}, {f(r['ci95'][1])}] | "
                     f"[{f(r['ci95_seeds'][0])}, {f(r['ci95_seeds'][1])}] | "
                     f"{r['better_a']} / {r['better_b']} / {r['ties']} | {r['sign_p']:.3g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", type=Path, required=True)
    ap.add_argument("--entry", required=True)
    ap.add_argument("--a", required=True, help="recipe a (e.g. with messages)")
    ap.add_argument("--b", required=True, help="recipe b (e.g. without)")
    ap.add_argument("--json", type=Path, help="also write the comparison here")
    args = ap.parse_args(argv)
    fa, fb = seed_files(args.results, args.a), seed_files(args.results, args.b)
    cmp = report.paired_seed_comparison(fa, fb, args.entry, metrics=METRICS)
    print(table(cmp, args.a, args.b, len(fa), len(fb)))
    if args.json:
        args.json.write_text(json.dumps({"entry": args.entry, "a": args.a, "b": args.b,
                                         "a_files": [p.name for p in fa],
                                         "b_files": [p.name for p in fb], "metrics": cmp},
                                        indent=1) + "\n")


if __name__ == "__main__":
    main()
