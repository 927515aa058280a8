"""Training: one config dataclass, one :func:`train` entry point for every mode.

Modes (``TrainConfig.mode``):

=============  ====================================================================
``centralized``  SB3 on :class:`~uav_attitude_env.gym_env.CoopAttitudeEnv`: obs ``21·N``,
               action ``3·N`` (normalised torques), team reward.
``shared``     parameter sharing: one VecEnv slot per (env copy, follower), obs 21,
               action 3, the follower's own reward; one network for every follower.
``residual``   residual RL on the FNTSMC expert (:mod:`agents.residual`), torque =
               expert + ``residual_scale``·a·u_max; ``layout`` ``shared`` (default,
               obs 24 per follower) or ``centralized`` (obs ``24·N``).
``gains``      the action picks the expert's gains each step (:mod:`agents.gains`),
               centralised obs ``21·N``, action one gain vector for the team.
``bc``         behaviour cloning of the expert (:mod:`agents.bc`), centralised; the
               SB3 ``algo`` only supplies the actor network and the file format.
=============  ====================================================================

``timesteps`` counts SB3 environment steps, i.e. **slot** steps: in ``shared`` and
shared ``residual`` mode one joint control step of N followers counts N times. For
``bc`` it counts gradient steps.

Outputs in ``out``: ``config.json`` (the full config, written before training and
updated at the end), ``model.zip``, ``checkpoints/model_<steps>_steps.zip`` every
``checkpoint_freq`` steps, ``logs/progress.csv`` (SB3's CSV logger) and TensorBoard event
files in ``logs/``. ``resume`` continues from a checkpoint: the step count goes on from
the checkpoint's ``num_timesteps`` up to ``timesteps`` (the total). Off-policy replay
buffers are not checkpointed: a resumed SAC/TD3 run starts with an empty buffer.

Seeds: ``seed`` seeds SB3 (torch, action noise) and the env copies, copy ``c`` getting
``seed + c`` (per slot, ``seed + slot``: distinct for every copy). Training runs inside
the evaluation suite's ``training_context()``, and seeds that are suite test seeds are
refused.
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.policies import ALGO_NAMES, algo_class, check_model_spaces, load_model

from uav_attitude_env.task import OBS_DIM

__all__ = ["MODES", "LAYOUTS", "TrainConfig", "train", "make_vec_env_for", "latest_checkpoint",
           "load_config"]

MODES = ("centralized", "shared", "residual", "gains", "bc")
LAYOUTS = ("centralized", "shared")

#: algorithm defaults (overridden by ``TrainConfig.algo_kwargs``)
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 1024, "batch_size": 256, "n_epochs": 10, "gamma": 0.99,
            "learning_rate": 3e-4, "gae_lambda": 0.95, "clip_range": 0.2},
    "sac": {"learning_starts": 1000, "buffer_size": 200_000, "batch_size": 256,
            "gamma": 0.99, "learning_rate": 3e-4, "train_freq": 1, "gradient_steps": 1},
    "td3": {"learning_starts": 1000, "buffer_size": 200_000, "batch_size": 256,
            "gamma": 0.99, "learning_rate": 1e-3, "train_freq": 1, "gradient_steps": 1},
}


@dataclass
class TrainConfig:
    """Everything that defines a training run (saved as ``config.json``).

    Attributes:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        mode: one of :data:`MODES`.
        scenario: scenario-table name.
        scenario_overrides: ``make_scenario`` overrides (e.g. ``{"horizon": 10.0}``).
        timesteps: total training steps (see module docstring).
        out: output directory.
        seed: SB3 and env seed (env copy c gets seed + c).
        n_envs: env copies.
        layout: ``centralized``/``shared``; for ``residual`` only (others are fixed).
        residual_scale: residual authority as a fraction of the torque limit.
        residual_penalty: training-only cost ``w·dt·‖a‖²`` on the residual (see
            :class:`~agents.residual.ResidualParallelEnv`).
        residual_gate: ε of :func:`agents.residual.error_gate` (None: no gate).
        gain_bounds: ``{gain: ratio}`` for gain tuning (None: the defaults).
        expert, expert_kwargs: the classical expert (residual, gains, bc).
        net_arch: hidden layer sizes of actor and critic.
        log_std_init: PPO initial log std (None: SB3 default 0; residual default −1.5).
        algo_kwargs: extra SB3 constructor arguments.
        checkpoint_freq: steps between checkpoints.
        bc_episodes, bc_batch_size, bc_lr, dataset, dagger_rounds: behaviour cloning (see
            :mod:`agents.bc`).
        policy_id: leaderboard name (default ``"<algo>-<mode>"``).
    """

    algo: str = "ppo"
    mode: str = "centralized"
    scenario: str = "paper2022"
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    timesteps: int = 100_000
    out: str = "runs/agent"
    seed: int = 0
    n_envs: int = 4
    layout: str | None = None
    residual_scale: float = 0.1
    residual_penalty: float = 0.0
    residual_gate: float | None = None
    gain_bounds: dict[str, float] | None = None
    expert: str = "fntsmc"
    expert_kwargs: dict[str, Any] = field(default_factory=dict)
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    log_std_init: float | None = None
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    checkpoint_freq: int = 50_000
    bc_episodes: int = 20
    bc_batch_size: int = 256
    bc_lr: float = 1e-3
    dataset: str | None = None
    dagger_rounds: int = 0
    policy_id: str | None = None

    def __post_init__(self) -> None:
        if self.algo not in ALGO_NAMES:
            raise ValueError(f"unknown algo {self.algo!r}; valid algos are {list(ALGO_NAMES)}")
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; valid modes are {list(MODES)}")
        if self.layout is None:
            self.layout = {"shared": "shared", "residual": "shared"}.get(self.mode, "centralized")
        if self.layout not in LAYOUTS:
            raise ValueError(f"unknown layout {self.layout!r}; valid layouts are {list(LAYOUTS)}")
        fixed = {"centralized": "centralized", "shared": "shared", "gains": "centralized",
                 "bc": "centralized"}
        if self.mode in fixed and self.layout != fixed[self.mode]:
            raise ValueError(f"mode {self.mode!r} needs layout {fixed[self.mode]!r}, got {self.layout!r}")
        for name in ("timesteps", "n_envs", "checkpoint_freq", "bc_episodes", "bc_batch_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {v!r}")
        if not (np.isfinite(self.residual_scale) and self.residual_scale > 0):
            raise ValueError(f"residual_scale: must be a finite number > 0, got {self.residual_scale!r}")
        if not (np.isfinite(self.residual_penalty) and self.residual_penalty >= 0):
            raise ValueError(f"residual_penalty: must be a finite number >= 0, got {self.residual_penalty!r}")
        if self.residual_gate is not None and not (np.isfinite(self.residual_gate)
                                                   and self.residual_gate > 0):
            raise ValueError(f"residual_gate: must be None or a number > 0, got {self.residual_gate!r}")
        if self.dagger_rounds < 0:
            raise ValueError(f"dagger_rounds: must be >= 0, got {self.dagger_rounds}")
        if self.policy_id is None:
            self.policy_id = f"{self.algo}-{self.mode}" if self.mode != "bc" else "bc"
        if self.log_std_init is None and self.mode == "residual" and self.algo == "ppo":
            self.log_std_init = -1.5  # small exploration around the expert

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - valid)
        if unknown:
            raise ValueError(f"TrainConfig: unknown key(s) {unknown}; valid keys are {sorted(valid)}")
        return cls(**d)


def load_config(out: str | Path) -> dict[str, Any]:
    """The saved ``config.json`` of a run directory (as a dict, with run metadata)."""
    p = Path(out) / "config.json"
    if not p.exists():
        raise FileNotFoundError(f"no config.json in {out}")
    return json.loads(p.read_text())


# ======================================================================================
# Environments
# ======================================================================================


def _scenario_obj(cfg: TrainConfig):
    """The training scenario; overrides are JSON as in suites (nested dicts replace
    dataclass fields, e.g. ``{"reward_weights": {"effort": 0.1}}``)."""
    from uav_attitude_env.scenario import make_scenario

    return make_scenario(cfg.scenario, **cfg.scenario_overrides)


def make_vec_env_for(cfg: TrainConfig):
    """The training VecEnv of a config (wrapped in ``VecMonitor``); not yet seeded.

    Returns:
        ``(vec_env, obs_dim, act_dim)`` with the per-slot dimensions.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    scen = _scenario_obj(cfg)
    n = scen.num_followers
    if cfg.mode in ("centralized", "bc"):
        from uav_attitude_env.gym_env import CoopAttitudeEnv

        venv = DummyVecEnv([lambda: CoopAttitudeEnv(scen)] * cfg.n_envs)
        dims = (OBS_DIM * n, 3 * n)
    elif cfg.mode == "shared":
        from uav_attitude_env.agents.vec_env import SharedPolicyVecEnv

        venv = SharedPolicyVecEnv(scen, cfg.n_envs)
        dims = (OBS_DIM, 3)
    elif cfg.mode == "residual":
        from uav_attitude_env.agents.residual import EXPERT_FEATURES, ResidualParallelEnv

        from uav_attitude_env.gym_env import CentralizedEnv

        def make_res():
            return ResidualParallelEnv(scen, cfg.residual_scale, cfg.expert, cfg.expert_kwargs,
                                       penalty=cfg.residual_penalty, gate=cfg.residual_gate)

        d = OBS_DIM + EXPERT_FEATURES
        if cfg.layout == "shared":
            from uav_attitude_env.agents.residual_vec import ResidualVecEnv

            venv = ResidualVecEnv(scen, cfg.n_envs, cfg.residual_scale, cfg.expert,
                                  cfg.expert_kwargs, penalty=cfg.residual_penalty,
                                  gate=cfg.residual_gate)
            dims = (d, 3)
        else:
            venv = DummyVecEnv([lambda: CentralizedEnv(make_res())] * cfg.n_envs)
            dims = (d * n, 3 * n)
    elif cfg.mode == "gains":
        from uav_attitude_env.agents.gains import GainEnv

        venv = DummyVecEnv([lambda: GainEnv(scen, cfg.gain_bounds, cfg.expert,
                                            cfg.expert_kwargs)] * cfg.n_envs)
        dims = (OBS_DIM * n, venv.action_space.shape[0])
    else:  # pragma: no cover - validated in TrainConfig
        raise ValueError(f"unknown mode {cfg.mode!r}")
    return VecMonitor(venv), dims[0], dims[1]


