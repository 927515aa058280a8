"""Saved agents as :class:`~uav_attitude_env.policy.Policy` objects.

:func:`load_policy` turns an exported agent directory (``agent.json`` + ``policy.pt``, the
format of :mod:`uav_attitude_env.agents.saved.format`, read without unpickling anything) into a
Policy that outputs torques in N·m, so the evaluation suite scores a learned agent exactly
like a baseline. It is this package's ``uav_attitude_env.agent_loaders`` entry point.

**Trust model.** Exported agents are data: loading one runs no code from the file, so
``uav-attitude evaluate`` can score agent files from anyone. A stable-baselines3
``model.zip`` holds pickles (SB3 stores cloudpickled objects in it): unpickling runs
whatever the file says, so it is loaded only with ``trust_pickle=True`` (the CLI's
``--trust-pickle``), for files you made yourself; it is then converted to the same actor.
Training resume reads the checkpoints the run itself wrote.

Layouts:

* ``centralized`` – one network sees the followers' observations concatenated (``D·N``)
  and outputs all actions (``3·N``); tied to the N it was trained with.
* ``shared`` – one network is applied to every follower's own observation (``D``) and
  outputs that follower's action (``3``), parameter sharing; works for any N.

Actions are normalised (``[−1, 1]`` per axis) and become torques with the nominal torque
limit, ``u = a ⊙ u_max``. Residual and gain-tuning agents wrap the expert
(:class:`~uav_attitude_env.agents.methods.residual.ResidualPolicy`,
:class:`~uav_attitude_env.agents.methods.gains.GainPolicy`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.agents.constants import ACTOR_METHODS, LAYOUTS
from uav_attitude_env.agents.saved.format import AGENT_FILE, AgentFileError, read_agent
from uav_attitude_env.agents.saved.predictor import (
    ActorPredictor,
    Predictor,
    as_predictor,
    restart_episodes,
    start_episodes,
)

from uav_attitude_env.policy import Policy
from uav_attitude_env.registry import UnrecognizedAgent
from uav_attitude_env.scenario import NominalModel
from uav_attitude_env.task import OBS_DIM

__all__ = ["ActorPolicy", "load_policy", "policy_from_description"]


class ActorPolicy(Policy):
    """A learned actor acting directly (methods ``actor`` and ``bc``, either layout).

    Args:
        predictor: model inputs → normalised actions in [−1, 1].
        layout: ``"centralized"`` or ``"shared"`` (module docstring).
        policy_id: leaderboard name.
        config: configuration recorded by :meth:`config` (the agent description).
    """

    def __init__(self, predictor: Predictor, layout: str = "centralized",
                 policy_id: str = "agent", config: dict[str, Any] | None = None,
                 nominal: NominalModel | None = None) -> None:
        super().__init__(nominal)
        if layout not in LAYOUTS:
            raise ValueError(f"layout: {layout!r} not in {list(LAYOUTS)}")
        self.predictor = as_predictor(predictor)
        self.layout = layout
        self.policy_id = policy_id
        self._config = dict(config or {})

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        self._N = nominals[0].num_followers
        want = OBS_DIM if self.layout == "shared" else OBS_DIM * self._N
        if isinstance(self.predictor, ActorPredictor) and self.predictor.width != want:
            raise ValueError(f"model spaces do not match a scenario with {self._N} followers "
                             f"({self.layout} layout): the actor takes {self.predictor.width} "
                             f"inputs per frame, the scenario gives {want}")
        self._lim = start_episodes(self.predictor, nominals, self.layout)

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        restart_episodes(self.predictor, self._lim, mask, nominals, self._N, self.layout)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[-1] > OBS_DIM and getattr(self.predictor, "width", None) in (
                OBS_DIM, OBS_DIM * obs.shape[1]):
            # a communication block follows the compiled entries (docs/communication.md):
            # an agent trained without one acts on entries 0–20, which the env forms from
            # what the follower receives, and sends no message
            obs = obs[..., :OBS_DIM]
        B, N = obs.shape[:2]
        x = obs.reshape(B * N, -1) if self.layout == "shared" else obs.reshape(B, -1)
        a = np.clip(np.asarray(self.predictor(x), dtype=np.float64), -1.0, 1.0)
        if a.size != B * N * 3:
            raise ValueError(f"{self.policy_id}: the model outputs {a.shape[-1]} actions per "
                             f"row, expected {3 if self.layout == 'shared' else 3 * N} "
                             f"({self.layout} layout, {N} followers)")
        return a.reshape(B, N, 3) * self._lim

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "layout": self.layout, **self._config}


def policy_from_description(meta: dict[str, Any], predictor: Predictor) -> Policy:
    """The Policy an agent description asks for, around its predictor."""
    method, layout, pid = meta["method"], meta["layout"], meta["policy_id"]
    width = predictor.width if isinstance(predictor, ActorPredictor) else None
    if meta.get("trainer") == "fast":  # action history, messages: agents/fast_policy.py
        from uav_attitude_env.agents.fast_policy import fast_policy

        return fast_policy(meta, predictor)
    if method in ACTOR_METHODS:
        if layout == "shared" and width not in (None, OBS_DIM):
            raise AgentFileError(f"agent {pid!r}: a shared policy needs {OBS_DIM} inputs per "
                                 f"frame, the actor has {width}")
        return ActorPolicy(predictor, layout, pid, meta)
    from uav_attitude_env.agents.methods.residual import make_expert

    expert = make_expert(str(meta.get("expert", "fntsmc")), None, **dict(meta.get("expert_kwargs") or {}))
    if method == "residual":
        from uav_attitude_env.agents.methods.residual import EXPERT_FEATURES, ResidualPolicy

        if layout == "shared" and width not in (None, OBS_DIM + EXPERT_FEATURES):
            raise AgentFileError(f"agent {pid!r}: a shared residual policy needs "
                                 f"{OBS_DIM + EXPERT_FEATURES} inputs, the actor has {width}")
        return ResidualPolicy(expert, predictor, float(meta["residual_scale"]), layout, pid, meta,
                              gate=meta.get("residual_gate"))
    from uav_attitude_env.agents.methods.gains import GainPolicy

    return GainPolicy(expert, predictor, meta.get("gain_bounds"), pid, meta)


def _trusted_sb3(model_path: Path) -> Policy:
    """A trusted SB3 ``model.zip`` with its run's ``config.json`` as a Policy."""
    from uav_attitude_env.agents.config import config_from_record, description_of
    from uav_attitude_env.agents.saved.format import make_mlp_actor
    from uav_attitude_env.agents.sb3.model import actor_from_sb3, load_sb3_model

    from uav_attitude_env.io import read_json

    cfg_path = model_path.parent / "config.json"
    if not cfg_path.exists() and model_path.parent.name == "checkpoints":
        cfg_path = model_path.parent.parent / "config.json"
    if not cfg_path.exists():
        raise UnrecognizedAgent(f"no config.json beside {model_path}")
    cfg = config_from_record(read_json(cfg_path))
    model = load_sb3_model(model_path, cfg.algo)
    actor_spec, tensors = actor_from_sb3(model)
    actor = make_mlp_actor(actor_spec["sizes"], actor_spec["activation"], actor_spec["output"])
    actor.load_state_dict(tensors)
    actor.eval()
    norm = None
    vn = model_path.parent / "vecnormalize.json"
    if cfg.normalize_obs and vn.exists():
        d = read_json(vn)
        try:
            norm = {"mean": np.asarray(d["obs_mean"], np.float64),
                    "var": np.asarray(d["obs_var"], np.float64),
                    "clip": float(d["clip_obs"]), "epsilon": float(d["epsilon"])}
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{vn}: malformed VecNormalize statistics ({type(e).__name__}: "
                             f"{e})") from None
    meta = description_of(cfg)
    return policy_from_description(meta, ActorPredictor(actor, norm, cfg.frame_stack))


