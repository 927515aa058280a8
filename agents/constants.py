"""The closed choices of training and of saved agents, written once.

Every module of this package (the config, the CLI, the saved-agent format, the loaders)
takes its lists from here. Plug-ins are data (``"module:attribute"`` strings, resolved by
:func:`uav_attitude_env.registry.import_attr`, like Gymnasium's ``entry_point``), so this module and
:mod:`~uav_attitude_env.agents.config` import no trainer.
"""

from __future__ import annotations

import warnings
from typing import Any

__all__ = ["METHODS", "LAYOUTS", "METHOD_LAYOUTS", "ACTOR_METHODS", "EXPERT_METHODS",
           "LEGACY_MODES", "split_mode", "upgrade_settings", "ALGO_NAMES", "FRAMEWORKS",
           "ACTIVATIONS", "OUTPUTS", "LR_SCHEDULES", "TRAINERS", "FRAMEWORK_CHECKS",
           "ALGO_TRAINERS", "trainer_of", "framework_check_of"]

#: what is learned (``TrainConfig.method``, ``agent.json``'s ``method``):
#:
#: * ``actor`` — a network acting directly, trained by RL from scratch;
#: * ``residual`` — a network adding a bounded residual torque to the classical expert's;
#: * ``gains`` — a network choosing the expert's gains at every control step;
#: * ``bc`` — a network acting directly, trained by behaviour cloning of the expert
#:   (with optional DAgger rounds).
METHODS = ("actor", "residual", "gains", "bc")
#: how the network's rows map onto followers: one row per env (``centralized``, inputs
#: ``D·N``, tied to the N it was trained with) or one row per follower (``shared``,
#: parameter sharing, any N)
LAYOUTS = ("centralized", "shared")
#: the allowed (method, layout) combinations: ``method -> its layouts``, the first being
#: the default when a config gives none
METHOD_LAYOUTS: dict[str, tuple[str, ...]] = {
    "actor": ("centralized", "shared"),
    "residual": ("shared", "centralized"),
    "gains": ("centralized",),
    "bc": ("centralized",),
}
#: the methods whose network acts directly (no expert at run time)
ACTOR_METHODS = ("actor", "bc")
#: the methods that wrap the classical expert
EXPERT_METHODS = ("residual", "gains")

#: the single word ``mode`` used before ``method`` and ``layout`` were split (saved-agent
#: format ``uav-attitude-agent/1``, ``config.json`` files and recipes written before it,
#: the deprecated ``--mode``): ``mode -> (method, layout)``; ``None`` for ``residual``,
#: which took its layout from the separate ``layout`` field
LEGACY_MODES: dict[str, tuple[str, str | None]] = {
    "centralized": ("actor", "centralized"),
    "shared": ("actor", "shared"),
    "residual": ("residual", None),
    "gains": ("gains", "centralized"),
    "bc": ("bc", "centralized"),
}


def split_mode(mode: Any, layout: Any = None) -> tuple[str, str]:
    """The ``(method, layout)`` of a legacy ``mode`` (:data:`LEGACY_MODES`), with the
    ``layout`` given beside it (``None``: the method's default).

    This is the one place the old word is mapped; the saved-agent migration
    (:func:`uav_attitude_env.agents.saved.format.upgrade_agent_v1`), old ``config.json``
    files and the deprecated ``mode`` setting all go through it.

    Raises:
        ValueError: an unknown mode, or a layout the mode does not allow (naming both).
    """
    if not isinstance(mode, str) or mode not in LEGACY_MODES:
        raise ValueError(f"mode: {mode!r} not in {list(LEGACY_MODES)}")
    method, fixed = LEGACY_MODES[mode]
    if layout is None:
        return method, fixed or METHOD_LAYOUTS[method][0]
    if fixed is not None and layout != fixed:
        raise ValueError(f"mode {mode!r} means layout {fixed!r}, got layout {layout!r}")
    if layout not in METHOD_LAYOUTS[method]:
        raise ValueError(f"layout: {layout!r} not in {list(METHOD_LAYOUTS[method])} for "
                         f"mode {mode!r}")
    return method, layout


def upgrade_settings(settings: dict[str, Any], *, warn: bool = True) -> dict[str, Any]:
    """``settings`` (a ``TrainConfig`` dict) with a legacy ``mode`` key replaced by
    ``method`` and ``layout`` (:func:`split_mode`); settings without one are returned as
    they are. ``warn`` emits a ``DeprecationWarning`` (the ``mode=`` setting and ``--mode``
    flag); reading a file written before the split (``warn=False``) does not.

    Raises:
        ValueError: an unknown mode, or a mode given together with ``method``.
    """
    if "mode" not in settings:
        return settings
    out = dict(settings)
    mode = out.pop("mode")
    if "method" in out:
        raise ValueError(f"mode: the deprecated mode {mode!r} cannot be given together with "
                         f"method {out['method']!r}; give method and layout")
    out["method"], out["layout"] = split_mode(mode, out.get("layout"))
    if warn:
        warnings.warn(f"mode={mode!r} is deprecated: use method={out['method']!r}, "
                      f"layout={out['layout']!r}", DeprecationWarning, stacklevel=3)
    return out


ALGO_NAMES = ("ppo", "sac", "td3")
ACTIVATIONS = ("tanh", "relu")
#: the actor's output squashing: ``clip`` (PPO's deterministic action), ``tanh`` (SAC/TD3)
OUTPUTS = ("clip", "tanh")
LR_SCHEDULES = ("constant", "linear")

#: ``framework -> "module:function"`` of its trainer, called as
#: ``fn(cfg, progress=..., overwrite=..., **options)`` by :func:`agents.train.train`
TRAINERS: dict[str, str] = {
    "sb3": "uav_attitude_env.agents.sb3.training:train_sb3",
    "rllib": "uav_attitude_env.agents.rllib:train_rllib",
    "fast": "uav_attitude_env.agents.fast_ppo:train_fast",
}
FRAMEWORKS = tuple(TRAINERS)
#: ``framework -> "module:function"`` of a config check beyond TrainConfig's own, called
#: as ``fn(cfg)`` (``fast`` also when a config sets ``fast`` options)
FRAMEWORK_CHECKS: dict[str, str] = {
    "fast": "uav_attitude_env.agents.fast_ppo:check_fast_config",
}

#: ``(framework, algo) -> ("module:trainer", "module:check")`` for an algorithm a framework
#: trains with a module of its own, in place of :data:`TRAINERS` / :data:`FRAMEWORK_CHECKS`
ALGO_TRAINERS: dict[tuple[str, str], tuple[str, str]] = {
    ("fast", "sac"): ("uav_attitude_env.agents.fast_sac:train_fast_sac",
                      "uav_attitude_env.agents.fast_sac:check_fast_sac_config"),
}


def trainer_of(framework: str, algo: str) -> str:
    """The ``"module:function"`` that trains ``algo`` with ``framework``."""
    return ALGO_TRAINERS.get((framework, algo), (TRAINERS[framework], ""))[0]


def framework_check_of(framework: str, algo: str) -> str:
    """The ``"module:function"`` that checks a config of ``algo`` with ``framework``
    (its :data:`FRAMEWORK_CHECKS` entry unless :data:`ALGO_TRAINERS` names one)."""
    return ALGO_TRAINERS.get((framework, algo), ("", FRAMEWORK_CHECKS[framework]))[1]
