"""Behaviour cloning (and DAgger) of the classical expert, in torch.

**Data.** A native expert dataset (:mod:`uav_attitude_env.data`): ``TrainConfig.dataset``
if given, else one is generated into ``OUT/expert_data`` with the data module
(``generate_native``; ``bc_episodes`` episodes, seeds ``seed, seed+1, …``, training seeds
only). Inputs are the followers' observations concatenated (``21·N``, centralised: the
expert's law (C) couples all followers); targets are the expert's normalised commands
``clip(u / u_max, −1, 1)`` (``3·N``), which is what the env applies after clipping.

**Model.** The actor of an SB3 model (``TrainConfig.algo``, default PPO ``MlpPolicy``)
built on the centralised env, trained by mean-squared error between its deterministic
action and the target with Adam (``bc_lr``, minibatches of ``bc_batch_size``). Saving the
SB3 model keeps one file format for every agent, so ``load_policy`` and the evaluation
CLI treat BC like any other agent, and the model can be fine-tuned by RL later.
``timesteps`` counts gradient steps; ``model.num_timesteps`` records them so resuming
continues the count (the Adam state restarts on resume).

**DAgger** (``dagger_rounds > 0``): the gradient steps are split into ``1 + rounds``
phases; after each phase the current policy is rolled out on ``bc_episodes`` fresh
training seeds (``seed + 1000·round + k``) while the expert runs alongside as a labeller,
its observer kept in sync with the torque the learner applied
(:func:`agents.methods.residual.sync_applied_torque`); the labelled states are added to the data.

A memoryless network cannot reproduce the expert's disturbance observer (the
disturbance depends on time, which is not observed), so expect a steady-state error;
the results page reports it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.agents.config import scenario_of, write_config
from uav_attitude_env.agents.methods.residual import make_expert, sync_applied_torque
from uav_attitude_env.agents.runs import save_model
from uav_attitude_env.agents.saved.loading import ActorPolicy
from uav_attitude_env.agents.sb3.envs import make_vec_env_for
from uav_attitude_env.agents.sb3.model import (
    check_model_spaces,
    export_model,
    load_sb3_model,
    new_model,
)

from uav_attitude_env.io import write_json
from uav_attitude_env.policy import Policy
from uav_attitude_env.task import OBS_DIM

__all__ = ["dataset_arrays", "expert_dataset", "DaggerLabeller", "fit", "train_bc"]


def dataset_arrays(path: str | Path) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``(X (M, 21N), Y (M, 3N))`` from a native dataset: joint obs and clipped actions."""
    from uav_attitude_env.data.native import load_dataset

    ds = load_dataset(path)
    if ds.num_episodes == 0:
        raise ValueError(f"dataset {path}: no complete episodes")
    xs, ys = [], []
    for ep in ds:
        obs = np.asarray(ep["observations"], dtype=np.float32)
        act = np.asarray(ep["actions"], dtype=np.float32)
        T = act.shape[0]
        xs.append(obs[:T].reshape(T, -1))
        ys.append(np.clip(act, -1.0, 1.0).reshape(T, -1))
    return np.concatenate(xs), np.concatenate(ys)


def expert_dataset(cfg: Any, progress: bool = True) -> Path:
    """The dataset directory BC uses (generated into ``OUT/expert_data`` if needed)."""
    if cfg.dataset:
        p = Path(cfg.dataset)
        if not (p / "meta.json").exists():
            raise FileNotFoundError(f"dataset {p}: no meta.json (not a native dataset)")
        return p
    out = Path(cfg.out) / "expert_data"
    if cfg.expert_kwargs:
        raise ValueError("bc: generating data for an expert with expert_kwargs is not supported; "
                         "generate a dataset with 'uav-attitude generate-data' and pass --dataset")
    from uav_attitude_env.data.generate import generate_native

    generate_native(cfg.expert, cfg.scenario, cfg.bc_episodes, out,
                    overrides=dict(cfg.scenario_overrides), seed_start=cfg.seed, workers=1,
                    progress=progress)
    return out


class DaggerLabeller(Policy):
    """Runs a learner and labels its states with the expert's command (DAgger).

    The expert's observer integrates the learner's applied torque, so its labels are those
    it would give in the learner's state with the learner's history.
    """

    def __init__(self, learner: Policy, expert: Policy) -> None:
        super().__init__(None)
        self.learner, self.expert = learner, expert
        self.labels: list[NDArray] = []

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        self.learner.reset_batch(nominals, seeds)
        self.expert.reset_batch(nominals, seeds)
        self._lim = np.stack([np.asarray(n.torque_limit, dtype=np.float64)
                              for n in nominals])[:, None, :]
        self.labels = []

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        ue = self.expert.act_batch(obs)
        ul = self.learner.act_batch(obs)
        lim = self._lim
        sync_applied_torque(self.expert, np.clip(ul, -lim, lim), np.clip(ue, -lim, lim))
        self.labels.append(np.clip(ue / lim, -1.0, 1.0).astype(np.float32))
        return ul


