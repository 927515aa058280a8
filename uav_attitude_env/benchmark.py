"""The ``benchmark`` command: simulation speed, single env and batched.

``uav-attitude benchmark`` prints:

* steps/s and µs/step of the paper scenario through the PettingZoo ParallelEnv API with
  zero actions (4 followers, auto-reset on truncation);
* the cost of one bare physics step: :func:`simulator.step` for one env of 4 bodies (RK4,
  leader, observations), the follower RK4 kernel alone, and the same RK4 in plain numpy.

``uav-attitude benchmark --batched`` prints agent-steps/s (``B·N`` follower steps per
second) of :class:`~uav_attitude_env.batched.BatchedCoopAttitude` for B ∈ {1, 64, 1024,
8192}, N = 4, with zero actions and with the FNTSMC+NDO expert in the loop
(``baselines.fntsmc.FNTSMC.act_batch``), next to a plain vectorised numpy RK4 step of the
same physics (:func:`numpy_rk4_step`, timed in the same process; physics only, no
observations/rewards) and the ratio to it.

Every configuration is timed ``--repeats`` times for about ``--seconds`` each; printed are
the best and the median wall time and, in brackets, the best CPU time of this process
(``time.process_time``), which on a shared machine is the closest estimate of one
dedicated core. Everything runs on one core (the numba kernels are serial), except the
threaded rows of ``--communication`` (``BatchedCoopAttitude(threads=n)``), printed apart.

``--communication`` times each pair, stage off and on, in alternating runs and prints
their paired ratio (:func:`time_alternating`): on a virtual machine whose speed drifts by
tens of percent within a minute, off and on timed one after the other can differ by the
drift alone.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["numpy_rk4_step", "Timing", "time_call", "time_alternating", "bench_single",
           "bench_batch_size", "bench_batched", "bench_rollouts", "bench_communication",
           "COMM_BENCH"]

#: what ``benchmark --communication`` switches on: 50 ms links, 10 % loss, M = 4 messages
COMM_BENCH = {"communication": {"delay": 0.05, "loss": 0.1, "message_dim": 4}}


# --------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------


class Timing(NamedTuple):
    """Seconds per call: best and median wall time over the runs, and the best CPU time
    (``time.process_time``: what this process itself used; less sensitive to other load
    on a shared machine)."""

    best: float
    median: float
    cpu: float


def time_call(fn: Callable[[], object], seconds: float = 0.5, repeats: int = 3) -> Timing:
    """Time ``fn``: ``repeats`` runs of about ``seconds`` each, after a warm-up call
    (:func:`time_alternating` of the one callable)."""
    return time_alternating({"fn": fn}, seconds, repeats)[0]["fn"]


def time_alternating(fns: dict[str, Callable[[], object]], seconds: float = 0.5,
                     repeats: int = 3) -> tuple[dict[str, Timing], dict[str, float]]:
    """Time several callables in alternating runs: run r of every one, then run r + 1 of
    every one, …, so a machine whose speed drifts slows them alike. Returns the
    :class:`Timing` of each and, for each one after the first, its **paired ratio**: the
    median over the runs of its wall time divided by the first one's in the same round."""
    n = {}
    for name, fn in fns.items():
        fn()  # warm-up (compilation, caches)
        t0 = time.perf_counter()
        fn()
        n[name] = max(1, int(seconds / max(time.perf_counter() - t0, 1e-7)))
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            for _ in range(n[name]):
                fn()
            wall[name].append((time.perf_counter() - t0) / n[name])
            cpu[name].append((time.process_time() - c0) / n[name])
    first = np.array(wall[next(iter(fns))])
    timing = {k: Timing(min(wall[k]), float(np.median(wall[k])), min(cpu[k])) for k in fns}
    ratio = {k: float(np.median(np.array(wall[k]) / first)) for k in list(fns)[1:]}
    return timing, ratio


# --------------------------------------------------------------------------------------
# Numpy reference: the same physics as dynamics.follower_rk4_rows, vectorised
# --------------------------------------------------------------------------------------


