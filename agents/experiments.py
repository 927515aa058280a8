"""The training runs behind ``docs/agents.md``, as data plus a small driver.

``python -m agents.experiments --out runs/agents --only residual gains`` trains the
listed runs (all by default) with the configs in :data:`RUNS`, then
``--evaluate`` scores each trained agent with the evaluation suite (``uav-attitude
evaluate DIR/model.zip --suite v1 --split test``) on :data:`EVAL_ENTRIES`, and ``--report``
writes the learning-curve PNG and the Markdown table used by the docs. Budgets are
``timesteps`` below times ``--budget`` (the docs say which budget produced each number).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["RUNS", "EVAL_ENTRIES", "train_runs", "evaluate_runs", "main"]

#: training horizon: the suite's 20 s episodes would be 2000 steps; 10 s keeps more resets
_TRAIN = {"horizon": 10.0}

#: name -> TrainConfig keyword arguments (``out`` and budget filled in by the driver)
RUNS: dict[str, dict[str, Any]] = {
    # residual on the expert: ±10 N·m authority, gated near the target, small magnitude cost
    "residual": dict(algo="ppo", mode="residual", scenario="paper2022", scenario_overrides=_TRAIN,
                     timesteps=3_000_000, n_envs=16, residual_scale=0.1, residual_penalty=0.3,
                     residual_gate=0.1, net_arch=[64, 64],
                     algo_kwargs={"n_steps": 128, "batch_size": 1024, "n_epochs": 5}),
    # per-step gain scheduling; small exploration noise (std 0.37) and lr 1e-3 (with std 1
    # and lr 3e-4 the deterministic policy got worse than the base gains)
    "gains": dict(algo="ppo", mode="gains", scenario="paper2022", scenario_overrides=_TRAIN,
                  timesteps=200_000, n_envs=8, net_arch=[64, 64], log_std_init=-1.0,
                  algo_kwargs={"n_steps": 256, "batch_size": 512, "n_epochs": 10,
                               "gamma": 0.995, "learning_rate": 1e-3}),
    "shared": dict(algo="ppo", mode="shared", scenario="paper2022", scenario_overrides=_TRAIN,
                   timesteps=8_000_000, n_envs=32, net_arch=[64, 64], log_std_init=-1.0,
                   algo_kwargs={"n_steps": 256, "batch_size": 4096, "n_epochs": 5}),
    "centralized": dict(algo="ppo", mode="centralized", scenario="paper2022",
                        scenario_overrides=_TRAIN, timesteps=500_000, n_envs=8, net_arch=[64, 64],
                        log_std_init=-1.0,
                        algo_kwargs={"n_steps": 256, "batch_size": 512, "n_epochs": 5}),
    "centralized-sac": dict(algo="sac", mode="centralized", scenario="paper2022",
                            scenario_overrides=_TRAIN, timesteps=120_000, n_envs=4,
                            net_arch=[256, 256],
                            algo_kwargs={"learning_starts": 2000, "buffer_size": 300_000,
                                         "batch_size": 256, "train_freq": 1,
                                         "gradient_steps": 1}),
    "bc": dict(algo="ppo", mode="bc", scenario="paper2022", scenario_overrides={"horizon": 20.0},
               timesteps=6_000, n_envs=1, net_arch=[256, 256], bc_episodes=20, bc_lr=1e-3,
               bc_batch_size=256, dagger_rounds=2),
}

#: suite-v1 entries the agents are scored on (all N = 4; centralised agents are tied to N)
EVAL_ENTRIES = ("paper2022", "paper2022-tv", "inertia-30", "disturbance-x3", "saturation-15",
                "sensor-noise", "sweep-inertia-0", "sweep-inertia-10", "sweep-inertia-20",
                "sweep-inertia-45")


def train_runs(out: Path, names: list[str], budget: float = 1.0, progress: bool = False) -> None:
    """Train the named runs into ``out/<name>`` (timesteps × ``budget``)."""
    from uav_attitude_env.agents.train import TrainConfig, train

    for name in names:
        kw = dict(RUNS[name])
        kw["timesteps"] = max(1, int(kw["timesteps"] * budget))
        kw["checkpoint_freq"] = max(1, kw["timesteps"] // 4)
        kw["out"] = str(out / name)
        kw["policy_id"] = {"bc": "bc-dagger", "centralized-sac": "centralized-sac"}.get(
            name, f"{name}-{kw['algo']}")
        t0 = time.time()
        train(TrainConfig(**kw), progress=progress, overwrite=True)
        print(f"{name}: trained {kw['timesteps']} steps in {time.time() - t0:.0f} s", flush=True)


def evaluate_runs(out: Path, names: list[str], workers: int = 1,
                  entries: tuple[str, ...] = EVAL_ENTRIES) -> None:
    """``uav-attitude evaluate`` each trained run on the test split of suite v1."""
    for name in names:
        cmd = [sys.executable, "-m", "uav_attitude_env.cli", "evaluate",
               str(out / name / "model.zip"), "--suite", "v1", "--split", "test",
               "--out", str(out / f"eval_{name}.json"), "--workers", str(workers),
               "--no-progress", "--entries", *entries]
        t0 = time.time()
        subprocess.run(cmd, check=True)
        print(f"{name}: evaluated in {time.time() - t0:.0f} s", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m agents.experiments")
    p.add_argument("--out", default="runs/agents")
    p.add_argument("--only", nargs="*", default=None, choices=list(RUNS))
    p.add_argument("--budget", type=float, default=1.0)
    p.add_argument("--no-train", action="store_true")
    p.add_argument("--evaluate", action="store_true")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--progress", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    names = args.only or list(RUNS)
    if not args.no_train:
        train_runs(out, names, args.budget, args.progress)
    if args.evaluate:
        evaluate_runs(out, names, args.workers)
    rec = out / "experiments.json"
    old = json.loads(rec.read_text()) if rec.exists() else {"runs": {}}
    if not args.no_train:
        old["runs"].update({n: {**RUNS[n], "budget": args.budget} for n in names})
    rec.write_text(json.dumps(old, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
