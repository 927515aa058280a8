"""Training configuration and recipes: what defines a run, as validated data.

:class:`TrainConfig` is everything that defines a training run; it is saved as the run's
``config.json`` and recorded in the exported agent. A **recipe** is a named, tuned
``TrainConfig`` (in the style of rl-baselines3-zoo's hyperparameter files), kept in
``recipes.toml`` beside this module: one table per (algo, method, scenario) with the
hyperparameters that made it learn, and a ``notes`` line saying where they come from.
``uav-attitude train --recipe NAME`` starts from it; explicit flags override it.
Unknown keys, algorithms, methods and layouts are refused with an error that names them.
The single word ``mode`` of earlier versions is read, deprecated, through
:func:`~uav_attitude_env.agents.constants.upgrade_settings`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uav_attitude_env.agents.constants import (
    ACTIVATIONS,
    ALGO_NAMES,
    EXPERT_METHODS,
    FRAMEWORK_CHECKS,
    FRAMEWORKS,
    LAYOUTS,
    LR_SCHEDULES,
    METHOD_LAYOUTS,
    METHODS,
    framework_check_of,
    upgrade_settings,
)

if TYPE_CHECKING:
    from uav_attitude_env.scenario import Scenario
    from uav_attitude_env.task import Task

__all__ = ["TrainConfig", "FRAMEWORKS", "RLLIB_PPO_KWARGS", "METHODS", "LAYOUTS", "ALGO_NAMES", "ALGO_DEFAULTS", "RECIPES_FILE", "ALGO_CLASSES", "register_algorithm",
           "load_recipes", "recipe", "list_recipes", "description_of", "write_config", "scenario_of", "task_of",
           "load_config", "config_from_record"]

#: the PPO settings (SB3 names) that RLlib training maps onto its own
#: (:mod:`uav_attitude_env.agents.rllib`); others are refused with ``framework="rllib"``
RLLIB_PPO_KWARGS = {"n_steps", "batch_size", "n_epochs", "gamma", "learning_rate",
                    "gae_lambda", "clip_range", "ent_coef", "vf_coef", "max_grad_norm"}

#: algorithm defaults (overridden by ``TrainConfig.algo_kwargs``)
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 1024, "batch_size": 256, "n_epochs": 10, "gamma": 0.99,
            "learning_rate": 3e-4, "gae_lambda": 0.95, "clip_range": 0.2},
    "sac": {"learning_starts": 1000, "buffer_size": 200_000, "batch_size": 256,
            "gamma": 0.99, "learning_rate": 3e-4, "train_freq": 1, "gradient_steps": 1},
    "td3": {"learning_starts": 1000, "buffer_size": 200_000, "batch_size": 256,
            "gamma": 0.99, "learning_rate": 1e-3, "train_freq": 1, "gradient_steps": 1},
}
#: SB3 constructor arguments a config may set (JSON-able ones; ``policy_kwargs`` is built
#: from ``net_arch``, ``log_std_init`` and ``activation``)
ALGO_KWARGS: dict[str, set[str]] = {
    "ppo": {"n_steps", "batch_size", "n_epochs", "gamma", "learning_rate", "gae_lambda",
            "clip_range", "clip_range_vf", "ent_coef", "vf_coef", "max_grad_norm",
            "target_kl", "normalize_advantage", "use_sde", "sde_sample_freq"},
    "sac": {"learning_starts", "buffer_size", "batch_size", "gamma", "learning_rate",
            "train_freq", "gradient_steps", "tau", "ent_coef", "target_entropy", "use_sde",
            "target_update_interval"},
    "td3": {"learning_starts", "buffer_size", "batch_size", "gamma", "learning_rate",
            "train_freq", "gradient_steps", "tau", "policy_delay", "target_policy_noise",
            "target_noise_clip", "action_noise_std"},
}

RECIPES_FILE = Path(__file__).with_name("recipes.toml")

#: what each ``algo_kwargs`` value may be: ``(kind, lo, hi)``; kind "int", "real" (finite),
#: "bool", "real?" (a real or null), "real|auto" (a real or SB3's "auto"/"auto_<x>");
#: ranges are inclusive. Checked in TrainConfig before any env or model is built.
_ALGO_KWARG_RULES: dict[str, tuple[str, float, float]] = {
    "n_steps": ("int", 1, 10**7), "batch_size": ("int", 1, 10**7), "n_epochs": ("int", 1, 1000),
    "gamma": ("real", 0.0, 1.0), "learning_rate": ("real", 1e-12, 10.0),
    "gae_lambda": ("real", 0.0, 1.0), "clip_range": ("real", 1e-6, 100.0),
    "clip_range_vf": ("real?", 1e-6, 100.0), "ent_coef": ("real|auto", 0.0, 1e3),
    "vf_coef": ("real", 0.0, 1e3), "max_grad_norm": ("real", 1e-9, 1e6),
    "target_kl": ("real?", 1e-9, 1e3), "normalize_advantage": ("bool", 0, 1),
    "use_sde": ("bool", 0, 1), "sde_sample_freq": ("int", -1, 10**7),
    "learning_starts": ("int", 0, 10**9), "buffer_size": ("int", 1, 10**8),
    "train_freq": ("int", 1, 10**6), "gradient_steps": ("int", -1, 10**6),
    "tau": ("real", 0.0, 1.0), "target_entropy": ("real|auto", -1e6, 1e6),
    "target_update_interval": ("int", 1, 10**6), "policy_delay": ("int", 1, 10**6),
    "target_policy_noise": ("real", 0.0, 1e3), "target_noise_clip": ("real", 0.0, 1e3),
    "action_noise_std": ("real", 0.0, 1e3),
}


#: ``algo -> "module:Class"`` of its stable-baselines3 algorithm (:func:`register_algorithm`)
ALGO_CLASSES: dict[str, str] = {"ppo": "stable_baselines3:PPO", "sac": "stable_baselines3:SAC",
                                "td3": "stable_baselines3:TD3"}


def register_algorithm(name: str, sb3_class: str, defaults: dict[str, Any],
                       kwargs: set[str], rules: dict[str, tuple[str, float, float]] | None = None,
                       *, replace: bool = False) -> None:
    """Add a stable-baselines3 algorithm (a class with SB3's constructor, ``learn``,
    ``save``/``load`` and an actor-critic, SAC- or TD3-style policy) under ``name``.

    Args:
        sb3_class: its import path ``"package.module:Class"``.
        defaults: constructor defaults (``n_steps`` marks an on-policy algorithm, whose
            rollout the budget counts; else ``buffer_size`` is its replay buffer).
        kwargs: the constructor arguments a config may set (``algo_kwargs``).
        rules: ``{kwarg: (kind, lo, hi)}`` for arguments the shared rules lack.

    Raises:
        ValueError: a taken name (unless ``replace``), or an argument without a rule.
    """
    if name in ALGO_CLASSES and not replace:
        raise ValueError(f"algo {name!r} is already registered (pass replace=True)")
    rules = dict(rules or {})
    missing = sorted(set(kwargs) - set(_ALGO_KWARG_RULES) - set(rules))
    if missing:
        raise ValueError(f"register_algorithm({name!r}): no rule for {missing}")
    _ALGO_KWARG_RULES.update(rules)
    ALGO_CLASSES[name] = sb3_class
    ALGO_DEFAULTS[name] = dict(defaults)
    ALGO_KWARGS[name] = set(kwargs)


def check_algo_kwargs(kw: dict[str, Any], algo: str) -> None:
    """Raise ``ValueError`` naming the first ``algo_kwargs`` key that is unknown for
    ``algo`` or whose value has the wrong type or range (:data:`_ALGO_KWARG_RULES`)."""
    unknown = sorted(set(kw) - ALGO_KWARGS[algo])
    if unknown:
        raise ValueError(f"algo_kwargs: unknown key(s) {unknown} for {algo}; valid "
                         f"are {sorted(ALGO_KWARGS[algo])}")
    for key, v in kw.items():
        kind, lo, hi = _ALGO_KWARG_RULES[key]
        name = f"algo_kwargs.{key}"
        if kind == "bool":
            if not isinstance(v, bool):
                raise ValueError(f"{name}: must be true or false, got {v!r}")
        elif kind == "int":
            _int(v, name, int(lo), int(hi))
        elif v is None and kind == "real?":
            continue
        elif isinstance(v, str) and kind == "real|auto":
            if not (v == "auto" or (v.startswith("auto_") and _is_real(v[5:]))):
                raise ValueError(f"{name}: must be a number or 'auto', got {v!r}")
        else:
            _real(v, name, lo, hi)


def _is_real(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _int(v: Any, name: str, lo: int, hi: int = 10**12) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{name}: must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def _real(v: Any, name: str, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{name}: must be a finite number, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"{name}: must be {'>' if lo_open else '>='} {lo:g}, got {v!r}")
    if hi is not None and v > hi:
        raise ValueError(f"{name}: must be <= {hi:g}, got {v!r}")
    return float(v)


def portable_path(path: str | Path) -> str:
    """``path`` relative to the working directory if inside it, else its last two parts."""
    p = Path(path)
    if not p.is_absolute():
        return p.as_posix()
    try:
        return p.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return Path(*p.parts[-2:]).as_posix()


@dataclass
class TrainConfig:
    """Everything that defines a training run (saved as ``config.json``).

    Attributes:
        algo: ``"ppo"``, ``"sac"`` or ``"td3"``.
        method: what is learned, one of :data:`METHODS` (``actor``, ``residual``,
            ``gains``, ``bc``; :mod:`uav_attitude_env.agents.constants`,
            :mod:`uav_attitude_env.agents.train`).
        scenario: scenario-table name.
        scenario_overrides: ``make_scenario`` overrides, JSON (e.g. ``{"horizon": 10.0,
            "reward_weights": {"attitude_abs": 5.0}}``).
        timesteps: total training steps: SB3 environment steps, i.e. slot steps (one
            joint step of N followers counts N times in the shared layout); gradient steps
            for ``bc``.
        out: output directory.
        seed: SB3 and env seed (env copy c gets seed + c).
        n_envs: env copies.
        layout: ``centralized``/``shared`` (:data:`LAYOUTS`), within the method's
            :data:`METHOD_LAYOUTS` (``actor`` and ``residual`` take either; ``gains`` and
            ``bc`` are centralised); None: the method's default (``centralized``, but
            ``shared`` for ``residual``).
        residual_scale, residual_penalty, residual_gate: residual RL
            (:mod:`~uav_attitude_env.agents.methods.residual`).
        gain_bounds: ``{gain: ratio}`` for gain tuning (None: the defaults).
        expert, expert_kwargs: the classical expert (residual, gains, bc).
        net_arch: hidden layer sizes of actor and critic.
        activation: ``"tanh"`` or ``"relu"`` (None: SB3's default, tanh for PPO, relu
            for SAC/TD3).
        log_std_init: PPO initial log std (None: SB3 default 0; residual default −1.5).
        lr_schedule: ``"constant"`` or ``"linear"`` (to 0 at the end) learning rate.
        normalize_obs, normalize_reward, norm_clip: SB3 ``VecNormalize`` (statistics are
            saved with the agent and applied at evaluation).
        frame_stack: observations stacked per input (SB3 ``VecFrameStack``; 1 = none),
            the memory variant.
        select_every: every this many steps, score the deterministic policy on
            ``select_seeds`` training seeds of the training scenario and keep the best as
            ``OUT/best`` (model selection on train seeds only; 0 = off).
        select_seeds: episodes per selection round.
        algo_kwargs: SB3 constructor arguments (names in :data:`ALGO_KWARGS`).
        checkpoint_freq: steps between checkpoints.
        snapshot_every: every this many steps, export the agent to
            ``OUT/snapshots/<steps>/`` and append its wall and CPU time to
            ``OUT/snapshots.csv`` (for success-against-time curves scored afterwards,
            ``tools/fast_curves.py``; 0 = off). ``sb3`` and ``fast``.
        bc_episodes, bc_batch_size, bc_lr, dataset, dagger_rounds: behaviour cloning.
        policy_id: leaderboard name (default ``"<algo>-<layout>"`` for ``actor``,
            ``"<algo>-<method>"`` for ``residual``/``gains``, ``"bc"``).
        recipe: the recipe this config came from (recorded, not used).
        framework: ``"sb3"`` (stable-baselines3, every method) or ``"rllib"`` (Ray RLlib:
            PPO with a shared policy, :mod:`~uav_attitude_env.agents.rllib`).
        num_env_runners: RLlib's sampling processes (0: sample in the driver); each runs
            ``n_envs`` env copies. ``rllib`` only.
        task: the observation/reward specification as an import path
            ``"package.module:attribute"`` to a :class:`~uav_attitude_env.task.Task` (or a
            zero-argument function returning one), e.g. ``DEFAULT_TASK.extend(...)`` with a
            reward term of your own (None: the default task). ``sb3`` only.
        reward_weights: ``{term: weight}``: the weights of the compiled terms go to the
            scenario's ``reward_weights``, those of the task's extension terms to the task
            (:meth:`~uav_attitude_env.task.Task.with_weights`).
        fast: options of the fast trainer (``framework="fast"``,
            :mod:`~uav_attitude_env.agents.fast_ppo`; with ``algo="sac"`` the subset of
            :mod:`~uav_attitude_env.agents.fast_sac`): action history, action-rate
            penalty, CAPS regularisers, threads, snapshots.
    """

    algo: str = "ppo"
    method: str = "actor"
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
    activation: str | None = None
    log_std_init: float | None = None
    lr_schedule: str = "constant"
    normalize_obs: bool = False
    normalize_reward: bool = False
    norm_clip: float = 10.0
    frame_stack: int = 1
    select_every: int = 0
    select_seeds: int = 10
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    checkpoint_freq: int = 50_000
    snapshot_every: int = 0
    bc_episodes: int = 20
    bc_batch_size: int = 256
    bc_lr: float = 1e-3
    dataset: str | None = None
    dagger_rounds: int = 0
    policy_id: str | None = None
    recipe: str | None = None
    framework: str = "sb3"
    num_env_runners: int = 0
    fast: dict[str, Any] = field(default_factory=dict)
    task: str | None = None
    reward_weights: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ALGO_CLASSES:
            raise ValueError(f"unknown algo {self.algo!r}; valid algos are {list(ALGO_CLASSES)}")
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise ValueError(f"method: unknown method {self.method!r}; valid methods are "
                             f"{list(METHODS)}")
        allowed = METHOD_LAYOUTS[self.method]
        if self.layout is None:
            self.layout = allowed[0]
        if not isinstance(self.layout, str) or self.layout not in LAYOUTS:
            raise ValueError(f"layout: unknown layout {self.layout!r}; valid layouts are "
                             f"{list(LAYOUTS)}")
        if self.layout not in allowed:
            raise ValueError(f"layout: method {self.method!r} allows layout(s) {list(allowed)}, "
                             f"got {self.layout!r}")
        if not isinstance(self.scenario, str) or not self.scenario:
            raise ValueError(f"scenario: must be a scenario name, got {self.scenario!r}")
        for name in ("scenario_overrides", "expert_kwargs", "algo_kwargs", "reward_weights"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name}: must be a JSON object, got {getattr(self, name)!r}")
        _int(self.timesteps, "timesteps", 1, 10**10)
        _int(self.n_envs, "n_envs", 1, 4096)
        _int(self.checkpoint_freq, "checkpoint_freq", 1)
        _int(self.snapshot_every, "snapshot_every", 0, 10**10)
        _int(self.bc_episodes, "bc_episodes", 1, 100_000)
        _int(self.bc_batch_size, "bc_batch_size", 1, 10**7)
        _int(self.seed, "seed", 0, 2**31 - 1)
        _int(self.dagger_rounds, "dagger_rounds", 0, 1000)
        _int(self.frame_stack, "frame_stack", 1, 64)
        _int(self.select_every, "select_every", 0)
        _int(self.select_seeds, "select_seeds", 1, 1000)
        _real(self.residual_scale, "residual_scale", 0.0, 1.0, lo_open=True)
        _real(self.residual_penalty, "residual_penalty", 0.0, 1e6)
        if self.residual_gate is not None:
            _real(self.residual_gate, "residual_gate", 0.0, 1e6, lo_open=True)
        _real(self.bc_lr, "bc_lr", 0.0, 1.0, lo_open=True)
        _real(self.norm_clip, "norm_clip", 0.0, 1e6, lo_open=True)
        for name in ("normalize_obs", "normalize_reward"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule: {self.lr_schedule!r} not in {list(LR_SCHEDULES)}")
        if self.activation is not None and self.activation not in ACTIVATIONS:
            raise ValueError(f"activation: {self.activation!r} not in {list(ACTIVATIONS)}")
        if (not isinstance(self.net_arch, list) or not self.net_arch or len(self.net_arch) > 8
                or not all(isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 4096
                           for n in self.net_arch)):
            raise ValueError(f"net_arch: must be 1-8 layer sizes in [1, 4096], got {self.net_arch!r}")
        if self.log_std_init is not None:
            _real(self.log_std_init, "log_std_init", -20.0, 5.0)
        check_algo_kwargs(self.algo_kwargs, self.algo)
        if self.gain_bounds is not None and not isinstance(self.gain_bounds, dict):
            raise ValueError(f"gain_bounds: must be a JSON object, got {self.gain_bounds!r}")
        if self.policy_id is None:
            self.policy_id = ("bc" if self.method == "bc" else f"{self.algo}-{self.layout}"
                              if self.method == "actor" else f"{self.algo}-{self.method}")
        if not isinstance(self.policy_id, str) or not self.policy_id:
            raise ValueError(f"policy_id: must be a non-empty string, got {self.policy_id!r}")
        if self.framework not in FRAMEWORKS:
            raise ValueError(f"framework: {self.framework!r} not in {list(FRAMEWORKS)}")
        _int(self.num_env_runners, "num_env_runners", 0, 4096)
        self._check_task()
        checks = {self.framework} | ({"fast"} if self.fast else set())
        for fw in sorted(checks & set(FRAMEWORK_CHECKS)):  # e.g. agents/fast_ppo.py
            from uav_attitude_env.registry import import_attr

            import_attr(framework_check_of(fw, self.algo))(self)
        if self.framework == "rllib":
            self._check_rllib()
        elif self.num_env_runners:
            raise ValueError("num_env_runners: only used with framework 'rllib'")
        if self.log_std_init is None and self.method == "residual" and self.algo == "ppo":
            self.log_std_init = -1.5  # small exploration around the expert

    def _check_task(self) -> None:
        """``task`` resolves to a runnable Task; ``reward_weights`` name its terms."""
        if self.task is not None:
            if not isinstance(self.task, str):
                raise ValueError(f"task: must be an import path 'package.module:attribute', "
                                 f"got {self.task!r}")
            if self.framework != "sb3":
                raise ValueError(f"task: only supported with framework 'sb3', got "
                                 f"{self.framework!r}")
        task = task_of(self)  # ValueError naming the task or the weights
        extension = set(task.term_names) - set(_compiled_terms())
        if extension & set(self.reward_weights) and self.framework != "sb3":
            raise ValueError("reward_weights: extension terms need framework 'sb3'")

    def _check_rllib(self) -> None:
        """What RLlib training supports: shared-policy PPO, no SB3 wrappers."""
        if self.algo != "ppo" or (self.method, self.layout) != ("actor", "shared"):
            raise ValueError(f"framework 'rllib': supports algo 'ppo' with method 'actor' and "
                             f"layout 'shared', got {self.algo!r}/{self.method!r}/"
                             f"{self.layout!r}")
        for name, default in (("frame_stack", 1), ("normalize_obs", False),
                              ("normalize_reward", False), ("log_std_init", None),
                              ("snapshot_every", 0)):
            if getattr(self, name) != default:
                raise ValueError(f"{name}: not supported with framework 'rllib' (got "
                                 f"{getattr(self, name)!r})")
        bad = sorted(set(self.algo_kwargs) - RLLIB_PPO_KWARGS)
        if bad:
            raise ValueError(f"algo_kwargs: {bad} not supported with framework 'rllib'; "
                             f"supported are {sorted(RLLIB_PPO_KWARGS)}")

    @classmethod
    def field_names(cls) -> set[str]:
        return {f.name for f in dataclasses.fields(cls)}

    def to_dict(self) -> dict[str, Any]:
        """The configuration as JSON data. ``out`` is recorded as a portable path: relative
        to the working directory when it lies inside it, else only its last two parts, so
        committed agents and results carry no machine's absolute path."""
        d = dataclasses.asdict(self)
        if d.get("out"):
            d["out"] = portable_path(d["out"])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], what: str = "TrainConfig") -> TrainConfig:
        """Build from a dict; unknown keys raise ``ValueError`` naming them. A legacy
        ``mode`` key is mapped to ``method``/``layout`` with a ``DeprecationWarning``
        (:func:`~uav_attitude_env.agents.constants.upgrade_settings`)."""
        if not isinstance(d, dict):
            raise ValueError(f"{what}: expected a table of settings, got {type(d).__name__}")
        try:
            d = upgrade_settings(d)
        except ValueError as e:
            raise ValueError(f"{what}: {e}") from None
        unknown = sorted(set(d) - cls.field_names())
        if unknown:
            raise ValueError(f"{what}: unknown key(s) {unknown}; valid keys are "
                             f"{sorted(cls.field_names())}")
        try:
            return cls(**d)
        except ValueError as e:
            raise ValueError(f"{what}: {e}") from None


