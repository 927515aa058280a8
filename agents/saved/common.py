"""What every saved-agent module shares, with no dependency on the others: the refusal
error, torch imported on first use, one-thread inference of a small network, and the
observation normalisation the agents apply (with its running update, for training).

This module imports nothing of the agents package, so the format, the predictors and the
graph actor (:mod:`~uav_attitude_env.agents.graph_policy`) can all depend on it without
a cycle (tests/test_structure.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["AgentFileError", "torch_module", "run_one_thread", "normalize", "RunningNorm"]


class AgentFileError(ValueError):
    """A saved agent is malformed or unsafe; the message names the file and the field."""


def torch_module():
    """torch, imported on first use (this package never imports it at module level)."""
    import torch

    return torch


def run_one_thread(net: Any, x: Any) -> np.ndarray:
    """``net(x)`` without gradients on one intra-op thread, as float64 numpy. With torch's
    default (all cores) a busy machine made evaluation of these small networks ~60x slower
    (measured: 20 s against 0.3 s for 20 episodes of 500 steps while a training run used
    the other core). The caller's setting is restored afterwards."""
    torch = torch_module()
    threads = torch.get_num_threads()
    if threads != 1:
        torch.set_num_threads(1)
    try:
        with torch.no_grad():
            return net(x).numpy().astype(np.float64)
    finally:
        if threads != 1:
            torch.set_num_threads(threads)


def normalize(x: np.ndarray, mean: np.ndarray, var: np.ndarray, clip: float,
              epsilon: float) -> np.ndarray:
    """VecNormalize's ``clip((x − mean) / sqrt(var + ε), ±clip)`` as float32."""
    y = (x - mean) / np.sqrt(var + epsilon)
    return np.clip(y, -clip, clip).astype(np.float32)


class RunningNorm:
    """Running mean and variance of rows (SB3's ``RunningMeanStd`` update), and
    VecNormalize's ``clip((x − mean)/sqrt(var + ε), ±clip)`` as float32 (the formula the
    saved agent applies, :class:`~uav_attitude_env.agents.saved.predictor.ActorPredictor`)."""

    def __init__(self, width: int, clip: float, epsilon: float = 1e-8) -> None:
        self.mean = np.zeros(width)
        self.var = np.ones(width)
        self.count = 1e-4
        self.clip, self.epsilon = float(clip), float(epsilon)

    def update(self, x: np.ndarray) -> None:
        bm, bv, bc = x.mean(axis=0), x.var(axis=0), x.shape[0]
        delta, tot = bm - self.mean, self.count + bc
        m2 = self.var * self.count + bv * bc + delta**2 * self.count * bc / tot
        self.mean, self.var, self.count = self.mean + delta * bc / tot, m2 / tot, tot

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return normalize(x, self.mean, self.var, self.clip, self.epsilon)

    def stats(self) -> dict[str, Any]:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "clip": self.clip,
                "epsilon": self.epsilon}
