"""The one interface of every policy, classical or learned (SB3 ``predict`` style).

A :class:`Policy` maps observations to **physical torques in N·m**; the env's action
scaling is applied by :func:`torques_to_actions` (or the rollout loop), so classical and
learned policies go through the same clipping and saturation accounting. The interface is
batch-first: B environments of N followers at once.

=========================================  ===============================================
method                                     what
=========================================  ===============================================
``reset_batch(nominals, seeds=None)``      start B episodes; ``nominals[b]`` is env b's
                                           :class:`~uav_attitude_env.scenario.NominalModel`
                                           (graph, J*, dt, torque limit: the only model
                                           knowledge a policy gets), ``seeds[b]`` its seed
``act_batch(obs) -> (B, N, 3)``            torques for observations ``(B, N, D)``
``reset_envs(mask, nominals, seeds)``      restart the episodes of envs ``mask (B,)``
``correct_applied_torque(delta)``          the torque applied at the last step differed
                                           from this policy's own clipped command by
                                           ``delta (B, N, 3)``: update internal state
                                           (observers) as if it had been commanded
``internals_batch() -> {name: (B,N,…)}``   internal signals of the last step (the expert's
                                           ``s``, ``sigma``, ``dM_hat``), for metrics
``config() -> dict``                       JSON configuration for results and datasets
``reset(seed, nominal)``, ``act(dict)``    the single-env (B = 1) form, derived
``predict(obs)``                           SB3-style ``(N, D) -> (N, 3)`` adapter
=========================================  ===============================================

A subclass implements either ``reset_batch`` + ``act_batch`` (vectorised; every policy in
this project does), or only the single-env ``reset`` + ``act``: then the batch methods run
one copy of the policy per environment.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env.scenario import NominalModel

__all__ = ["Policy", "torques_to_actions", "agent_index", "agent_names", "ZeroPolicy",
           "RandomPolicy"]


def agent_index(name: str) -> int:
    """Row index of an agent id ``"follower_<i>"`` (ids at the API, integers inside)."""
    try:
        head, idx = str(name).rsplit("_", 1)
        if head != "follower" or not idx.isdigit():
            raise ValueError
        return int(idx)
    except ValueError:
        raise ValueError(f"agent name {name!r} is not of the form 'follower_<i>'") from None


def agent_names(n: int) -> list[str]:
    """``["follower_0", …, "follower_{n-1}"]``."""
    return [f"follower_{i}" for i in range(n)]


def _check_seeds(seeds: Sequence[int | None] | None, B: int) -> list[int | None]:
    if seeds is None:
        return [None] * B
    seeds = list(seeds)
    if len(seeds) != B:
        raise ValueError(f"seeds: got {len(seeds)} seeds for {B} environments")
    return seeds


class Policy:
    """Base class of every policy (see the module docstring for the protocol)."""

    #: short identifier used in leaderboards
    policy_id: str = "policy"

    def __init__(self, nominal: NominalModel | None = None) -> None:
        self.nominal = nominal
        self._copies: list[Policy] | None = None

    # ------------------------------------------------------------------ protocol
    def _single_env(self) -> bool:
        """True for a subclass that implements only the single-env ``act``."""
        t = type(self)
        return t.act_batch is Policy.act_batch and t.act is not Policy.act

    def reset_batch(self, nominals: Sequence[NominalModel],
                    seeds: Sequence[int | None] | None = None) -> None:
        """Start B = ``len(nominals)`` episodes (env b: ``nominals[b]``, ``seeds[b]``)."""
        if not self._single_env():
            raise NotImplementedError(f"{type(self).__name__}: implement reset_batch and "
                                      "act_batch (or the single-env act)")
        nominals = list(nominals)
        seeds = _check_seeds(seeds, len(nominals))
        proto = copy.copy(self)
        proto._copies = None
        self._copies = []
        for nom, sd in zip(nominals, seeds):
            c = copy.deepcopy(proto)
            c.reset(seed=sd, nominal=nom)
            self._copies.append(c)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        """Torques ``(B, N, 3)`` N·m, body frame, for observations ``(B, N, D)``."""
        if not self._single_env():
            raise NotImplementedError(f"{type(self).__name__}: implement act_batch")
        if self._copies is None:
            raise RuntimeError(f"{type(self).__name__}: act_batch() before reset_batch()")
        obs = np.asarray(obs)
        B, N = obs.shape[:2]
        names = agent_names(N)
        out = np.empty((B, N, 3))
        for b, pol in enumerate(self._copies):
            u = pol.act({a: obs[b, i] for i, a in enumerate(names)})
            out[b] = np.stack([np.asarray(u[a], dtype=np.float64) for a in names])
        return out

    def reset_envs(self, mask: NDArray, nominals: Sequence[NominalModel] | None = None,
                   seeds: Sequence[int | None] | None = None) -> None:
        """Restart the episodes of envs ``mask (B,)``; ``nominals``/``seeds`` give one
        entry per *restarted* env (None: keep its nominal model)."""
        idx = np.flatnonzero(np.asarray(mask, dtype=bool))
        if self._single_env():
            noms = [None] * len(idx) if nominals is None else list(nominals)
            sds = _check_seeds(seeds, len(idx))
            for k, b in enumerate(idx):
                c = self._copies[b]
                c.reset(seed=sds[k], nominal=noms[k] if noms[k] is not None else c.nominal)
            return
        raise NotImplementedError(f"{type(self).__name__}: implement reset_envs")

    def correct_applied_torque(self, delta: NDArray) -> None:
        """The applied torque differed from this policy's own clipped command by
        ``delta (B, N, 3)`` N·m at the last step. Stateless policies ignore it; policies
        that integrate their own command (observers) must override."""

    def internals_batch(self) -> dict[str, NDArray]:
        """Internal signals of the last ``act_batch``, each ``(B, N, ...)`` (default none)."""
        if self._single_env() and self._copies and type(self).internals is not Policy.internals:
            per = [c.internals() for c in self._copies]
            return {k: np.stack([d[k] for d in per]) for k in per[0] if all(k in d for d in per)}
        return {}

    def config(self) -> dict[str, Any]:
        """JSON-serialisable configuration (recorded in results and datasets)."""
        return {"policy": self.policy_id}

    # ------------------------------------------------------------------ single env
    def reset(self, seed: int | None = None, nominal: NominalModel | None = None) -> None:
        """Start one episode (B = 1). ``nominal`` replaces the model knowledge if given."""
        if nominal is not None:
            self.nominal = nominal
        if not self._single_env():
            if self.nominal is None:
                raise ValueError(f"{type(self).__name__}.reset: no nominal model "
                                 "(pass nominal=...)")
            self.reset_batch([self.nominal], [seed])

    def act(self, observations: dict[str, NDArray]) -> dict[str, NDArray[np.float64]]:
        """Joint torques ``{agent: (3,) N·m}``; agents in ``follower_i`` row order."""
        agents = sorted(observations, key=agent_index)
        U = self.act_batch(np.stack([np.asarray(observations[a]) for a in agents])[None])[0]
        return {a: U[k] for k, a in enumerate(agents)}

    def internals(self) -> dict[str, NDArray]:
        """:meth:`internals_batch` of env 0 (the single-env form)."""
        return {k: v[0] for k, v in self.internals_batch().items()}

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style adapter: stacked observations ``(N, D)`` → stacked torques ``(N, 3)``.

        Returns ``(actions, state)`` like ``stable_baselines3`` policies.
        """
        obs = np.asarray(observation)
        acts = self.act({f"follower_{i}": obs[i] for i in range(obs.shape[0])})
        return np.stack([acts[f"follower_{i}"] for i in range(obs.shape[0])]), state