# ======================================================================================
# Recipes
# ======================================================================================


def _toml(path: Path) -> dict[str, Any]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None


def load_recipes(path: str | Path = RECIPES_FILE) -> dict[str, dict[str, Any]]:
    """``{name: settings}`` of a recipe file, every entry validated (a ``notes`` string is
    allowed besides the :class:`TrainConfig` fields).

    Raises:
        ValueError: a recipe with an unknown key, algorithm, method or layout (naming the
            recipe).
    """
    path = Path(path)
    data = _toml(path)
    out = {}
    for name, entry in data.items():
        if not isinstance(entry, dict):
            raise ValueError(f"{path}: recipe {name!r}: expected a table")
        settings = {k: v for k, v in entry.items() if k != "notes"}
        if "notes" in entry and not isinstance(entry["notes"], str):
            raise ValueError(f"{path}: recipe {name!r}: notes must be a string")
        TrainConfig.from_dict({**settings, "recipe": name}, f"recipe {name!r}")
        out[name] = settings
    return out


def list_recipes(path: str | Path = RECIPES_FILE) -> list[str]:
    """Names of the shipped recipes."""
    return sorted(load_recipes(path))


def recipe(name: str, path: str | Path = RECIPES_FILE, **overrides: Any) -> TrainConfig:
    """The :class:`TrainConfig` of a recipe, with explicit settings overriding it
    (``algo_kwargs``/``scenario_overrides`` are merged key by key).

    Raises:
        ValueError: an unknown recipe (listing the valid ones) or a bad override.
    """
    table = load_recipes(path)
    if name not in table:
        raise ValueError(f"unknown recipe {name!r}; recipes are {sorted(table)}")
    base = dict(table[name])
    base.setdefault("policy_id", name)
    try:  # a deprecated ``mode`` override replaces the recipe's method and layout
        overrides = upgrade_settings(overrides)
    except ValueError as e:
        raise ValueError(f"recipe {name!r}: {e}") from None
    for k in ("algo_kwargs", "scenario_overrides", "expert_kwargs", "fast"):
        if k in overrides and k in base:
            overrides[k] = {**base[k], **overrides[k]}
    return TrainConfig.from_dict({**base, **overrides, "recipe": name}, f"recipe {name!r}")


