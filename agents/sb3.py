"""stable-baselines3 glue: build a model from a config, export it as a safe agent.

Shared by :mod:`~uav_attitude_env.agents.train` and :mod:`~uav_attitude_env.agents.bc`
(neither imports the other's internals).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.actor import actor_from_sb3, save_agent
from uav_attitude_env.agents.config import ALGO_DEFAULTS, TrainConfig, description_of
from uav_attitude_env.agents.envs import vecnormalize_of, vecnormalize_stats
from uav_attitude_env.agents.policies import algo_class

__all__ = ["new_model", "export_model", "algo_kwargs_of"]


def algo_kwargs_of(cfg: TrainConfig, venv: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(constructor kwargs, policy_kwargs)`` of a config for its algorithm."""
    import torch

    kw = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    pk: dict[str, Any] = {"net_arch": list(cfg.net_arch)}
    if cfg.activation is not None:
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation]
    if cfg.algo == "ppo" and cfg.log_std_init is not None:
        pk["log_std_init"] = float(cfg.log_std_init)
    if cfg.algo == "td3":
        from stable_baselines3.common.noise import NormalActionNoise

        std = float(kw.pop("action_noise_std", 0.1))
        d = venv.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(d), std * np.ones(d))
    if cfg.algo == "ppo":
        total = kw["n_steps"] * venv.num_envs
        kw["batch_size"] = min(kw["batch_size"], total)
    if cfg.lr_schedule == "linear":
        lr0 = float(kw["learning_rate"])
        kw["learning_rate"] = _Linear(lr0)
    return kw, pk


class _Linear:
    """Learning rate ``lr0 · clip(progress_remaining, 0, 1)``. SB3 calls it with 1 → 0,
    but its last rollout can overshoot the budget (``n_steps · n_envs`` > what is left), so
    progress goes below 0; unclamped, that update would be a step of gradient ascent."""

    def __init__(self, lr0: float) -> None:
        self.lr0 = lr0

    def __call__(self, progress_remaining: float) -> float:
        return self.lr0 * min(1.0, max(0.0, float(progress_remaining)))


def new_model(cfg: TrainConfig, venv: Any) -> Any:
    """A fresh SB3 model for ``cfg`` on ``venv`` (CPU, seeded)."""
    kw, pk = algo_kwargs_of(cfg, venv)
    return algo_class(cfg.algo)("MlpPolicy", venv, seed=cfg.seed, device="cpu", verbose=0,
                                policy_kwargs=pk, **kw)


def export_model(model: Any, venv: Any, cfg: TrainConfig, out: str | Path,
                 extra: dict[str, Any] | None = None) -> Path:
    """Write ``model``'s deterministic actor (and VecNormalize statistics) as an exported
    agent (``agent.json`` + ``policy.pt``, :mod:`~uav_attitude_env.agents.actor`) in ``out``."""
    actor, tensors = actor_from_sb3(model)
    vn = vecnormalize_of(venv)
    norm = None
    if vn is not None and vn.norm_obs:
        st = vecnormalize_stats(vn)
        norm = {"mean": st["obs_mean"], "var": st["obs_var"], "clip": st["clip_obs"],
                "epsilon": st["epsilon"]}
    desc = {**description_of(cfg), **(extra or {})}
    return save_agent(out, desc, actor, tensors, norm)
