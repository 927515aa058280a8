"""Agents of the fast trainer (:mod:`~uav_attitude_env.agents.fast_ppo`) as Policies.

A fast agent is an ordinary exported agent (``agent.json`` + ``policy.pt``, read without
unpickling by :func:`~uav_attitude_env.agents.saved.format.read_agent`) whose description carries
``"trainer": "fast"`` and two fields of its own:

* ``action_history`` (k ≥ 0): the network's input is the follower's observation followed by
  its own last k normalised actions (newest last, zeros before the first step of an
  episode). The Policy keeps that history per follower and restarts it with each episode,
  exactly as the trainer's wrapper does, so a penalty on the action rate stays Markov
  (docs/agents.md, "Fast trainer").
* ``action_dim`` (3 + M): the torque fractions, then a message of M floats when the
  scenario has ``communication.message_dim = M`` (docs/communication.md). Torques become
  N·m with the nominal torque limit; messages are sent as they are (in [−1, 1]).

Only torch is imported (through the actor), never stable-baselines3.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.agents.saved import ActorPredictor, AgentFileError

from uav_attitude_env.policy import Policy
from uav_attitude_env.task import OBS_DIM

__all__ = ["FAST_TRAINER", "FastActorPolicy", "fast_policy", "graph_actor_policy",
           "history_input"]

#: the ``trainer`` field of a fast agent's ``agent.json``
FAST_TRAINER = "fast"
MAX_ACTION_HISTORY = 16


def history_input(obs: NDArray, hist: NDArray) -> NDArray[np.float64]:
    """The network input ``[obs, a_{t−k} … a_{t−1}]`` of rows ``obs (R, D)`` and their action
    history ``hist (R, k·A)`` (float64, ``(R, D + k·A)``)."""
    return np.concatenate([np.asarray(obs, np.float64), np.asarray(hist, np.float64)], axis=1)


class FastActorPolicy(Policy):
    """A fast-trainer actor acting for every follower (shared parameters, any N).

    Args:
        predictor: the saved actor with its observation normaliser (no frame stacking).
        action_history: k, the own past actions appended to the observation.
        action_dim: 3 + M outputs per follower (torque fractions, then the message).
        policy_id: leaderboard name.
        config: the agent description (recorded by :meth:`config`).
    """

    def __init__(self, predictor: ActorPredictor, action_history: int = 0, action_dim: int = 3,
                 policy_id: str = "ppo-fast", config: dict[str, Any] | None = None) -> None:
        super().__init__(None)
        self.predictor = predictor
        self.k = int(action_history)
        self.A = int(action_dim)
        self.policy_id = policy_id
        self._config = dict(config or {})
        self._hist: NDArray | None = None

    @property
    def obs_width(self) -> int:
        """Observation entries per follower the actor expects (its input less the history)."""
        return self.predictor.width - self.k * self.A

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        self._N = N = nominals[0].num_followers
        M = nominals[0].communication.message_dim
        if self.A != 3 + M and self.A != 3:
            raise ValueError(f"{self.policy_id}: the actor outputs {self.A} actions per "
                             f"follower, the scenario takes {3 + M} (message_dim {M})")
        self._M = M  # an actor of torques only sends zeros where the scenario takes messages
        self._lim = np.stack([np.asarray(m.torque_limit, dtype=np.float64)
                              for m in nominals])[:, None, :]
        self._hist = np.zeros((len(nominals) * N, self.k * self.A))

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        idx = np.flatnonzero(np.asarray(mask, dtype=bool))
        if nominals is not None:
            for k, b in enumerate(idx):
                self._lim[b, 0] = np.asarray(list(nominals)[k].torque_limit, dtype=np.float64)
        rows = (idx[:, None] * self._N + np.arange(self._N)).ravel()
        if self._hist is not None:
            self._hist[rows] = 0.0

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        if self._hist is None:
            raise RuntimeError(f"{self.policy_id}: act_batch() before reset_batch()")
        obs = np.asarray(obs, dtype=np.float32)
        B, N, D = obs.shape
        if D > OBS_DIM == self.obs_width:
            # a communication block follows the compiled entries (docs/communication.md):
            # an actor trained without one acts on entries 0-20, which the env forms from
            # what the follower receives (as agents/saved/loading.py does for SB3 agents)
            obs, D = obs[..., :OBS_DIM], OBS_DIM
        if D != self.obs_width:
            raise ValueError(f"{self.policy_id}: the actor takes {self.obs_width} observation "
                             f"entries per follower, the scenario gives {D}")
        x = obs.reshape(B * N, D)
        if self.k:
            x = history_input(x, self._hist)
        a = np.clip(np.asarray(self.predictor(x), dtype=np.float64), -1.0, 1.0)
        if self.k:
            self._hist = np.concatenate([self._hist[:, self.A:], a], axis=1)
        a = a.reshape(B, N, self.A)
        u = a[..., :3] * self._lim
        if self.A > 3:
            return np.concatenate([u, a[..., 3:]], axis=-1)
        return np.concatenate([u, np.zeros((B, N, self._M))], axis=-1) if self._M else u

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "layout": "shared", **self._config}


def fast_policy(meta: dict[str, Any], predictor: Any) -> FastActorPolicy:
    """The Policy of a fast agent's description (``trainer == "fast"``), its fields
    checked (:class:`~uav_attitude_env.agents.saved.format.AgentFileError` naming the field)."""
    pid = meta["policy_id"]
    where = f"agent {pid!r}"
    if meta["actor"].get("kind") is not None:  # a graph actor: agents/graph_policy.py
        from uav_attitude_env.agents.graph_policy import GraphPredictor

        if not isinstance(predictor, GraphPredictor):
            raise AgentFileError(f"{where}: expected a graph actor")
        return graph_actor_policy(meta, predictor)
    k, A = meta.get("action_history", 0), meta.get("action_dim", 3)
    for name, v, lo, hi in (("action_history", k, 0, MAX_ACTION_HISTORY),
                            ("action_dim", A, 3, 4096)):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise AgentFileError(f"{where}: field {name!r} must be an integer in [{lo}, {hi}], "
                                 f"got {v!r}")
    if meta["layout"] != "shared" or meta["frame_stack"] != 1:
        raise AgentFileError(f"{where}: a fast agent has layout 'shared' and frame_stack 1")
    if not isinstance(predictor, ActorPredictor):
        raise AgentFileError(f"{where}: expected a saved actor")
    if predictor.actor.net[-1].out_features != A:
        raise AgentFileError(f"{where}: field 'action_dim' is {A}, the actor outputs "
                             f"{predictor.actor.net[-1].out_features}")
    if predictor.width - k * A < 1:
        raise AgentFileError(f"{where}: actor input {predictor.width} is too small for "
                             f"{k} past actions of {A}")
    return FastActorPolicy(predictor, k, A, pid, meta)


def graph_actor_policy(meta: dict[str, Any], predictor: Any) -> FastActorPolicy:
    """The Policy of a fast agent with a graph actor (fields checked as
    :func:`fast_policy` checks them); ``predictor`` is a
    :class:`~uav_attitude_env.agents.graph_policy.GraphPredictor`."""
    from uav_attitude_env.agents.graph_policy import CORE_DIM, OWN_LEADER_DIM, SLOT_BASE, slots_of

    pid = meta["policy_id"]
    A = meta.get("action_dim", 3)
    if meta.get("action_history", 0) != 0 or meta["layout"] != "shared":
        raise AgentFileError(f"agent {pid!r}: a graph actor has layout 'shared' and "
                             "action_history 0")
    if A != predictor.action_dim or A != 3 + predictor.message_dim:
        raise AgentFileError(f"agent {pid!r}: field 'action_dim' is {A!r}, the graph actor "
                             f"outputs {predictor.action_dim} (3 + message_dim "
                             f"{predictor.message_dim})")

    class GraphActorPolicy(FastActorPolicy):
        """A graph actor for every follower: any N, any in-degree, with or without the
        communication block; sends its message where the scenario takes one. An actor
        trained without messages (message_dim 0) on a scenario with messages reads its
        slots without their message part and sends zeros (the no-message baseline)."""

        def reset_batch(self, nominals, seeds=None) -> None:
            nominals = list(nominals)
            M = nominals[0].communication.message_dim
            if M not in (0, self.A - 3) and self.A != 3:
                raise ValueError(f"{self.policy_id}: the actor sends messages of "
                                 f"{self.A - 3} floats, the scenario takes {M}")
            self._send = M > 0
            self._M = M
            self._N = nominals[0].num_followers
            self._lim = np.stack([np.asarray(m.torque_limit, dtype=np.float64)
                                  for m in nominals])[:, None, :]
            self._hist = np.zeros((len(nominals) * self._N, 0))

        def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
            if self._hist is None:
                raise RuntimeError(f"{self.policy_id}: act_batch() before reset_batch()")
            obs = np.asarray(obs, dtype=np.float32)
            B, N, D = obs.shape
            x = obs.reshape(B * N, D)
            if self.A == 3 and self._M and D > CORE_DIM:  # drop the received messages
                K = slots_of(D, self._M)
                head = CORE_DIM + OWN_LEADER_DIM
                slots = x[:, head:].reshape(B * N, K, SLOT_BASE + self._M)[..., :SLOT_BASE]
                x = np.concatenate([x[:, :head], slots.reshape(B * N, -1)], axis=1)
            a = np.clip(self.predictor(x), -1.0, 1.0).reshape(B, N, self.A)
            u = a[..., :3] * self._lim
            if not self._send:
                return u
            msg = a[..., 3:] if self.A > 3 else np.zeros((B, N, self._M))
            return np.concatenate([u, msg], axis=-1)

    return GraphActorPolicy(predictor, 0, A, pid, meta)
