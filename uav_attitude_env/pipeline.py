"""The compiled steps of the env shell: every stage of a step in one call.

``BatchedCoopAttitude.step`` (:mod:`uav_attitude_env.batched`) chooses, in one place,
between these fast paths and the staged one (sensor noise, extension terms, masked steps):

* :func:`fused_step`: physics then outputs, with perfect information;
* :func:`fused_link_step`: physics → measurement → transmission → observation
  (:func:`pipeline_rows`) then outputs, with a communication stage.

They compose the kernels of :mod:`~uav_attitude_env.simulator`,
:mod:`~uav_attitude_env.transmission` and :mod:`~uav_attitude_env.task`; no new math. Arrays
travel grouped in tuples (state in, state out, constants, outputs, stage buffers).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from uav_attitude_env import dynamics as _dyn
from uav_attitude_env import simulator as sim
from uav_attitude_env.task import outputs_rows
from uav_attitude_env.transmission import link_age_rows, measure_rows, observe_rows, transmit_rows

__all__ = ["obs32_rows", "fused_step", "fused_link_step", "pipeline_rows"]


@njit(cache=True, error_model="numpy")
def pipeline_rows(s0, U, bias, P, s1, out, lag, stage, msg, obs, age):
    """Physics → measurement → transmission → observation of one step, one compiled call
    (the fast path with a communication stage: no sensor noise, no extension terms).

    ``stage = (hist, ds, rings, held, buf, lk, key, graph, pinned, slot_src, active,
    first, Qm, Wm, lr)`` are :class:`LinkStage`'s buffers; ``obs (B, N, D)`` receives the
    observations, ``age (B, N, N+1)`` the link ages. Composes the transmission kernels
    and :func:`simulator.step_rows`; no new math.
    """
    hist, ds, rings, held, buf, lk, key, graph, pinned, slot_src, active, first, Qm, Wm, \
        lr = stage
    sim.step_rows(s0, U, bias, P, s1, out, lag)
    Q, W, Qd, k, t1 = s1
    _dyn.sinusoid_rows(P[6], P[7], P[8], P[9], t1, lr, True)
    if ds > 0:
        measure_rows(hist, Q, W, k, ds, active, Qm, Wm)
        transmit_rows(k, active, first, Qm, Wm, msg, Qd, lr, rings, held, buf, lk, key,
                      graph, pinned, slot_src)
        observe_rows(k, active, Qm, Wm, held, buf[0], graph, slot_src, obs)
    else:
        transmit_rows(k, active, first, Q, W, msg, Qd, lr, rings, held, buf, lk, key,
                      graph, pinned, slot_src)
        observe_rows(k, active, Q, W, held, buf[0], graph, slot_src, obs)
    link_age_rows(k, buf[0], age)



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


@njit(cache=True, error_model="numpy")
def fused_step(s0, U, bias, P, s1, out, lag, O):
    """``simulator.step_rows`` then ``task.outputs_rows`` in one compiled call (the step of
    a batch without sensor noise, extension terms or a communication stage); composes them,
    no new math. ``O = (w, torque, lim, wdiv, max_rate, num_steps, hi, obs32, reward, err,
    team, term, trunc, div)``, the arguments of ``outputs_rows`` after ``obs, cost``."""
    sim.step_rows(s0, U, bias, P, s1, out, lag)
    w, torque, lim, wdiv, max_rate, num_steps, hi, obs32, reward, err, team, term, trunc, \
        div = O
    Q, W, _, k, _ = s1
    dt = P[12]
    return outputs_rows(out[2], out[3], w, torque, lim, Q, W, k, wdiv, dt, max_rate,
                        num_steps, hi, obs32, reward, err, team, term, trunc, div)


@njit(cache=True, error_model="numpy")
def fused_link_step(s0, U, bias, P, s1, out, lag, stage, msg, age, O):
    """``transmission.pipeline_rows`` then ``task.outputs_rows``: the step of a batch with a
    communication stage, one compiled call (the observations are written over the true
    ones in ``out[2]``); composes them, no new math."""
    pipeline_rows(s0, U, bias, P, s1, out, lag, stage, msg, out[2], age)
    w, torque, lim, wdiv, max_rate, num_steps, hi, obs32, reward, err, team, term, trunc, \
        div = O
    Q, W, _, k, _ = s1
    return outputs_rows(out[2], out[3], w, torque, lim, Q, W, k, wdiv, P[12], max_rate,
                        num_steps, hi, obs32, reward, err, team, term, trunc, div)