def fit(model: Any, X: NDArray, Y: NDArray, steps: int, start: int, cfg: Any,
        logger: Any = None, on_step: Any = None, val: tuple[NDArray, NDArray] | None = None,
        ) -> float:
    """Minimise ‖π(x) − y‖² over minibatches for gradient steps ``start … steps−1``.

    Returns the last training loss. ``on_step(k)`` is called after every step.
    """
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    opt = torch.optim.Adam(policy.parameters(), lr=cfg.bc_lr)
    rng = np.random.default_rng(cfg.seed + start)
    Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y)
    loss_v = float("nan")
    for k in range(start, steps):
        idx = torch.as_tensor(rng.integers(0, len(X), min(cfg.bc_batch_size, len(X))))
        pred = policy._predict(Xt[idx], deterministic=True)
        loss = torch.mean((pred - Yt[idx]) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
        loss_v = float(loss.detach())
        model.num_timesteps = k + 1
        if logger is not None and ((k + 1) % 100 == 0 or k + 1 == steps):
            logger.record("bc/loss", loss_v)
            if val is not None:
                with torch.no_grad():
                    vp = policy._predict(torch.as_tensor(val[0]), deterministic=True)
                    logger.record("bc/val_loss", float(torch.mean((vp - torch.as_tensor(val[1])) ** 2)))
            logger.record("time/total_timesteps", k + 1)
            logger.dump(k + 1)
        if on_step is not None:
            on_step(k + 1)
    policy.set_training_mode(False)
    return loss_v


class _ModelPredictor:
    """Deterministic actions of the (training) SB3 model, for the DAgger rollouts."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def __call__(self, x: NDArray) -> NDArray:
        a, _ = self.model.predict(np.asarray(x, dtype=np.float32), deterministic=True)
        return a


def _dagger_round(model: Any, cfg: Any, rnd: int) -> tuple[NDArray, NDArray]:
    """Roll the learner out on ``bc_episodes`` fresh training seeds (one batch) while the
    expert labels the visited states."""
    from uav_attitude_env.rollout import rollout_batched

    scen = scenario_of(cfg)
    lab = DaggerLabeller(ActorPolicy(_ModelPredictor(model), "centralized"),
                         make_expert(cfg.expert, None, **cfg.expert_kwargs))
    seeds = [cfg.seed + 1000 * rnd + k for k in range(cfg.bc_episodes)]
    trajs = rollout_batched(scen, lab, seeds, record=("observations",))
    labels = np.stack(lab.labels)  # (T, B, N, 3)
    xs, ys = [], []
    for b, tr in enumerate(trajs):
        T = tr.num_steps
        xs.append(tr.observations[:T].reshape(T, -1))
        ys.append(labels[:T, b].reshape(T, -1))
    return np.concatenate(xs), np.concatenate(ys)


def train_bc(cfg: Any, ckpt: Path | None = None, progress: bool = True) -> Any:
    """Behaviour cloning run for ``cfg`` (``method="bc"``); returns the SB3 model."""
    from stable_baselines3.common.logger import configure
    from uav_attitude_env.agents.runs import check_train_seeds

    cfg_n = scenario_of(cfg).num_followers
    venv, odim, adim = make_vec_env_for(cfg)
    check_train_seeds(list(range(cfg.seed, cfg.seed + cfg.bc_episodes)))
    what = f"scenario {cfg.scenario!r} with method 'bc' ({cfg_n} followers)"
    if ckpt is not None:
        check_model_spaces(load_sb3_model(ckpt, cfg.algo), odim, adim, what)
        model = load_sb3_model(ckpt, cfg.algo, env=venv)
    else:
        model = new_model(cfg, venv)
    start = int(model.num_timesteps)
    data = expert_dataset(cfg, progress)
    X, Y = dataset_arrays(data)
    if X.shape[1] != odim or Y.shape[1] != adim:
        raise ValueError(f"dataset {data}: has observations {X.shape[1:]} and actions {Y.shape[1:]}, "
                         f"expected ({odim},) and ({adim},) for {what}")
    nval = max(1, len(X) // 10)
    val = (X[-nval:], Y[-nval:])
    X, Y = X[:-nval], Y[:-nval]
    write_config(cfg, status="training", started_from=str(ckpt) if ckpt else None,
                  start_timesteps=start, dataset=str(data), dataset_transitions=int(len(X) + nval))
    logdir = Path(cfg.out) / "logs" / f"from_{start:09d}"
    logger = configure(str(logdir), ["csv", "tensorboard"])
    ckdir = Path(cfg.out) / "checkpoints"
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.timesteps, initial=start, unit="step", desc="bc", dynamic_ncols=True)

    def on_step(k: int) -> None:
        if bar is not None:
            bar.update(1)
        if k % cfg.checkpoint_freq == 0:
            save_model(model, ckdir / f"model_{k}_steps.zip", cfg.out)

    t0 = time.time()
    phases = 1 + cfg.dagger_rounds
    bounds = [start + (cfg.timesteps - start) * (p + 1) // phases for p in range(phases)]
    k0, loss = start, float("nan")
    for p, k1 in enumerate(bounds):
        loss = fit(model, X, Y, k1, k0, cfg, logger, on_step, val)
        k0 = k1
        if p < phases - 1:
            Xd, Yd = _dagger_round(model, cfg, p + 1)
            X, Y = np.concatenate([X, Xd]), np.concatenate([Y, Yd])
    if bar is not None:
        bar.close()
    model.num_timesteps = max(int(model.num_timesteps), start)
    save_model(model, Path(cfg.out) / "model.zip", cfg.out)
    export_model(model, venv, cfg, cfg.out, {"num_timesteps": int(model.num_timesteps)})
    write_config(cfg, status="done", started_from=str(ckpt) if ckpt else None,
                  start_timesteps=start, num_timesteps=int(model.num_timesteps),
                  wall_time_s=time.time() - t0, dataset=str(data),
                  dataset_transitions=int(len(X) + nval), final_loss=loss)
    venv.close()
    write_json(Path(cfg.out) / "bc_summary.json",
               {"final_train_loss": loss, "transitions": int(len(X) + nval),
                "obs_dim": OBS_DIM * cfg_n})
    return model
