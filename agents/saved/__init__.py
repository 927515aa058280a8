"""Saved agents: the file format (:mod:`.format`), the predictors that run an exported
actor (:mod:`.predictor`) and the loaders that make a Policy of it (:mod:`.loading`).

Only torch is imported (lazily), never stable-baselines3.
"""

from __future__ import annotations

from uav_attitude_env.agents.saved.format import (
    AGENT_FILE,
    AGENT_FORMAT,
    AGENT_FORMAT_V1,
    WEIGHTS_FILE,
    AgentFileError,
    make_mlp_actor,
    read_agent,
    save_agent,
    upgrade_agent_v1,
)
from uav_attitude_env.agents.saved.predictor import ActorPredictor, Predictor, as_predictor

__all__ = ["AGENT_FILE", "AGENT_FORMAT", "AGENT_FORMAT_V1", "upgrade_agent_v1", "WEIGHTS_FILE", "AgentFileError", "make_mlp_actor",
           "read_agent", "save_agent", "ActorPredictor", "Predictor", "as_predictor"]
