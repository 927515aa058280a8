"""Training: one :func:`train` entry point for every mode (SB3 PPO/SAC/TD3, or BC), and
for RLlib (``framework="rllib"``, :mod:`~uav_attitude_env.agents.rllib`).

Modes (``TrainConfig.mode``, environments in :mod:`~uav_attitude_env.agents.envs`):
``centralized`` (one network for the team), ``shared`` (parameter sharing: one network
applied to every follower), ``residual`` (expert + learned residual), ``gains`` (the
action schedules the expert's gains) and ``bc`` (behaviour cloning + DAgger,
:mod:`~uav_attitude_env.agents.bc`).

Outputs in ``cfg.out``:

* ``config.json`` — the full config, written before training and updated at the end
  (status, step counts, wall time, throughput);
* ``agent.json`` + ``policy.pt`` — the final agent, exported in the safe format
  (:mod:`~uav_attitude_env.agents.actor`) that ``uav-attitude evaluate OUT`` reads;
* ``best/`` — with ``select_every``, the agent that scored best on the training seeds;
* ``model.zip`` and ``checkpoints/model_<steps>_steps.zip`` — SB3's own files, for resume
  (pickle-based: evaluation reads them only with ``--trust-pickle``), with
  ``vecnormalize.json`` (VecNormalize statistics, no pickle);
* ``logs/from_<start>/progress.csv`` and TensorBoard files: one segment per (re)start,
  with ``time/fps`` (SB3 steps/s) and ``time/time_elapsed``; ``selection.csv`` for model
  selection rounds.

Seeds: ``seed`` seeds SB3 (torch, action noise) and the env copies, copy ``c`` getting
``seed + c``. Training runs inside ``suites.training_context()``, and seeds that are
suite test seeds are refused, for training and for model selection.
"""

from __future__ import annotations

import csv
import re
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.config import ALGO_DEFAULTS, TrainConfig, write_config
from uav_attitude_env.agents.envs import (
    check_train_seeds,
    make_vec_env_for,
    scenario_of,
    set_vecnormalize_stats,
    vecnormalize_of,
    vecnormalize_stats,
)
from uav_attitude_env.agents.policies import check_model_spaces, load_sb3_model
from uav_attitude_env.agents.runfiles import check_resume, remove_run, save_model
from uav_attitude_env.agents.sb3 import export_model, new_model

from uav_attitude_env.io import read_json, write_json

__all__ = ["train", "prepare_out", "latest_checkpoint", "score_agent", "selection_round",
           "check_train_budget", "SELECTION_SEED0"]

#: first training seed of the model-selection episodes (seeds selection_seed0 + k)
SELECTION_SEED0 = 50_000

_CKPT = re.compile(r"model_(\d+)_steps\.zip$")


def latest_checkpoint(out: str | Path) -> Path:
    """The checkpoint with the most steps in ``out/checkpoints``.

    Raises:
        FileNotFoundError: there is none (naming the directory).
    """
    d = Path(out) / "checkpoints"
    found = sorted(((int(m.group(1)), p) for p in d.glob("model_*_steps.zip")
                    if (m := _CKPT.search(p.name))), key=lambda t: t[0])
    if not found:
        raise FileNotFoundError(f"resume: no checkpoint found in {d}")
    return found[-1][1]


