"""Hyperparameter search with Optuna, on training seeds only.

::

    python tools/search.py --recipe ppo-centralized-paper2022 \\
        --trials 6 --timesteps 1000000 --out results/search/ppo-centralized-paper2022

Each trial trains the recipe with one sampled setting for ``--timesteps`` steps (seed
``--seed``) and is scored by :func:`~uav_attitude_env.agents.runs.score_agent` on the
model-selection **training** seeds (50000…; test seeds are never touched). The objective,
maximised, is ``success − log10(steady-state error in deg) / 10``: success first, then
precision (one decade of error is worth 0.1 success). The sampler is Optuna's TPE with a
fixed seed, so a search is reproducible given the same trial results.

Outputs in ``--out``: ``space.json`` (the search space), ``trials.csv`` (every trial's
parameters, score, success, steady-state error and wall time) and ``best.json`` (the best
parameters, as ``TrainConfig`` overrides of the recipe). Run directories of the trials go to
``--runs`` (not meant to be committed).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["SPACES", "objective_value", "overrides_of", "search", "main"]

#: search spaces per algorithm: name -> (kind, low, high) or ("choice", options)
SPACES: dict[str, dict[str, tuple]] = {
    "ppo": {
        "learning_rate": ("log", 1e-4, 1e-3),
        "n_steps": ("choice", [256, 512, 1024]),
        "batch_size": ("choice", [256, 512, 1024]),
        "n_epochs": ("choice", [5, 10, 20]),
        "gamma": ("choice", [0.98, 0.99, 0.995]),
        "log_std_init": ("float", -1.5, 0.0),
        "width": ("choice", [64, 128, 256]),
    },
    "sac": {
        "learning_rate": ("log", 1e-4, 1e-3),
        "batch_size": ("choice", [256, 512]),
        "gamma": ("choice", [0.98, 0.99, 0.995]),
        "tau": ("log", 1e-3, 2e-2),
        "width": ("choice", [128, 256, 400]),
    },
}
_ALGO_KW = {"learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "tau"}


def objective_value(success: float, ss_error_deg: float) -> float:
    """``success − log10(max(ss, 1e-6)) / 10`` (higher is better)."""
    return float(success) - math.log10(max(float(ss_error_deg), 1e-6)) / 10.0


def overrides_of(params: dict[str, Any], base_algo_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Sampled parameters as ``TrainConfig`` overrides (``width`` → two hidden layers)."""
    algo_kwargs = {**base_algo_kwargs, **{k: v for k, v in params.items() if k in _ALGO_KW}}
    out: dict[str, Any] = {"algo_kwargs": algo_kwargs}
    if "width" in params:
        out["net_arch"] = [int(params["width"])] * 2
    if "log_std_init" in params:
        out["log_std_init"] = float(params["log_std_init"])
    return out


def _sample(trial: Any, space: dict[str, tuple]) -> dict[str, Any]:
    p: dict[str, Any] = {}
    for name, spec in space.items():
        if spec[0] == "log":
            p[name] = trial.suggest_float(name, spec[1], spec[2], log=True)
        elif spec[0] == "float":
            p[name] = trial.suggest_float(name, spec[1], spec[2])
        else:
            p[name] = trial.suggest_categorical(name, spec[1])
    return p


def search(recipe_name: str, trials: int, timesteps: int, out: Path, runs: Path,
           seed: int = 0, sampler_seed: int = 0) -> dict[str, Any]:
    """Run the search (module docstring); returns ``best.json``'s content."""
    import optuna
    from uav_attitude_env.agents.config import recipe
    from uav_attitude_env.agents.runs import score_agent
    from uav_attitude_env.agents.train import train

    from uav_attitude_env.io import write_json

    base = recipe(recipe_name)
    space = SPACES[base.algo]
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "space.json", {"recipe": recipe_name, "algo": base.algo,
                                    "timesteps_per_trial": timesteps, "train_seed": seed,
                                    "objective": "success - log10(ss_error_deg)/10 on the "
                                                 "model-selection training seeds",
                                    "space": {k: list(v) for k, v in space.items()}})
    rows: list[dict[str, Any]] = []

    def objective(trial: Any) -> float:
        params = _sample(trial, space)
        ov = overrides_of(params, base.algo_kwargs)
        run = runs / f"trial{trial.number:03d}"
        cfg = recipe(recipe_name, seed=seed, timesteps=timesteps, select_every=0,
                     checkpoint_freq=timesteps, out=str(run), **ov)
        t0 = time.time()
        train(cfg, progress=False, overwrite=True)
        sc = score_agent(run, cfg)
        value = objective_value(sc["success"], sc["steady_state_error_deg"])
        rows.append({"trial": trial.number, **params, "objective": value,
                     "success": sc["success"],
                     "steady_state_error_deg": sc["steady_state_error_deg"],
                     "wall_s": round(time.time() - t0, 1)})
        with open(out / "trials.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        return value

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize",
                                sampler=optuna.samplers.TPESampler(seed=sampler_seed))
    study.optimize(objective, n_trials=trials)
    best = {"recipe": recipe_name, "trial": study.best_trial.number,
            "objective": study.best_value, "params": study.best_params,
            "overrides": overrides_of(study.best_params, base.algo_kwargs)}
    write_json(out / "best.json", best)
    return best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tools/search.py",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--recipe", required=True)
    p.add_argument("--trials", type=int, default=6)
    p.add_argument("--timesteps", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial")
    p.add_argument("--out", required=True, help="where space.json, trials.csv, best.json go")
    p.add_argument("--runs", default="runs/search", help="trial run directories")
    a = p.parse_args(argv)
    if a.trials < 1 or a.timesteps < 1:
        p.error("--trials and --timesteps must be >= 1")
    best = search(a.recipe, a.trials, a.timesteps, Path(a.out), Path(a.runs) / a.recipe,
                  a.seed)
    print(f"best trial {best['trial']}: objective {best['objective']:.3f}, {best['params']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