def load_policy(path: str | Path, trust_pickle: bool = False) -> Policy:
    """A saved agent as a :class:`Policy` (torques in N·m).

    Args:
        path: an exported agent directory (or its ``agent.json``), or — only with
            ``trust_pickle`` — an SB3 ``model.zip`` / run directory / checkpoint.
        trust_pickle: allow unpickling an SB3 ``model.zip`` (runs code from the file).

    Raises:
        UnrecognizedAgent: not an agent (a ``ValueError``; the registry tries the next
            loader).
        AgentFileError: a malformed or unsafe agent file, naming the field.
        ValueError: an SB3 pickle without ``trust_pickle``, naming the reason.
    """
    p = Path(path)
    if p.is_file() and p.name == AGENT_FILE:
        p = p.parent
    if p.is_dir() and (p / AGENT_FILE).exists():
        meta, actor, norm = read_agent(p)
        try:
            if meta["actor"].get("kind") is not None:  # agents/graph_policy.py
                from uav_attitude_env.agents.graph_policy import GraphPredictor

                return policy_from_description(meta, GraphPredictor(actor))
            return policy_from_description(meta, ActorPredictor(actor, norm, meta["frame_stack"]))
        except AgentFileError:
            raise
        except (ValueError, TypeError, KeyError) as e:  # e.g. expert_kwargs the expert refuses
            raise AgentFileError(f"{p / AGENT_FILE}: {type(e).__name__}: {e}") from None
    zip_path = p / "model.zip" if p.is_dir() else p
    if zip_path.suffix == ".zip" and zip_path.is_file():
        if not trust_pickle:
            raise ValueError(
                f"{zip_path}: refusing to load a stable-baselines3 model.zip: it holds "
                "pickled objects, and unpickling runs code from the file. Evaluate the "
                "exported agent directory (agent.json + policy.pt) instead, or pass "
                "--trust-pickle (trust_pickle=True) for a file you made yourself")
        return _trusted_sb3(zip_path)
    raise UnrecognizedAgent(f"no {AGENT_FILE} (exported agent) or model.zip at {p}")