def check_train_budget(cfg: TrainConfig) -> None:
    """The memory/time budget of a run (:mod:`uav_attitude_env.budget`): env copies ×
    followers, plus the rollout (PPO: ``n_steps`` per copy) or replay buffer (SAC/TD3:
    ``buffer_size`` shared by the copies)."""
    from uav_attitude_env.budget import check_training

    kw = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    buf = int(kw["n_steps"]) if cfg.algo == "ppo" else -(-int(kw["buffer_size"]) // cfg.n_envs)
    check_training(cfg.n_envs, scenario_of(cfg).num_followers, cfg.timesteps, buf)


def _resolve_resume(cfg: TrainConfig, resume: str | Path | bool | None) -> Path | None:
    if resume in (None, False):
        return None
    if resume is True or resume == "latest":
        return latest_checkpoint(cfg.out)
    p = Path(resume)
    if not p.exists():
        raise FileNotFoundError(f"resume: checkpoint {p} does not exist")
    return p


def _check_resume_config(cfg: TrainConfig) -> None:
    p = Path(cfg.out) / "config.json"
    if not p.exists():
        return
    old = read_json(p)
    for key in ("algo", "mode", "layout", "scenario", "frame_stack", "normalize_obs"):
        if key in old and old[key] != getattr(cfg, key):
            raise ValueError(f"resume: {cfg.out} was trained with {key}={old[key]!r}, "
                             f"not {getattr(cfg, key)!r}")


def prepare_out(cfg: TrainConfig, overwrite: bool) -> None:
    """Refuse to train into a directory that holds a run, unless ``overwrite`` (then delete
    the earlier run's own files, :func:`~uav_attitude_env.agents.runfiles.remove_run`)."""
    out = Path(cfg.out)
    if not (out / "config.json").exists():
        return
    if not overwrite:
        raise FileExistsError(f"{out} already holds a training run (config.json); use "
                              "resume to continue it, overwrite to replace it, or another out")
    remove_run(out)


# ======================================================================================
# Model selection on training seeds
# ======================================================================================


def score_agent(path: str | Path, cfg: TrainConfig) -> dict[str, float]:
    """Success rate and mean steady-state error (deg) of an exported agent's deterministic
    policy on ``cfg.select_seeds`` training seeds of the training scenario at its default
    horizon (the suite's success definition, :mod:`uav_attitude_env.metrics`)."""
    from uav_attitude_env.agents.policies import load_policy

    from uav_attitude_env.metrics import episode_metrics
    from uav_attitude_env.rollout import rollout_batched
    from uav_attitude_env.scenario import make_scenario

    pol = load_policy(path)
    ov = {k: v for k, v in cfg.scenario_overrides.items() if k != "horizon"}
    scen = make_scenario(cfg.scenario, **ov)
    seeds = list(range(SELECTION_SEED0, SELECTION_SEED0 + cfg.select_seeds))
    trajs = rollout_batched(scen, pol, seeds, record=("attitude_error_deg", "torque",
                                                      "rewards", "attitude",
                                                      "angular_velocity",
                                                      "lumped_disturbance", "saturated"))
    ms = [episode_metrics(t) for t in trajs]
    return {"success": float(np.mean([m["success"] for m in ms])),
            "steady_state_error_deg": float(np.mean([m["steady_state_error_deg"] for m in ms])),
            "itae": float(np.mean([m["itae"] for m in ms]))}


def selection_round(cfg: TrainConfig, scratch: Path, timesteps: int, wall_s: float,
                    best: tuple[float, float] | None
                    ) -> tuple[dict[str, float], tuple[float, float], bool]:
    """Score the agent exported in ``scratch``; if it beats ``best`` (success first, then
    steady-state error), copy it to ``OUT/best``; append a row to ``OUT/selection.csv``.

    Returns:
        ``(scores, new best key, improved)``.
    """
    out = Path(cfg.out)
    sc = score_agent(scratch, cfg)
    key = (sc["success"], -sc["steady_state_error_deg"])
    improved = best is None or key > best
    if improved:
        best = key
        if (out / "best").exists():
            shutil.rmtree(out / "best")
        shutil.copytree(scratch, out / "best")
    new = not (out / "selection.csv").exists()
    with open(out / "selection.csv", "a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["timesteps", "wall_s", "success", "steady_state_error_deg", "itae",
                        "best"])
        w.writerow([timesteps, round(wall_s, 1), sc["success"], sc["steady_state_error_deg"],
                    sc["itae"], int(improved)])
    return sc, best, improved


# ======================================================================================
# Callbacks
# ======================================================================================


