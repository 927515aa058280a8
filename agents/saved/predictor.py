"""Predictors: an exported actor's inputs to actions in [−1, 1], with per-row memory for
frame stacking (the part of a saved agent that runs; :mod:`.format` reads the files).

Only torch is imported here (lazily), never stable-baselines3.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from uav_attitude_env.agents.saved.common import normalize, run_one_thread, torch_module

__all__ = ["Predictor", "ActorPredictor", "as_predictor", "predictor_rows", "start_episodes",
           "restart_episodes"]


def predictor_rows(envs: Any, n_followers: int, layout: str) -> np.ndarray:
    """The predictor rows of env indices ``envs``: one row per follower (``shared`` layout,
    rows ``b·N … b·N + N − 1``) or one per env (``centralized``)."""
    idx = np.asarray(envs, dtype=np.int64).ravel()
    if layout == "shared":
        return (idx[:, None] * n_followers + np.arange(n_followers)).ravel()
    return idx


def start_episodes(predictor: Predictor, nominals: list, layout: str) -> np.ndarray:
    """New episodes for every env of a batch: the predictor's frame history is cleared.

    Returns:
        the torque limits ``(B, 1, 3)`` of ``nominals``, N·m.
    """
    n = nominals[0].num_followers
    predictor.reset(len(predictor_rows(np.arange(len(nominals)), n, layout)))
    return np.stack([np.asarray(m.torque_limit, dtype=np.float64) for m in nominals])[:, None, :]


def restart_episodes(predictor: Predictor, limits: np.ndarray, mask: Any, nominals: Any,
                     n_followers: int, layout: str) -> None:
    """New episodes for the envs in ``mask``: their rows' history is cleared and, given
    their new ``nominals``, their rows of ``limits`` (B, 1, 3) are updated in place."""
    idx = np.flatnonzero(np.asarray(mask, dtype=bool))
    if nominals is not None:
        for k, b in enumerate(idx):
            limits[b, 0] = np.asarray(list(nominals)[k].torque_limit, dtype=np.float64)
    predictor.reset_rows(predictor_rows(idx, n_followers, layout))


class Predictor:
    """``x (rows, width) -> actions (rows, k)`` in [−1, 1]; stateless by default.

    ``reset(rows)`` starts new episodes for ``rows`` input rows (one per follower in the
    shared layout, one per env in the centralised one); ``reset_rows(idx)`` restarts
    some. Stateful predictors (frame stacking) override them.
    """

    def reset(self, rows: int) -> None:
        """Start new episodes for ``rows`` rows."""

    def reset_rows(self, idx: Any) -> None:
        """Restart the episodes of rows ``idx``."""

    def __call__(self, x: Any) -> Any:
        raise NotImplementedError


class _Callable(Predictor):
    def __init__(self, fn: Any) -> None:
        self.fn = fn

    def __call__(self, x: Any) -> Any:
        return self.fn(x)


def as_predictor(fn: Any) -> Predictor:
    """A :class:`Predictor` from a predictor or a plain (stateless) callable."""
    return fn if isinstance(fn, Predictor) else _Callable(fn)


class ActorPredictor(Predictor):
    """Deterministic actions of an exported actor: normalise each observation frame with
    the saved VecNormalize statistics, stack the last ``frame_stack`` frames (zeros before
    the first, as SB3's ``VecFrameStack``), run the network.

    Args:
        actor: the network (:func:`make_mlp_actor`).
        obs_norm: ``{"mean", "var", "clip", "epsilon"}`` or None.
        frame_stack: frames per input.
    """

    def __init__(self, actor: Any, obs_norm: dict[str, Any] | None, frame_stack: int = 1) -> None:
        self.actor = actor
        self.obs_norm = obs_norm
        self.k = int(frame_stack)
        self.width = actor.net[0].in_features // self.k
        self._hist: np.ndarray | None = None

    def reset(self, rows: int) -> None:
        self._hist = np.zeros((rows, self.k * self.width), dtype=np.float32)

    def reset_rows(self, idx: Any) -> None:
        if self._hist is not None:
            self._hist[idx] = 0.0

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """VecNormalize's ``clip((x − mean) / sqrt(var + eps), ±clip)``, float32."""
        n = self.obs_norm
        if n is None:
            return x.astype(np.float32)
        return normalize(x, n["mean"], n["var"], n["clip"], n["epsilon"])

    def __call__(self, x: Any) -> np.ndarray:
        torch = torch_module()
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.width:
            raise ValueError(f"model inputs: expected (rows, {self.width}), got {x.shape} "
                             "(trained for another number of followers or layout?)")
        f = self.normalize(x)
        if self.k > 1:
            if self._hist is None or self._hist.shape[0] != f.shape[0]:
                self.reset(f.shape[0])
            self._hist = np.concatenate([self._hist[:, self.width:], f], axis=1)
            f = self._hist
        return run_one_thread(self.actor, torch.as_tensor(f))
