"""stable-baselines3 glue: the algorithm classes, building a model from a config,
exporting it as a safe agent, and reading a trusted ``model.zip`` back.

Shared by the SB3 trainer (:mod:`~uav_attitude_env.agents.sb3.training`) and behaviour
cloning (:mod:`~uav_attitude_env.agents.methods.bc`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from uav_attitude_env.agents.config import (
    ALGO_CLASSES,
    ALGO_DEFAULTS,
    ALGO_KWARGS,
    TrainConfig,
    description_of,
)
from uav_attitude_env.agents.saved.format import save_agent
from uav_attitude_env.agents.sb3.envs import vecnormalize_of, vecnormalize_stats

__all__ = ["algo_class", "check_model_spaces", "load_sb3_model", "actor_from_sb3",
           "new_model", "export_model", "algo_kwargs_of"]


def algo_class(name: str):
    """The SB3 class of an algorithm name (``ValueError`` naming the valid ones)."""
    if name not in ALGO_CLASSES:
        raise ValueError(f"unknown algo {name!r}; valid algos are {list(ALGO_CLASSES)}")
    from uav_attitude_env.registry import import_attr

    return import_attr(ALGO_CLASSES[name])


def check_model_spaces(model: Any, obs_dim: int, act_dim: int, what: str) -> None:
    """Raise ``ValueError`` if the model's spaces are not ``(obs_dim,)`` → ``(act_dim,)``."""
    osh = tuple(model.observation_space.shape)
    ash = tuple(model.action_space.shape)
    if osh != (obs_dim,) or ash != (act_dim,):
        raise ValueError(
            f"model spaces do not match {what}: model has observation {osh} and action {ash}, "
            f"expected observation ({obs_dim},) and action ({act_dim},)")


def load_sb3_model(model_path: str | Path, algo: str, env: Any = None) -> Any:
    """Load an SB3 model on the CPU (unpickles: trusted files only)."""
    import torch

    torch.set_num_threads(1)
    return algo_class(algo).load(str(model_path), env=env, device="cpu")


def actor_from_sb3(model: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(actor spec, {name: tensor})`` of a stable-baselines3 PPO, SAC or TD3 model's
    deterministic actor, in :func:`make_mlp_actor`'s layout."""
    import torch

    pol = model.policy
    name = type(model).__name__
    # by the policy's structure, so registered algorithms with these policies export too
    if hasattr(pol, "mlp_extractor") and hasattr(pol, "action_net"):  # PPO, A2C
        hidden = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in pol.mlp_extractor.policy_net
                if not isinstance(m, torch.nn.Linear)}
        linears, output = hidden + [pol.action_net], "clip"
    elif hasattr(getattr(pol, "actor", None), "latent_pi"):  # SAC
        hidden = [m for m in pol.actor.latent_pi if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in pol.actor.latent_pi if not isinstance(m, torch.nn.Linear)}
        linears, output = hidden + [pol.actor.mu], "tanh"
    elif hasattr(getattr(pol, "actor", None), "mu"):  # TD3
        mods = list(pol.actor.mu)
        linears = [m for m in mods if isinstance(m, torch.nn.Linear)]
        acts = {type(m).__name__ for m in mods[:-1] if not isinstance(m, torch.nn.Linear)}
        output = "tanh"
    else:
        raise ValueError(f"cannot export a {name} model (PPO, SAC and TD3 are supported)")
    if acts - {"Tanh", "ReLU"} or len(acts) > 1:
        raise ValueError(f"cannot export activations {sorted(acts)}")
    activation = "relu" if acts == {"ReLU"} else "tanh"
    sizes = [linears[0].in_features] + [m.out_features for m in linears]
    tensors = {}
    for k, lin in enumerate(linears):
        tensors[f"net.{2 * k}.weight"] = lin.weight.detach().cpu().clone()
        tensors[f"net.{2 * k}.bias"] = lin.bias.detach().cpu().clone()
    return {"sizes": sizes, "activation": activation, "output": output}, tensors


def algo_kwargs_of(cfg: TrainConfig, venv: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(constructor kwargs, policy_kwargs)`` of a config for its algorithm."""
    import torch

    kw = {**ALGO_DEFAULTS[cfg.algo], **cfg.algo_kwargs}
    pk: dict[str, Any] = {"net_arch": list(cfg.net_arch)}
    if cfg.activation is not None:
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation]
    on_policy = "n_steps" in kw
    if on_policy and cfg.log_std_init is not None:
        pk["log_std_init"] = float(cfg.log_std_init)
    if "action_noise_std" in ALGO_KWARGS[cfg.algo]:
        from stable_baselines3.common.noise import NormalActionNoise

        std = float(kw.pop("action_noise_std", 0.1))
        d = venv.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(d), std * np.ones(d))
    if on_policy and "batch_size" in kw:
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
    agent (``agent.json`` + ``policy.pt``, :mod:`~uav_attitude_env.agents.saved.format`) in ``out``."""
    actor, tensors = actor_from_sb3(model)
    vn = vecnormalize_of(venv)
    norm = None
    if vn is not None and vn.norm_obs:
        st = vecnormalize_stats(vn)
        norm = {"mean": st["obs_mean"], "var": st["obs_var"], "clip": st["clip_obs"],
                "epsilon": st["epsilon"]}
    desc = {**description_of(cfg), **(extra or {})}
    return save_agent(out, desc, actor, tensors, norm)