def _check_seeds(cfg: TrainConfig, n_slots: int) -> None:
    try:
        from uav_attitude_env.suites import SUITES
    except ImportError:  # evaluation not installed: nothing to guard
        return
    seeds = range(cfg.seed, cfg.seed + n_slots)
    for suite in SUITES.values():
        bad = [s for s in seeds if suite.is_test_seed(s)]
        if bad:
            raise ValueError(f"seed: env seeds {bad[:3]}... are test seeds of suite "
                             f"{suite.name!r}; choose a training seed (e.g. 0-99)")


def _training_context():
    try:
        from uav_attitude_env.suites import training_context
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return training_context()


# ======================================================================================
# Checkpoints
# ======================================================================================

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


def _resolve_resume(cfg: TrainConfig, resume: str | Path | bool | None) -> Path | None:
    if resume in (None, False):
        return None
    if resume is True or resume == "latest":
        return latest_checkpoint(cfg.out)
    p = Path(resume)
    if not p.exists():
        raise FileNotFoundError(f"resume: checkpoint {p} does not exist")
    return p


def _callbacks(cfg: TrainConfig, progress: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoint(BaseCallback):
        """Save ``checkpoints/model_<num_timesteps>_steps.zip`` every ``freq`` steps."""

        def __init__(self, freq: int, path: Path) -> None:
            super().__init__()
            self.freq, self.path = freq, path
            self._next = 0

        def _on_training_start(self) -> None:
            self._next = (self.num_timesteps // self.freq + 1) * self.freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self.path.mkdir(parents=True, exist_ok=True)
                self.model.save(str(self.path / f"model_{self.num_timesteps}_steps.zip"))
                self._next = (self.num_timesteps // self.freq + 1) * self.freq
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

    cbs = [Checkpoint(cfg.checkpoint_freq, Path(cfg.out) / "checkpoints"), FinalDump()]
    if progress:
        cbs.append(Progress(cfg.timesteps))
    return cbs


# ======================================================================================
# Training
# ======================================================================================


def _new_model(cfg: TrainConfig, venv):
    cls = algo_class(cfg.algo)
    kw = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    pk = dict(kw.pop("policy_kwargs", {}) or {})
    pk.setdefault("net_arch", list(cfg.net_arch))
    if cfg.algo == "ppo" and cfg.log_std_init is not None:
        pk.setdefault("log_std_init", float(cfg.log_std_init))
    if cfg.algo == "td3" and "action_noise" not in kw:
        from stable_baselines3.common.noise import NormalActionNoise

        d = venv.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(d), 0.1 * np.ones(d))
    if cfg.algo == "ppo":
        total = kw["n_steps"] * venv.num_envs
        if kw["batch_size"] > total:
            kw["batch_size"] = total
    return cls("MlpPolicy", venv, seed=cfg.seed, device="cpu", verbose=0, policy_kwargs=pk, **kw)


def _write_config(cfg: TrainConfig, **meta: Any) -> None:
    from uav_attitude_env import __version__

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    d = {**cfg.to_dict(), "package_version": __version__, **meta}
    if "gain_bounds" in d and d["gain_bounds"] is None and cfg.mode == "gains":
        from uav_attitude_env.agents.gains import DEFAULT_GAIN_BOUNDS

        d["gain_bounds"] = dict(DEFAULT_GAIN_BOUNDS)
    tmp = out / "config.json.tmp"
    tmp.write_text(json.dumps(d, indent=2, default=_json_default))
    tmp.replace(out / "config.json")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _check_resume_config(cfg: TrainConfig) -> None:
    p = Path(cfg.out) / "config.json"
    if not p.exists():
        return
    old = json.loads(p.read_text())
    for key in ("algo", "mode", "layout", "scenario"):
        if key in old and old[key] != getattr(cfg, key):
            raise ValueError(f"resume: {cfg.out} was trained with {key}={old[key]!r}, "
                             f"not {getattr(cfg, key)!r}")


def _prepare_out(cfg: TrainConfig, overwrite: bool) -> None:
    out = Path(cfg.out)
    if not (out / "config.json").exists():
        return
    if not overwrite:
        raise FileExistsError(f"{out} already holds a training run (config.json); use "
                              "resume to continue it, overwrite to replace it, or another out")
    import shutil

    for name in ("checkpoints", "logs"):
        shutil.rmtree(out / name, ignore_errors=True)
    for name in ("model.zip", "config.json", "bc_summary.json"):
        (out / name).unlink(missing_ok=True)


def train(cfg: TrainConfig, resume: str | Path | bool | None = None, progress: bool = True,
          overwrite: bool = False):
    """Train (or resume) an agent; returns the SB3 model. See the module docstring.

    Args:
        cfg: the run's configuration.
        resume: None/False (new run), True/``"latest"`` (latest checkpoint in
            ``cfg.out``), or a checkpoint path.
        progress: show a tqdm progress bar.
        overwrite: a new run may replace an earlier run in ``cfg.out`` (its checkpoints,
            logs, model and config are deleted; a BC ``expert_data`` directory is kept).

    Raises:
        FileExistsError: a new run into a directory that holds one, without ``overwrite``.
        FileNotFoundError: resume from a missing checkpoint.
        ValueError: a checkpoint whose spaces do not match the scenario/mode, a seed that
            is a suite test seed, or a bad config.
    """
    import torch

    torch.set_num_threads(max(1, min(torch.get_num_threads(), 2)))
    ckpt = _resolve_resume(cfg, resume)
    if ckpt is not None:
        _check_resume_config(cfg)
    else:
        _prepare_out(cfg, overwrite)
    with _training_context():
        if cfg.mode == "bc":
            from uav_attitude_env.agents.bc import train_bc

            return train_bc(cfg, ckpt, progress)
        from stable_baselines3.common.logger import configure

        venv, odim, adim = make_vec_env_for(cfg)
        _check_seeds(cfg, cfg.n_envs)
        what = (f"scenario {cfg.scenario!r} in mode {cfg.mode!r} "
                f"(layout {cfg.layout!r}, {_scenario_obj(cfg).num_followers} followers)")
        if ckpt is not None:
            probe = load_model(ckpt, cfg.algo)
            check_model_spaces(probe, odim, adim, what)
            model = load_model(ckpt, cfg.algo, env=venv)
            model.set_random_seed(cfg.seed + model.num_timesteps)
        else:
            model = _new_model(cfg, venv)
            check_model_spaces(model, odim, adim, what)
        start_steps = int(model.num_timesteps)
        _write_config(cfg, status="training", started_from=str(ckpt) if ckpt else None,
                      start_timesteps=start_steps)
        # one log segment per (re)start: SB3's CSV writer truncates its file
        logdir = Path(cfg.out) / "logs" / f"from_{start_steps:09d}"
        model.set_logger(configure(str(logdir), ["csv", "tensorboard"]))
        t0 = time.time()
        remaining = max(0, cfg.timesteps - start_steps)
        if remaining > 0:
            model.learn(remaining, callback=_callbacks(cfg, progress),
                        reset_num_timesteps=ckpt is None, log_interval=1,
                        tb_log_name="tb")
        model.save(str(Path(cfg.out) / "model.zip"))
        _write_config(cfg, status="done", started_from=str(ckpt) if ckpt else None,
                      start_timesteps=start_steps, num_timesteps=int(model.num_timesteps),
                      wall_time_s=time.time() - t0)
        venv.close()
        return model
