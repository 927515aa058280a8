"""Time to success of the fast trainer and of SB3 (docs/agents.md, "Fast trainer"), measured.

``train`` runs a recipe (``fast`` or ``sb3`` framework) for each training seed with
``snapshot_every`` (one run at a time; the agent is exported to ``RUN/snapshots/<steps>/``
with its wall and CPU time, :func:`uav_attitude_env.agents.runs.record_snapshot`). ``score``
then evaluates every snapshot on the **test** seeds of a suite entry with the evaluation
runner (outside training, as the leaderboard does), writes ``OUT/fast_curves.csv`` (recipe,
seed, steps, wall-clock, CPU time, success, ITAE, energy, steady-state error) and
``OUT/fast_curves.png`` (success against time and steps), and prints the time to the
first snapshot with success ≥ 0.9 per seed. The expert's energy on the same entry is
printed for the energy ratio. Both trainers use one core, so their CPU time is the
wall-clock of a quiet machine; the plot uses CPU time (``--time wall`` for wall-clock),
which keeps runs on a loaded machine comparable.

Run (a few minutes per seed on 2 cores)::

    python tools/fast_curves.py train --recipe ppo-fast-paper2022 --seeds 0 1000 2000 --runs runs/fast
    python tools/fast_curves.py train --recipe ppo-shared-paper2022 --seeds 0 --runs runs/fast \
        --snapshot-every 500000
    python tools/fast_curves.py score --runs runs/fast --entry paper2022 --out docs/agents
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

TARGET = 0.9


def train(args: argparse.Namespace) -> None:
    import time

    from uav_attitude_env.agents.config import recipe
    from uav_attitude_env.agents.train import train as train_agent

    for seed in args.seeds:
        kw = {"snapshot_every": args.snapshot_every}
        if json.loads(args.fast):
            kw["fast"] = json.loads(args.fast)
        if args.timesteps:
            kw["timesteps"] = args.timesteps
        if json.loads(args.overrides):
            kw["scenario_overrides"] = json.loads(args.overrides)
        cfg = recipe(args.recipe, seed=seed, out=str(Path(args.runs) / f"{args.recipe}-s{seed}"),
                     **kw)
        t0, c0 = time.time(), time.process_time()
        train_agent(cfg, progress=True, overwrite=True)
        print(f"{args.recipe} seed {seed}: {cfg.timesteps:,} steps in {time.time() - t0:.1f} s "
              f"wall, {time.process_time() - c0:.1f} s CPU")


def _score(agent: str, entry: str, suite: str) -> dict[str, float]:
    from uav_attitude_env.evaluation.runner import evaluate

    res = evaluate(agent, suite, split="test", entries=[entry], progress=False, batch=20)
    m = res["entries"][entry]["metrics"]
    return {k: m[k]["mean"] for k in ("success", "itae", "control_energy",
                                      "steady_state_error_deg")}


def score(args: argparse.Namespace) -> None:
    from uav_attitude_env.agents.runs import SNAPSHOTS_FILE, snapshot_dir

    rows = []
    for run in sorted(Path(args.runs).iterdir()):
        snaps = run / SNAPSHOTS_FILE
        if not snaps.exists():
            continue
        cfg = json.loads((run / "config.json").read_text())
        with open(snaps, newline="") as f:
            for r in csv.DictReader(f):
                steps = int(r["timesteps"])
                sc = _score(str(snapshot_dir(run, steps)), args.entry, args.suite)
                rows.append({"recipe": cfg["recipe"], "seed": cfg["seed"], "timesteps": steps,
                             "wall_s": float(r["wall_s"]),
                             "cpu_s": float(r["cpu_s"]) if r.get("cpu_s") else float("nan"),
                             **sc})
                print(rows[-1])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "fast_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    expert = _score(args.expert, args.entry, args.suite)
    print(f"expert {args.expert} on {args.entry}: {expert}")
    key = f"{args.time}_s"
    hits: dict[str, list[float]] = {}
    for (rec, seed) in sorted({(r["recipe"], r["seed"]) for r in rows}):
        mine = [r for r in rows if r["recipe"] == rec and r["seed"] == seed]
        first = next((r for r in mine if r["success"] >= TARGET), None)
        if first is None:
            print(f"{rec} seed {seed}: never reached {TARGET:.0%} success "
                  f"(best {max(r['success'] for r in mine):.2f})")
            continue
        hits.setdefault(rec, []).append(first[key])
        print(f"{rec} seed {seed}: {TARGET:.0%} success after {first['wall_s']:.1f} s wall, "
              f"{first['cpu_s']:.1f} s CPU, "
              f"{first['timesteps']:,} steps; energy {first['control_energy']:.0f} = "
              f"{first['control_energy'] / expert['control_energy']:.2f}x the expert's; "
              f"steady-state error {first['steady_state_error_deg']:.2g} deg")
    for rec, h in hits.items():
        print(f"{rec}: time to {TARGET:.0%} ({args.time}): mean {np.mean(h):.1f} s over "
              f"{len(h)} seed(s)")
    _plot(rows, out / "fast_curves.png", args.entry, key)


def _plot(rows: list[dict], path: Path, entry: str, key: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
    for (rec, seed) in sorted({(r["recipe"], r["seed"]) for r in rows}):
        mine = [r for r in rows if r["recipe"] == rec and r["seed"] == seed]
        ax[0].plot([r[key] for r in mine], [r["success"] for r in mine], "o-",
                   label=f"{rec} s{seed}")
        ax[1].plot([r["timesteps"] for r in mine], [r["success"] for r in mine], "o-")
    ax[0].set_xlabel("CPU time of the training process [s] (one core)" if key == "cpu_s"
                     else "wall-clock [s]")
    ax[0].set_xscale("log")
    ax[1].set_xlabel("slot steps")
    ax[0].set_ylabel(f"success on {entry} test seeds")
    for a in ax:
        a.axhline(TARGET, color="k", ls=":")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--recipe", default="ppo-fast-paper2022")
    t.add_argument("--seeds", type=int, nargs="+", default=[0])
    t.add_argument("--runs", default="runs/fast")
    t.add_argument("--timesteps", type=int, default=None)
    t.add_argument("--snapshot-every", type=int, default=250_000)
    t.add_argument("--fast", default="{}", help="JSON: more fast.* options over the recipe's")
    t.add_argument("--overrides", default="{}",
                   help="JSON: scenario overrides merged over the recipe's (e.g. reward weights)")
    s = sub.add_parser("score")
    s.add_argument("--runs", default="runs/fast")
    s.add_argument("--entry", default="paper2022")
    s.add_argument("--suite", default="v1")
    s.add_argument("--expert", default="fntsmc")
    s.add_argument("--out", default="docs/agents")
    s.add_argument("--time", choices=("cpu", "wall"), default="cpu",
                   help="the time axis and the time-to-90%% figure")
    args = p.parse_args()
    {"train": train, "score": score}[args.cmd](args)


if __name__ == "__main__":
    main()