def scenario_of(cfg: TrainConfig) -> Scenario:
    """The training scenario (JSON overrides as in suites: nested dicts replace fields of
    a dataclass field, e.g. ``{"reward_weights": {"attitude_abs": 5.0}}``)."""
    from uav_attitude_env.scenario import make_scenario

    ov = dict(cfg.scenario_overrides)
    compiled = {k: v for k, v in cfg.reward_weights.items() if k in _compiled_terms()}
    if compiled:
        ov["reward_weights"] = {**dict(ov.get("reward_weights") or {}), **compiled}
    return make_scenario(cfg.scenario, **ov)


def _compiled_terms() -> tuple[str, ...]:
    """The compiled reward terms (their weights are the scenario's ``reward_weights``)."""
    from uav_attitude_env.task import DEFAULT_TASK

    return DEFAULT_TASK.term_names


def task_of(cfg: TrainConfig) -> Task:
    """The config's task: :data:`~uav_attitude_env.task.DEFAULT_TASK` or the one ``task``
    names, with ``reward_weights`` of its extension terms applied (``ValueError`` naming
    the field)."""
    from uav_attitude_env.registry import import_attr
    from uav_attitude_env.task import DEFAULT_TASK, Task

    task = DEFAULT_TASK
    if cfg.task is not None:
        try:
            obj = import_attr(cfg.task)
            task = obj if isinstance(obj, Task) else obj()
        except (ValueError, TypeError) as e:
            raise ValueError(f"task: {e}") from None
        if not isinstance(task, Task):
            raise ValueError(f"task: {cfg.task!r} is not a uav_attitude_env.task.Task")
        task.check_runnable()
    ext = {k: v for k, v in cfg.reward_weights.items() if k not in _compiled_terms()}
    return task.with_weights(ext) if ext else task


