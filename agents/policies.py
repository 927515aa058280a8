"""Stable-Baselines3 models as :class:`~uav_attitude_env.policy.Policy` objects.

A trained agent is a directory ``DIR`` with ``DIR/model.zip`` (the SB3 model) and
``DIR/config.json`` (the :class:`~agents.train.TrainConfig` that produced it). Checkpoints
``DIR/checkpoints/model_<steps>_steps.zip`` share the same ``config.json``.
:func:`load_policy` turns any of these paths into a :class:`Policy` that outputs torques
in N·m, so the evaluation suite scores a learned agent exactly like a baseline.

Layouts:

* ``centralized`` – one model sees the followers' observations concatenated
  (``21·N``) and outputs all actions (``3·N``); tied to the N it was trained with.
* ``shared`` – one model is applied to every follower's own observation (``21``) and
  outputs that follower's action (``3``), parameter sharing; works for any N.

Actions are normalised (``[−1, 1]`` per axis) and converted to torques with the nominal
torque limit, ``u = a ⊙ u_max``. Residual and gain-tuning agents wrap the expert
(:class:`~agents.residual.ResidualPolicy`, :class:`~agents.gains.GainPolicy`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import UnrecognizedAgent
from uav_attitude_env.scenario import NominalModel
from uav_attitude_env.task import OBS_DIM

__all__ = ["SB3Policy", "check_model_spaces", "resolve_agent_path", "load_model", "load_policy",
           "ALGO_NAMES", "algo_class"]

#: algorithm names accepted by training and loading
ALGO_NAMES = ("ppo", "sac", "td3")


def algo_class(name: str):
    """The SB3 class of an algorithm name (``ValueError`` naming the valid ones)."""
    if name not in ALGO_NAMES:
        raise ValueError(f"unknown algo {name!r}; valid algos are {list(ALGO_NAMES)}")
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[name]


def check_model_spaces(model: Any, obs_dim: int, act_dim: int, what: str) -> None:
    """Raise ``ValueError`` if the model's spaces are not ``(obs_dim,)`` → ``(act_dim,)``."""
    osh = tuple(model.observation_space.shape)
    ash = tuple(model.action_space.shape)
    if osh != (obs_dim,) or ash != (act_dim,):
        raise ValueError(
            f"model spaces do not match {what}: model has observation {osh} and action {ash}, "
            f"expected observation ({obs_dim},) and action ({act_dim},)")


class SB3Policy(Policy):
    """Direct (non-residual) SB3 policy; actions × nominal torque limit = torques (N·m).

    Args:
        model: a stable-baselines3 model (``predict`` with ``deterministic=True`` is used).
        layout: ``"centralized"`` or ``"shared"`` (module docstring).
        policy_id: leaderboard name.
        config: configuration recorded by :meth:`config` (the training config).
    """

    def __init__(self, model: Any, layout: str = "centralized", policy_id: str = "sb3",
                 config: dict[str, Any] | None = None, nominal: NominalModel | None = None) -> None:
        super().__init__(nominal)
        if layout not in ("centralized", "shared"):
            raise ValueError(f"layout: {layout!r} not in ['centralized', 'shared']")
        self.model = model
        self.layout = layout
        self.policy_id = policy_id
        self._config = dict(config or {})
        if layout == "shared":
            check_model_spaces(model, OBS_DIM, 3, "a shared (per-follower) policy")

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        n = nominals[0].num_followers
        if self.layout == "centralized":
            check_model_spaces(self.model, OBS_DIM * n, 3 * n,
                               f"a scenario with {n} followers (centralized layout)")
        self._lim = np.stack([np.asarray(m.torque_limit, dtype=np.float64)
                              for m in nominals])[:, None, :]

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        if nominals is not None:
            for k, b in enumerate(np.flatnonzero(np.asarray(mask, dtype=bool))):
                self._lim[b, 0] = np.asarray(list(nominals)[k].torque_limit, dtype=np.float64)

    def predict_normalized(self, x: NDArray) -> NDArray[np.float64]:
        """Deterministic normalised actions in [−1, 1] for model inputs ``x``."""
        a, _ = self.model.predict(np.asarray(x, dtype=np.float32), deterministic=True)
        return np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        obs = np.asarray(obs, dtype=np.float32)
        B, N = obs.shape[:2]
        if self.layout == "centralized":
            check_model_spaces(self.model, OBS_DIM * N, 3 * N,
                               f"observations of {N} followers (centralized layout)")
            a = self.predict_normalized(obs.reshape(B, -1))
        else:
            a = self.predict_normalized(obs.reshape(B * N, -1))
        return a.reshape(B, N, 3) * self._lim

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "layout": self.layout, **self._config}