def numpy_rk4_step(Q: NDArray, W: NDArray, U: NDArray, J: NDArray, Jinv: NDArray,
                   t: NDArray, h: float, nsub: int, amp: NDArray, freq: NDArray,
                   phase: NDArray, bias: NDArray) -> tuple[NDArray, NDArray]:
    """One control step of M rigid bodies in plain vectorised numpy (reference, not used).

    Same model as the compiled core: ``Q̇ = ½ Q ⊙ [ω; 0]``, ``J ω̇ = u − ω × Jω + d(t)``,
    classical RK4 with the torque held, ``d(t) = bias + Σ_k a sin(ν t + φ)`` evaluated in
    the stages, ``nsub`` substeps of ``h`` s, quaternion renormalised after each.

    Args:
        Q: ``(M, 4)`` scalar-last attitudes; W: ``(M, 3)`` body rates, rad/s.
        U: ``(M, 3)`` torque, N·m; J, Jinv: ``(M, 3, 3)`` inertia and inverse, kg·m².
        t: ``(M,)`` start time, s; amp/freq/phase: ``(M, 3, K)``; bias: ``(M, 3)`` N·m.

    Returns:
        New ``(Q, W)``.
    """

    # structure of arrays: one (M,) array per component, so every operation is one
    # vectorised ufunc call (np.stack / np.cross / einsum on (M, 3) are 2-3x slower)
    x = [Q[:, 0], Q[:, 1], Q[:, 2], Q[:, 3], W[:, 0], W[:, 1], W[:, 2]]
    u = [U[:, 0], U[:, 1], U[:, 2]]
    Jc = [[J[:, i, j] for j in range(3)] for i in range(3)]
    Ic = [[Jinv[:, i, j] for j in range(3)] for i in range(3)]
    ampT, freqT, phT = (np.moveaxis(a, -1, 0) for a in (amp, freq, phase))  # (K, M, 3)

    def dist(tt: NDArray) -> NDArray:
        s = np.sin(freqT * tt[:, None] + phT)
        s *= ampT
        return bias + s.sum(axis=0)  # (M, 3)

    def rhs(y: list[NDArray], d: NDArray) -> list[NDArray]:
        qx, qy, qz, qw, a, b, c = y
        hx = Jc[0][0] * a + Jc[0][1] * b + Jc[0][2] * c
        hy = Jc[1][0] * a + Jc[1][1] * b + Jc[1][2] * c
        hz = Jc[2][0] * a + Jc[2][1] * b + Jc[2][2] * c
        t0 = u[0] + d[:, 0] - (b * hz - c * hy)
        t1 = u[1] + d[:, 1] - (c * hx - a * hz)
        t2 = u[2] + d[:, 2] - (a * hy - b * hx)
        return [0.5 * (qw * a + qy * c - qz * b), 0.5 * (qw * b + qz * a - qx * c),
                0.5 * (qw * c + qx * b - qy * a), -0.5 * (qx * a + qy * b + qz * c),
                Ic[0][0] * t0 + Ic[0][1] * t1 + Ic[0][2] * t2,
                Ic[1][0] * t0 + Ic[1][1] * t1 + Ic[1][2] * t2,
                Ic[2][0] * t0 + Ic[2][1] * t1 + Ic[2][2] * t2]

    for _ in range(nsub):
        d0, dm, d1 = dist(t), dist(t + 0.5 * h), dist(t + h)
        k1 = rhs(x, d0)
        k2 = rhs([xi + 0.5 * h * ki for xi, ki in zip(x, k1)], dm)
        k3 = rhs([xi + 0.5 * h * ki for xi, ki in zip(x, k2)], dm)
        k4 = rhs([xi + h * ki for xi, ki in zip(x, k3)], d1)
        x = [xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
             for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
        n = np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3])
        x[:4] = [xi / n for xi in x[:4]]
        t = t + h
    return np.stack(x[:4], axis=1), np.stack(x[4:], axis=1)


