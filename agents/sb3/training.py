"""The stable-baselines3 trainer (``framework="sb3"``): PPO, SAC or TD3 on the VecEnv of
a config (:mod:`~uav_attitude_env.agents.sb3.envs`), with checkpoints, model selection
and a progress bar as SB3 callbacks; ``method="bc"`` goes to
:mod:`~uav_attitude_env.agents.methods.bc`. Called by
:func:`uav_attitude_env.agents.train.train` (outputs listed there).
"""

from __future__ import annotations

import csv
import shutil
import time
from pathlib import Path
from typing import Any

from uav_attitude_env.agents.config import TrainConfig, scenario_of, write_config
from uav_attitude_env.agents.constants import upgrade_settings
from uav_attitude_env.agents.runs import (
    check_resume,
    check_run_seeds,
    latest_checkpoint,
    prepare_out,
    record_snapshot,
    save_model,
    selection_round,
    snapshot_dir,
)
from uav_attitude_env.agents.sb3.envs import (
    make_vec_env_for,
    set_vecnormalize_stats,
    vecnormalize_of,
    vecnormalize_stats,
)
from uav_attitude_env.agents.sb3.model import (
    check_model_spaces,
    export_model,
    load_sb3_model,
    new_model,
)

from uav_attitude_env.io import read_json, write_json

__all__ = ["train_sb3"]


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
    old = upgrade_settings(read_json(p), warn=False)  # a run from before method/layout
    for key in ("algo", "method", "layout", "scenario", "frame_stack", "normalize_obs"):
        if key in old and old[key] != getattr(cfg, key):
            raise ValueError(f"resume: {cfg.out} was trained with {key}={old[key]!r}, "
                             f"not {getattr(cfg, key)!r}")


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

    class Snapshot(BaseCallback):
        """Every ``snapshot_every`` steps, export the agent to ``snapshots/<steps>/`` and
        record its wall and CPU time (:func:`~uav_attitude_env.agents.runs.record_snapshot`)."""

        def __init__(self, every: int) -> None:
            super().__init__()
            self.every = every
            self._next, self._last = 0, -1
            self.t0, self.c0 = time.time(), time.process_time()

        def _on_training_start(self) -> None:
            self._next = (self.num_timesteps // self.every + 1) * self.every

        def _snapshot(self, force: bool = False) -> None:
            if self.num_timesteps >= self._next or (force and self.num_timesteps > self._last):
                wall, cpu = time.time() - self.t0, time.process_time() - self.c0
                export_model(self.model, venv, cfg, snapshot_dir(out, self.num_timesteps),
                             {"num_timesteps": self.num_timesteps})
                record_snapshot(out, self.num_timesteps, wall, cpu)
                self._last = self.num_timesteps
                self._next = (self.num_timesteps // self.every + 1) * self.every

        # a rollout starts after the update on the steps before it: the policy then is the
        # one trained on num_timesteps steps (during a rollout it is not yet updated)
        def _on_rollout_start(self) -> None:
            self._snapshot()

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            self._snapshot(force=True)

    class Progress(BaseCallback):
        """tqdm bar over the total step count (starts at the resumed count)."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = total
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step",
                            desc=f"{cfg.algo}/{cfg.method}", dynamic_ncols=True)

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
    if cfg.snapshot_every:
        cbs.append(Snapshot(cfg.snapshot_every))
    if cfg.select_every:
        cbs.append(Selection())
    if progress:
        cbs.append(Progress(cfg.timesteps))
    return cbs


def train_sb3(cfg: TrainConfig, progress: bool = True, overwrite: bool = False,
              resume: str | Path | bool | None = None, trust_pickle: bool = False):
    """Train (or resume) with stable-baselines3; returns the SB3 model (arguments as
    :func:`uav_attitude_env.agents.train.train`)."""
    import torch

    from uav_attitude_env.suites import training_context

    torch.set_num_threads(1)
    ckpt = _resolve_resume(cfg, resume)
    if ckpt is not None:
        check_resume(cfg.out, ckpt, trust_pickle)
        _check_resume_config(cfg)
    else:
        prepare_out(cfg, overwrite)
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    with training_context():
        check_run_seeds(cfg, range(cfg.seed, cfg.seed + cfg.n_envs))
        if cfg.method == "bc":
            from uav_attitude_env.agents.methods.bc import train_bc

            return train_bc(cfg, ckpt, progress)
        from stable_baselines3.common.logger import configure

        venv, odim, adim = make_vec_env_for(cfg)
        what = (f"scenario {cfg.scenario!r} with method {cfg.method!r} "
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