def description_of(cfg: TrainConfig) -> dict[str, Any]:
    """The behaviour-defining part of an exported agent's ``agent.json`` for ``cfg``."""
    d: dict[str, Any] = {"policy_id": cfg.policy_id, "method": cfg.method, "layout": cfg.layout,
                         "algo": cfg.algo, "frame_stack": cfg.frame_stack,
                         "train_config": cfg.to_dict()}
    if cfg.method in EXPERT_METHODS:
        d["expert"], d["expert_kwargs"] = cfg.expert, dict(cfg.expert_kwargs)
    if cfg.method == "residual":
        d["residual_scale"], d["residual_gate"] = cfg.residual_scale, cfg.residual_gate
    if cfg.method == "gains":
        from uav_attitude_env.agents.methods.gains import DEFAULT_GAIN_BOUNDS

        d["gain_bounds"] = dict(cfg.gain_bounds or DEFAULT_GAIN_BOUNDS)
    return d


def write_config(cfg: TrainConfig, **meta: Any) -> None:
    """Write ``OUT/config.json``: the config, the package version and run metadata."""
    from uav_attitude_env import __version__
    from uav_attitude_env.io import write_json

    write_json(Path(cfg.out) / "config.json",
               {**cfg.to_dict(), "package_version": __version__, **meta})


def load_config(out: str | Path) -> dict[str, Any]:
    """The saved ``config.json`` of a run directory (as a dict, with run metadata)."""
    from uav_attitude_env.io import read_json

    p = Path(out) / "config.json"
    if not p.exists():
        raise FileNotFoundError(f"no config.json in {out}")
    return read_json(p)


def config_from_record(record: dict[str, Any]) -> TrainConfig:
    """The :class:`TrainConfig` of a saved ``config.json`` (or an agent's
    ``train_config``): run metadata (status, step counts, versions) is dropped, and a file
    written before ``method``/``layout`` (a ``mode`` key) is read without a warning."""
    keys = TrainConfig.field_names() | {"mode"}
    settings = upgrade_settings({k: v for k, v in record.items() if k in keys}, warn=False)
    return TrainConfig.from_dict(settings)