def _rows_of(core) -> dict[str, NDArray]:
    """Flattened per-row physics inputs of a batched core's current episodes."""
    p, s = core.params, core.state
    M = p.B * p.N
    return dict(Q=s.Q.reshape(M, 4).copy(), W=s.W.reshape(M, 3).copy(), U=np.zeros((M, 3)),
                J=p.J, Jinv=p.Jinv, t=np.repeat(s.t, p.N), h=p.control_dt / p.substeps,
                nsub=p.substeps, amp=p.amp, freq=p.freq, phase=p.phase, bias=p.bias)


# --------------------------------------------------------------------------------------
# Benchmarks
# --------------------------------------------------------------------------------------


def bench_single(scenario: str = "paper2022", seconds: float = 0.5, repeats: int = 3
                 ) -> dict[str, tuple[float, float]]:
    """:class:`Timing` of the single-env ParallelEnv step and of bare physics steps."""
    from uav_attitude_env import simulator as sim
    from uav_attitude_env.batched import BatchedCoopAttitude
    from uav_attitude_env.env import CoopAttitudeParallelEnv

    env = CoopAttitudeParallelEnv(scenario)
    env.reset(seed=0)
    zero = {a: np.zeros(3, dtype=np.float32) for a in env.possible_agents}

    def env_step() -> None:
        if not env.agents:
            env.reset()
        env.step(zero)

    out = {"parallel_env.step": time_call(env_step, seconds, repeats)}
    core = BatchedCoopAttitude(scenario, 1)
    core.reset(seed=0)
    p, st = core.params, core.state
    u = np.zeros((1, core.num_followers, 3))
    out["simulator.step (B=1)"] = time_call(lambda: sim.step(p, st, u), seconds, repeats)
    r = _rows_of(core)
    out["RK4 kernel (4 bodies)"] = time_call(_kernel_call(r), seconds, repeats)
    out["numpy RK4 (4 bodies)"] = time_call(lambda: numpy_rk4_step(**r), seconds, repeats)
    return out


def _kernel_call(r: dict[str, NDArray]) -> Callable[[], None]:
    """The compiled follower RK4 kernel on copies of the rows ``r`` (in place)."""
    from uav_attitude_env import dynamics as dyn

    Q, W = r["Q"].copy(), r["W"].copy()
    return lambda: dyn.follower_rk4_rows(Q, W, r["U"], r["J"], r["Jinv"], r["t"], r["h"],
                                          r["nsub"], r["amp"], r["freq"], r["phase"],
                                          r["bias"])


def _expert_loop(scenario: str, B: int) -> Callable[[], None]:
    """One batched env step with the FNTSMC+NDO expert acting."""
    from uav_attitude_env.batched import BatchedCoopAttitude
    from uav_attitude_env.registry import make_policy

    pol = make_policy("fntsmc")
    core = BatchedCoopAttitude(scenario, B)
    obs, _ = core.reset(seed=0)
    pol.reset_batch(core.nominal_models())
    lim = core.torque_limits[:, None, :]
    state = {"obs": obs}

    def step() -> None:
        u = pol.act_batch(state["obs"])
        r = core.step(u / lim)
        if r.done.any():
            pol.reset_envs(r.done)
        state["obs"] = r.obs

    return step


def bench_batch_size(B: int, scenario: str = "paper2022", seconds: float = 0.5,
                     repeats: int = 3, expert: bool = True) -> dict[str, object]:
    """:class:`Timing` per batched step: zero actions, expert, numpy RK4 and the RK4 kernel."""
    from uav_attitude_env.batched import BatchedCoopAttitude

    core = BatchedCoopAttitude(scenario, B)
    core.reset(seed=0)
    N = core.num_followers
    zero = np.zeros((B, N, 3), dtype=np.float32)
    res: dict[str, object] = {"B": B, "N": N}
    res["zero"] = time_call(lambda: core.step(zero), seconds, repeats)
    if expert:
        res["expert"] = time_call(_expert_loop(scenario, B), seconds, repeats)
    r = _rows_of(core)
    res["numpy"] = time_call(lambda: numpy_rk4_step(**r), seconds, repeats)
    res["kernel"] = time_call(_kernel_call(r), seconds, repeats)
    # the reference is the same physics: one step agrees with the compiled kernel
    Qn, Wn = numpy_rk4_step(**r)
    r2 = dict(r, Q=r["Q"].copy(), W=r["W"].copy())
    _kernel_call(r2)  # warm
    from uav_attitude_env import dynamics as dyn

    dyn.follower_rk4_rows(r2["Q"], r2["W"], r["U"], r["J"], r["Jinv"], r["t"], r["h"],
                           r["nsub"], r["amp"], r["freq"], r["phase"], r["bias"])
    res["max_diff"] = float(max(np.abs(Qn - r2["Q"]).max(), np.abs(Wn - r2["W"]).max()))
    return res