def resolve_agent_path(path: str | Path) -> tuple[Path, Path]:
    """``(model.zip, config.json)`` of an agent directory, model file or checkpoint file.

    Raises:
        UnrecognizedAgent: (a ``ValueError``) naming the missing file.
    """
    p = Path(path)
    if p.is_dir():
        model, cfg = p / "model.zip", p / "config.json"
    else:
        model = p if p.suffix == ".zip" else p.with_suffix(".zip")
        cfg = model.parent / "config.json"
        if not cfg.exists() and model.parent.name == "checkpoints":
            cfg = model.parent.parent / "config.json"
    if not model.exists():
        raise UnrecognizedAgent(f"no agent model at {model}")
    if not cfg.exists():
        raise UnrecognizedAgent(f"no agent config {cfg} (saved beside model.zip by "
                                "'uav-attitude train')")
    return model, cfg


def load_model(model_path: str | Path, algo: str, env: Any = None) -> Any:
    """Load an SB3 model on the CPU (optionally attached to ``env``)."""
    import torch

    torch.set_num_threads(1)
    return algo_class(algo).load(str(model_path), env=env, device="cpu")


def _predictor(model: Any, what: str):
    """``x -> deterministic action`` with a shape check that names the mismatch."""
    shape = tuple(model.observation_space.shape)

    def predict(x: NDArray) -> NDArray:
        x = np.asarray(x, dtype=np.float32)
        if x.shape[-len(shape):] != shape:
            raise ValueError(f"model spaces do not match {what}: model expects observations "
                             f"{shape}, got {x.shape} (trained for another number of followers?)")
        a, _ = model.predict(x, deterministic=True)
        return a

    return predict


def load_policy(path: str | Path) -> Policy:
    """A saved agent (``DIR``, ``DIR/model.zip`` or a checkpoint) as a :class:`Policy`.

    The saved ``config.json`` says how the model's actions become torques: ``mode``
    ``centralized``/``shared``/``bc`` → :class:`SB3Policy`; ``residual`` →
    :class:`~agents.residual.ResidualPolicy` around the saved expert; ``gains`` →
    :class:`~agents.gains.GainPolicy`. The returned policy outputs torques in N·m.

    Raises:
        UnrecognizedAgent: the model or its config is missing (a ``ValueError``).
        ValueError: the config is malformed or names an unknown mode/algo.
    """
    model_path, cfg_path = resolve_agent_path(path)
    try:
        cfg = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"agent config {cfg_path}: not valid JSON ({e})") from None
    for key in ("mode", "algo"):
        if key not in cfg:
            raise ValueError(f"agent config {cfg_path}: missing key {key!r}")
    mode, algo = cfg["mode"], cfg["algo"]
    model = load_model(model_path, algo)
    pid = cfg.get("policy_id") or f"{algo}-{mode}"
    layout = cfg.get("layout", "centralized")
    if mode in ("centralized", "shared", "bc"):
        return SB3Policy(model, layout, pid, cfg)
    if mode == "residual":
        from uav_attitude_env.agents.residual import EXPERT_FEATURES, ResidualPolicy, make_expert

        if layout == "shared":
            check_model_spaces(model, OBS_DIM + EXPERT_FEATURES, 3, "a shared residual policy")
        predictor = _predictor(model, f"residual ({layout}) inputs")
        expert = make_expert(cfg.get("expert", "fntsmc"), None, **cfg.get("expert_kwargs", {}))
        return ResidualPolicy(expert, predictor, float(cfg["residual_scale"]), layout, pid, cfg,
                              gate=cfg.get("residual_gate"))
    if mode == "gains":
        from uav_attitude_env.agents.gains import GainPolicy
        from uav_attitude_env.agents.residual import make_expert
        expert = make_expert(cfg.get("expert", "fntsmc"), None, **cfg.get("expert_kwargs", {}))
        return GainPolicy(expert, _predictor(model, "gain-tuning inputs"), cfg.get("gain_bounds"), pid, cfg)
    raise ValueError(f"agent config {cfg_path}: unknown mode {mode!r}")
