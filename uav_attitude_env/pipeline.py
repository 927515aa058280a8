"""The compiled steps of the env shell: every stage of a step in one call.

``BatchedCoopAttitude.step`` (:mod:`uav_attitude_env.batched`) chooses, in one place,
between these fast paths and the staged one (sensor noise, extension terms, masked steps):

* :func:`step_blocks`: physics then outputs, with perfect information;
* :func:`link_blocks`: physics → measurement → transmission → observation
  then outputs, with a communication stage.

They compose the kernels of :mod:`~uav_attitude_env.simulator`,
:mod:`~uav_attitude_env.transmission` and :mod:`~uav_attitude_env.task`; no new math. Arrays
travel grouped in tuples (state in, state out, constants, outputs, stage buffers).

**Blocks and threads.** Every stage acts on each environment independently, so the fused
steps run the whole pipeline over blocks of :data:`CHUNK` environments, one block after
the other (the block's arrays stay in cache from one stage to the next). With
``BatchedCoopAttitude(threads=n)``, n ≥ 2, :func:`run_blocks` splits the blocks into n
runs on Python threads; the kernels release the GIL (``nogil=True``), so the runs go in
parallel. A block is computed by the same code either way, so the results are bit for
bit the same for any number of threads (docs/communication.md).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from uav_attitude_env import simulator as sim
from uav_attitude_env.link_buffers import stage_rows
from uav_attitude_env.task import outputs_rows
from uav_attitude_env.transmission import (
    link_age_rows,
    measure_rows,
    observe32_rows,
    transmit_rows,
)

__all__ = ["CHUNK", "obs32_rows", "num_blocks", "step_blocks", "link_blocks", "run_blocks"]

#: environments per block of the fused steps (their arrays fit in a core's L2 cache)
CHUNK = 64


@njit(inline="always", cache=True, error_model="numpy")
def _link_rows(s1, lr, stage, msg, age):
    """Measurement and transmission of the step that ended in state ``s1``, link ages;
    returns the measured attitudes and rates (the true ones without sensor delay)."""
    hist, ds, rings, held, buf, lk, key, graph, pinned, slot_src, active, first, Qm, Wm = \
        stage
    Q, W, Qd, k, t1 = s1
    Qs, Ws = Q, W
    if ds > 0:
        measure_rows(hist, Q, W, k, ds, active, Qm, Wm)
        Qs, Ws = Qm, Wm
    transmit_rows(k, active, first, Qs, Ws, msg, Qd, lr, rings, held, buf, lk, key, graph,
                  pinned, slot_src)
    link_age_rows(k, buf[0], age)
    return Qs, Ws


@njit(cache=True, error_model="numpy")
def obs32_rows(obs, hi, obs32):
    """float32 observations clipped to ``±hi`` (the reset path of ``outputs_rows``)."""
    for e in range(obs.shape[0]):
        for i in range(obs.shape[1]):
            for j in range(obs.shape[2]):
                v = np.float32(obs[e, i, j])
                h = hi[j]
                if v > h:
                    v = h
                elif v < -h:
                    v = -h
                obs32[e, i, j] = v


# --------------------------------------------------------------------------------------
# One block of environments [lo, hi): every grouped argument cut to its rows
# --------------------------------------------------------------------------------------


@njit(inline="always", cache=True)
def _cut_phys(lo, hi, N, s0, U, bias, P, s1, out, lag, lr):
    Q0, W0, Qd0, t, k0 = s0
    Q, W, Qd, k, t1 = s1
    J, Jinv, Js, amp, freq, phase, la, lf, lp, lo_, A, b, dt, nsub, memos = P
    (mt, sv), (lmt, lsv) = memos
    d, lumped, obs, terms = out
    Ua, tau = lag
    r0, r1 = lo * N, hi * N
    return ((Q0[lo:hi], W0[lo:hi], Qd0[lo:hi], t[lo:hi], k0[lo:hi]), U[r0:r1],
            bias[r0:r1],
            (J[r0:r1], Jinv[r0:r1], Js[r0:r1], amp[r0:r1], freq[r0:r1], phase[r0:r1],
             la[lo:hi], lf[lo:hi], lp[lo:hi], lo_[lo:hi], A[lo:hi], b[lo:hi], dt, nsub,
             ((mt[r0:r1], sv[r0:r1]), (lmt[lo:hi], lsv[lo:hi]))),
            (Q[lo:hi], W[lo:hi], Qd[lo:hi], k[lo:hi], t1[lo:hi]),
            (d[lo:hi], lumped[lo:hi], obs[lo:hi], terms[lo:hi]),
            (Ua[r0:r1] if tau > 0.0 else Ua, tau), lr[lo:hi])


@njit(inline="always", cache=True)
def _cut_out(lo, hi, O):
    w, torque, lim, wdiv, max_rate, num_steps, hi_, obs32, reward, err, team, term, trunc, \
        div = O
    return (w, torque[lo:hi], lim[lo:hi], wdiv, max_rate, num_steps, hi_, obs32[lo:hi],
            reward[lo:hi], err[lo:hi], team[lo:hi], term[lo:hi], trunc[lo:hi], div[lo:hi])


@njit(inline="always", cache=True, error_model="numpy")
def _outputs(out, s1, P, O, obs_done):
    """``task.outputs_rows`` of one block (``obs_done``: the float32 observations are
    already written)."""
    w, torque, lim, wdiv, max_rate, num_steps, hi, obs32, reward, err, team, term, trunc, \
        div = O
    Q, W, _, k, _ = s1
    return outputs_rows(out[2], out[3], w, torque, lim, Q, W, k, wdiv, P[12], max_rate,
                        num_steps, hi, obs32, reward, err, team, term, trunc, div, obs_done)


@njit(cache=True, error_model="numpy")
def _step_block(lo, hi, s0, U, bias, P, s1, out, lag, lr, O):
    N = s0[0].shape[1]
    a = _cut_phys(lo, hi, N, s0, U, bias, P, s1, out, lag, lr)
    sim.step_rows(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7])
    return _outputs(a[5], a[4], a[3], _cut_out(lo, hi, O), False)


@njit(cache=True, error_model="numpy")
def _link_block(lo, hi, s0, U, bias, P, s1, out, lag, lr, fbuf, ibuf, msg, age, O):
    N = s0[0].shape[1]
    a = _cut_phys(lo, hi, N, s0, U, bias, P, s1, out, lag, lr)
    st = stage_rows(fbuf, ibuf, lo, hi)
    o = _cut_out(lo, hi, O)
    sim.step_rows(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7])
    Qs, Ws = _link_rows(a[4], a[7], st, msg[lo:hi], age[lo:hi])
    k, active, held, buf, graph, slot_src = a[4][3], st[10], st[3], st[4], st[7], st[9]
    # the observations go straight to float32 (outputs_rows then skips them)
    observe32_rows(k, active, Qs, Ws, held, buf[0], graph, slot_src, o[6], o[7])
    return _outputs(a[5], a[4], a[3], o, True)


# --------------------------------------------------------------------------------------
# The fused steps: serial and threaded drivers over the blocks
# --------------------------------------------------------------------------------------


def num_blocks(B: int) -> int:
    """Blocks of :data:`CHUNK` environments in a batch of ``B``."""
    return (B + CHUNK - 1) // CHUNK


@njit(cache=True, error_model="numpy", nogil=True)
def step_blocks(c0, c1, s0, U, bias, P, s1, out, lag, lr, O):
    """``simulator.step_rows`` then ``task.outputs_rows`` for the blocks ``c0 … c1 − 1``
    (one compiled call, no new math; the GIL is released). ``O = (w, torque, lim, wdiv,
    max_rate, num_steps, hi, obs32, reward, err, team, term, trunc, div)``, the arguments
    of ``outputs_rows`` after ``obs, terms``; ``lr (B, 6)`` a buffer for the leader rates.
    Returns the number of envs that ended."""
    B = s0[0].shape[0]
    ndone = 0
    for c in range(c0, c1):
        ndone += _step_block(c * CHUNK, min(B, (c + 1) * CHUNK), s0, U, bias, P, s1, out,
                             lag, lr, O)
    return ndone


@njit(cache=True, error_model="numpy", nogil=True)
def link_blocks(c0, c1, s0, U, bias, P, s1, out, lag, lr, fbuf, ibuf, msg, age, O):
    """The step with a communication stage for the blocks ``c0 … c1 − 1``: physics,
    measurement, transmission, observation (the observations written as float32
    directly) then ``task.outputs_rows``; one compiled call, no new math, the GIL
    released. ``fbuf, ibuf``: the stage's packed buffers (``LinkStage.fbuf, .ibuf``,
    cut into blocks by ``link_buffers.stage_rows``); ``msg (B, N, M)`` the messages
    sent, ``age (B, N, N+1)`` written. Returns the number of envs that ended."""
    B = s0[0].shape[0]
    ndone = 0
    for c in range(c0, c1):
        ndone += _link_block(c * CHUNK, min(B, (c + 1) * CHUNK), s0, U, bias, P, s1, out,
                             lag, lr, fbuf, ibuf, msg, age, O)
    return ndone


_POOLS: dict[int, ThreadPoolExecutor] = {}


def run_blocks(kernel, B: int, threads: int, *args) -> int:
    """Run ``kernel`` (:func:`step_blocks` or :func:`link_blocks`) over every block of a
    batch of ``B`` environments: in this thread for ``threads = 1``, else split into
    ``threads`` contiguous runs of blocks on a shared pool of Python threads (the
    kernels release the GIL). Blocks are disjoint rows and each is computed by the same
    code, so the result does not depend on ``threads``. Returns the number that ended."""
    n = num_blocks(B)
    if threads <= 1 or n <= 1:
        return kernel(0, n, *args)
    parts = min(threads, n)
    cuts = [n * k // parts for k in range(parts + 1)]
    pool = _POOLS.get(parts)
    if pool is None:
        pool = _POOLS[parts] = ThreadPoolExecutor(parts, thread_name_prefix="uav-step")
    futs = [pool.submit(kernel, cuts[k], cuts[k + 1], *args) for k in range(1, parts)]
    ndone = kernel(cuts[0], cuts[1], *args)  # the first run in the calling thread
    return ndone + sum(f.result() for f in futs)