def bench_batched(sizes=(1, 64, 1024, 8192), scenario: str = "paper2022", seconds: float = 0.5,
                  repeats: int = 3, expert: bool = True) -> list[dict[str, object]]:
    """:func:`bench_batch_size` for each batch size."""
    return [bench_batch_size(B, scenario, seconds, repeats, expert) for B in sizes]


def bench_rollouts(n: int = 16, scenario: str = "paper2022", steps: int = 500,
                   policy: str = "fntsmc") -> dict[str, float]:
    """Wall time (s) of ``n`` expert episodes of ``steps`` steps: ``run_episode`` one by one
    vs one :func:`~uav_attitude_env.rollout.rollout_batched` call (same results)."""
    from uav_attitude_env.registry import make_policy
    from uav_attitude_env.rollout import rollout_batched, run_episode

    seeds = list(range(n))
    rollout_batched(scenario, make_policy(policy), seeds[:2], max_steps=2)  # warm-up
    t0 = time.perf_counter()
    for s in seeds:
        run_episode(scenario, make_policy(policy), seed=s, max_steps=steps)
    t1 = time.perf_counter()
    rollout_batched(scenario, make_policy(policy), seeds, max_steps=steps,
                    record=("attitude_error_deg", "torque"))
    t2 = time.perf_counter()
    return {"run_episode": t1 - t0, "rollout_batched": t2 - t1}


def bench_communication(scenario: str = "paper2022", B: int = 1024, seconds: float = 0.5,
                        repeats: int = 3, threads: int | None = None) -> dict[str, object]:
    """:class:`Timing` of a step with the communication stage off and on (:data:`COMM_BENCH`):
    the single ParallelEnv (N = 4 for the paper) and the batched env with ``B`` envs, zero
    actions (messages included). The batched env is timed serial (``"batched off"``,
    ``"batched on"``, the default ``threads=1``) and with ``threads`` threads
    (``"threaded off"``, ``"threaded on"``; default: the machine's cores, at least 2). Each
    pair off/on runs in this process in alternating runs (:func:`time_alternating`);
    ``"<pair> ratio"`` is its paired on/off ratio of wall time, ``"threads"`` the thread
    count."""
    import os

    from uav_attitude_env.batched import BatchedCoopAttitude
    from uav_attitude_env.env import CoopAttitudeParallelEnv

    threads = max(2, os.cpu_count() or 1) if threads is None else int(threads)
    out: dict[str, object] = {"threads": threads}
    pairs: dict[str, dict[str, Callable[[], object]]] = {"single": {}, "batched": {},
                                                         "threaded": {}}
    for tag, kw in (("off", {}), ("on", COMM_BENCH)):
        env = CoopAttitudeParallelEnv(scenario, **kw)
        env.reset(seed=0)
        zero = {a: np.zeros(env.action_space(a).shape, dtype=np.float32)
                for a in env.possible_agents}

        def env_step(env=env, zero=zero) -> None:
            if not env.agents:
                env.reset()
            env.step(zero)

        pairs["single"][tag] = env_step
        for name, th in (("batched", 1), ("threaded", threads)):
            core = BatchedCoopAttitude(scenario, B, threads=th, **kw)
            core.reset(seed=0)
            za = np.zeros((B, core.num_followers) + core.single_action_space.shape,
                          np.float32)
            pairs[name][tag] = lambda core=core, za=za: core.step(za)
    for name, fns in pairs.items():
        timing, ratio = time_alternating(fns, seconds, repeats)
        out[f"{name} off"], out[f"{name} on"] = timing["off"], timing["on"]
        out[f"{name} ratio"] = ratio["on"]
    return out
