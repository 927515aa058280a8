"""Training: one :func:`train` entry point for every method (SB3 PPO/SAC/TD3, or BC), and
for RLlib (``framework="rllib"``, :mod:`~uav_attitude_env.agents.rllib`) and the fast
trainers (``framework="fast"``: PPO, :mod:`~uav_attitude_env.agents.fast_ppo`; SAC,
:mod:`~uav_attitude_env.agents.fast_sac`; the trainer of a (framework, algo) pair is
:func:`~uav_attitude_env.agents.constants.trainer_of`).

Methods (``TrainConfig.method``, what is learned; environments in
:mod:`~uav_attitude_env.agents.sb3.envs`): ``actor`` (a network acting directly),
``residual`` (expert + learned residual), ``gains`` (the action schedules the expert's
gains) and ``bc`` (behaviour cloning + DAgger, :mod:`~uav_attitude_env.agents.methods.bc`).
Layouts (``TrainConfig.layout``): ``centralized`` (one network for the team, inputs
``D·N``) or ``shared`` (parameter sharing: one network applied to every follower); the
allowed pairs are :data:`~uav_attitude_env.agents.constants.METHOD_LAYOUTS`.

Outputs in ``cfg.out``:

* ``config.json`` — the full config, written before training and updated at the end
  (status, step counts, wall time, throughput);
* ``agent.json`` + ``policy.pt`` — the final agent, exported in the safe format
  (:mod:`~uav_attitude_env.agents.saved.format`) that ``uav-attitude evaluate OUT`` reads;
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

from pathlib import Path
from typing import Any

from uav_attitude_env.agents.config import ALGO_DEFAULTS, TrainConfig, scenario_of
from uav_attitude_env.agents.constants import trainer_of

__all__ = ["train", "check_train_budget"]


def check_train_budget(cfg: TrainConfig) -> None:
    """The memory/time budget of a run (:mod:`uav_attitude_env.budget`): env copies ×
    followers, plus the rollout (PPO: ``n_steps`` per copy) or replay buffer (SAC/TD3:
    ``buffer_size`` shared by the copies)."""
    from uav_attitude_env.budget import check_training

    kw = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    buf = int(kw["n_steps"]) if "n_steps" in kw else -(-int(kw["buffer_size"]) // cfg.n_envs)
    check_training(cfg.n_envs, scenario_of(cfg).num_followers, cfg.timesteps, buf)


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
        ValueError: a checkpoint whose spaces do not match the scenario/method, a seed that
            is a suite test seed, or a bad config.
    """
    from uav_attitude_env.registry import import_attr

    check_train_budget(cfg)
    options: dict[str, Any] = {}
    if resume not in (None, False):
        if cfg.framework != "sb3":
            raise ValueError(f"resume: not supported with framework {cfg.framework!r} (start "
                             "a new run)")
        options.update(resume=resume, trust_pickle=trust_pickle)
    if address is not None:
        if cfg.framework != "rllib":
            raise ValueError("address: only used with framework 'rllib'")
        options["address"] = address
    trainer = import_attr(trainer_of(cfg.framework, cfg.algo))
    return trainer(cfg, progress=progress, overwrite=overwrite, **options)