def _callbacks(cfg: TrainConfig, progress: bool, venv: Any):
    from stable_baselines3.common.callbacks import BaseCallback

    out = Path(cfg.out)

    class Checkpoint(BaseCallback):
        """Save ``checkpoints/model_<num_timesteps>_steps.zip`` every ``freq`` steps."""

        def __init__(self, freq: int) -> None:
            super().__init__()
            self.freq = freq
            self._next = 0

        def _on_training_start(self) -> None:
            self._next = (self.num_timesteps // self.freq + 1) * self.freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                d = out / "checkpoints"
                save_model(self.model, d / f"model_{self.num_timesteps}_steps.zip", out)
                vn = vecnormalize_of(venv)
                if vn is not None:
                    write_json(d / f"vecnormalize_{self.num_timesteps}_steps.json",
                               vecnormalize_stats(vn))
                self._next = (self.num_timesteps // self.freq + 1) * self.freq
            return True

    class Selection(BaseCallback):
        """Every ``select_every`` steps, score on training seeds; keep the best in best/."""

        def __init__(self) -> None:
            super().__init__()
            self._next = 0
            self.best: tuple[float, float] | None = None
            self.t0 = time.time()

        def _on_training_start(self) -> None:
            e = cfg.select_every
            self._next = (self.num_timesteps // e + 1) * e
            prev = out / "selection.csv"
            if prev.exists():  # a resumed run keeps its best so far
                with open(prev, newline="") as f:
                    rows = list(csv.DictReader(f))
                for r in rows:
                    key = (float(r["success"]), -float(r["steady_state_error_deg"]))
                    if self.best is None or key > self.best:
                        self.best = key

        def _on_step(self) -> bool:
            if self.num_timesteps < self._next:
                return True
            self._next = (self.num_timesteps // cfg.select_every + 1) * cfg.select_every
            export_model(self.model, venv, cfg, out / ".selection")
            sc, self.best, _ = selection_round(cfg, out / ".selection", self.num_timesteps,
                                               time.time() - self.t0, self.best)
            for k, v in sc.items():
                self.logger.record(f"selection/{k}", v)
            return True

    class Progress(BaseCallback):
        """tqdm bar over the total step count (starts at the resumed count)."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = total
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step",
                            desc=f"{cfg.algo}/{cfg.mode}", dynamic_ncols=True)

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.bar.n)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class FinalDump(BaseCallback):
        """Write a last log row at the end (off-policy algos log only at episode ends)."""

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            self.logger.record("time/total_timesteps", self.num_timesteps)
            self.logger.dump(self.num_timesteps)

    cbs: list[Any] = [Checkpoint(cfg.checkpoint_freq), FinalDump()]
    if cfg.select_every:
        cbs.append(Selection())
    if progress:
        cbs.append(Progress(cfg.timesteps))
    return cbs


# ======================================================================================
# Training
# ======================================================================================


def train(cfg: TrainConfig, resume: str | Path | bool | None = None, progress: bool = True,
          overwrite: bool = False, address: str | None = None, trust_pickle: bool = False):
    """Train (or resume) an agent; returns the SB3 model (an
    :class:`~uav_attitude_env.agents.rllib.RllibRun` for ``framework="rllib"``). See the
    module docstring.

    Args:
        cfg: the run's configuration.
        resume: None/False (new run), True/``"latest"`` (latest checkpoint in
            ``cfg.out``), or a checkpoint path. It is unpickled, so it must be one this
            run wrote (its SHA-256 recorded in ``OUT/checkpoints.json``), unless
            ``trust_pickle``.
        progress: show a tqdm progress bar.
        overwrite: a new run may replace an earlier run in ``cfg.out``.
        address: Ray cluster for ``framework="rllib"`` (None: a private local instance).
        trust_pickle: resume from any checkpoint file (runs code from it: your own only).

    Raises:
        FileExistsError: a new run into a directory that holds one, without ``overwrite``.
        FileNotFoundError: resume from a missing checkpoint.
        ValueError: a checkpoint whose spaces do not match the scenario/mode, a seed that
            is a suite test seed, or a bad config.
    """
    import torch

    from uav_attitude_env.suites import training_context

    check_train_budget(cfg)
    if cfg.framework == "fast":  # agents/fast_ppo.py
        if resume not in (None, False) or address is not None:
            raise ValueError("resume/address: not supported with framework 'fast'")
        from uav_attitude_env.agents.fast_ppo import train_fast

        return train_fast(cfg, progress=progress, overwrite=overwrite)
    if cfg.framework == "rllib":
        if resume not in (None, False):
            raise ValueError("resume: not supported with framework 'rllib' (start a new run; "
                             "RLlib's own checkpoints are in OUT/checkpoints/rllib_<steps>)")
        from uav_attitude_env.agents.rllib import train_rllib

        return train_rllib(cfg, progress=progress, overwrite=overwrite, address=address)
    if address is not None:
        raise ValueError("address: only used with framework 'rllib'")
    torch.set_num_threads(1)
    ckpt = _resolve_resume(cfg, resume)
    if ckpt is not None:
        check_resume(cfg.out, ckpt, trust_pickle)
        _check_resume_config(cfg)
    else:
        prepare_out(cfg, overwrite)
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    with training_context():
        check_train_seeds(list(range(cfg.seed, cfg.seed + cfg.n_envs)))
        if cfg.select_every:
            check_train_seeds(list(range(SELECTION_SEED0, SELECTION_SEED0 + cfg.select_seeds)))
        if cfg.mode == "bc":
            from uav_attitude_env.agents.bc import train_bc

            return train_bc(cfg, ckpt, progress)
        from stable_baselines3.common.logger import configure

        venv, odim, adim = make_vec_env_for(cfg)
        what = (f"scenario {cfg.scenario!r} in mode {cfg.mode!r} "
                f"(layout {cfg.layout!r}, {scenario_of(cfg).num_followers} followers)")
        if ckpt is not None:
            probe = load_sb3_model(ckpt, cfg.algo)
            check_model_spaces(probe, odim, adim, what)
            model = load_sb3_model(ckpt, cfg.algo, env=venv)
            model.set_random_seed(cfg.seed + model.num_timesteps)
            vn = vecnormalize_of(venv)
            stats = ckpt.with_name(ckpt.name.replace("model_", "vecnormalize_").replace(".zip", ".json"))
            if vn is not None and stats.exists():
                set_vecnormalize_stats(vn, read_json(stats))
        else:
            model = new_model(cfg, venv)
            check_model_spaces(model, odim, adim, what)
        start_steps = int(model.num_timesteps)
        write_config(cfg, status="training", started_from=str(ckpt) if ckpt else None,
                     start_timesteps=start_steps)
        # one log segment per (re)start: SB3's CSV writer truncates its file
        logdir = Path(cfg.out) / "logs" / f"from_{start_steps:09d}"
        model.set_logger(configure(str(logdir), ["csv", "tensorboard"]))
        t0 = time.time()
        remaining = max(0, cfg.timesteps - start_steps)
        if remaining > 0:
            model.learn(remaining, callback=_callbacks(cfg, progress, venv),
                        reset_num_timesteps=ckpt is None, log_interval=1, tb_log_name="tb")
        wall = time.time() - t0
        out = Path(cfg.out)
        save_model(model, out / "model.zip", out)
        vn = vecnormalize_of(venv)
        if vn is not None:
            write_json(out / "vecnormalize.json", vecnormalize_stats(vn))
        steps = int(model.num_timesteps) - start_steps
        export_model(model, venv, cfg, out, {"num_timesteps": int(model.num_timesteps)})
        shutil.rmtree(out / ".selection", ignore_errors=True)
        write_config(cfg, status="done", started_from=str(ckpt) if ckpt else None,
                     start_timesteps=start_steps, num_timesteps=int(model.num_timesteps),
                     wall_time_s=wall, steps_per_s=steps / wall if wall > 0 else None,
                     best=str(out / "best") if (out / "best").exists() else None)
        venv.close()
        return model