def torques_to_actions(torques: NDArray, torque_limit: NDArray,
                       action_mode: str = "normalized", message_dim: int = 0,
                       message_bound: float = 1.0) -> NDArray[np.float32]:
    """Physical torques ``(..., 3)`` N·m → env actions (``u / torque_limit`` in normalized
    mode), float32. Not clipped here: the env clips and reports saturation.

    With ``message_dim = M > 0`` the env action is ``(..., 3 + M)``: a policy output of
    ``(..., 3 + M)`` has its message columns divided by ``message_bound`` in normalized
    mode (the env's message action is a fraction of the bound), one of ``(..., 3)`` sends
    a zero message (docs/communication.md).
    """
    u = np.asarray(torques, dtype=np.float64)
    if message_dim and u.shape[-1] == 3:
        u = np.concatenate([u, np.zeros(u.shape[:-1] + (message_dim,))], axis=-1)
    if action_mode == "torque":
        return u.astype(np.float32)
    if u.shape[-1] == 3:
        return (u / np.asarray(torque_limit, dtype=np.float64)).astype(np.float32)
    out = u.copy()
    out[..., :3] /= np.asarray(torque_limit, dtype=np.float64)
    out[..., 3:] /= float(message_bound)
    return out.astype(np.float32)


class ZeroPolicy(Policy):
    """Floor: zero torque."""

    policy_id = "zero"

    def reset_batch(self, nominals, seeds=None) -> None:
        self._B = len(list(nominals))

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        return np.zeros(np.shape(obs)[:-1] + (3,))

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        pass


class RandomPolicy(Policy):
    """Floor: torques uniform in ``±torque_limit``, one generator per env seeded by
    :meth:`reset_batch` (env b draws ``uniform(-lim, lim, (N, 3))`` per step)."""

    policy_id = "random"

    def reset_batch(self, nominals, seeds=None) -> None:
        nominals = list(nominals)
        seeds = _check_seeds(seeds, len(nominals))
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._lims = [np.asarray(n.torque_limit, dtype=np.float64) for n in nominals]

    def reset_envs(self, mask, nominals=None, seeds=None) -> None:
        idx = np.flatnonzero(np.asarray(mask, dtype=bool))
        sds = _check_seeds(seeds, len(idx))
        for k, b in enumerate(idx):
            self._rngs[b] = np.random.default_rng(sds[k])
            if nominals is not None:
                self._lims[b] = np.asarray(list(nominals)[k].torque_limit, dtype=np.float64)

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        B, N = np.shape(obs)[:2]
        return np.stack([rng.uniform(-lim, lim, (N, 3)) for rng, lim in zip(self._rngs, self._lims)])
