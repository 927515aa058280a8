"""Matplotlib rendering of follower/leader body triads and the error history (lazy import)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from uav_attitude_env import quaternion as quat


def render_frame(Q: NDArray, Qd: NDArray, history: NDArray, dt: float, fig=None, human=False):
    """Draw the body axes of each follower (and the leader, dashed) and the error history.

    Args:
        Q: ``(N, 4)`` follower attitudes. Qd: ``(4,)`` leader attitude.
        history: ``(T, N)`` attitude error angles, deg. dt: control period, s.
        fig: a figure from a previous call to reuse. human: show the window.

    Returns:
        ``(rgb uint8 array (H, W, 3), figure)``.
    """
    import matplotlib

    if not human:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    n = Q.shape[0]
    if fig is None:
        fig = plt.figure(figsize=(8, 4), dpi=80)
    fig.clf()
    cols = int(np.ceil(np.sqrt(n + 1)))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    colors = ("tab:red", "tab:green", "tab:blue")
    offsets = [(np.array([k % cols, k // cols, 0.0]) * 2.5) for k in range(n + 1)]
    Rd = quat.to_rotation_matrix(Qd)
    for k in range(n + 1):
        R = Rd if k == n else quat.to_rotation_matrix(Q[k])
        o = offsets[k]
        for a in range(3):
            ax3.plot(*zip(o, o + R[:, a], strict=False), color=colors[a], ls="--" if k == n else "-")
        ax3.text(*(o + np.array([0, 0, 1.2])), "leader" if k == n else f"{k}", fontsize=7)
    ax3.set_axis_off()
    ax3.set_title("body axes (x red, y green, z blue)", fontsize=8)
    ax = fig.add_subplot(1, 2, 2)
    if len(history):
        t = np.arange(len(history)) * dt
        for i in range(n):
            ax.semilogy(t, np.maximum(history[:, i], 1e-6), lw=1, label=f"follower_{i}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("attitude error [deg]")
    if n <= 8:
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    if human:
        plt.pause(0.001)
    return img, fig
