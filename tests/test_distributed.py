"""The compiled leader observer of ``fntsmc-do`` (baselines/kernels.py:
``leader_observer_rows``) against an independent numpy implementation of the same steps
(docs/controller.md §9), on observation sequences with delay, loss, pinned access,
switching links and broadcast access."""

from __future__ import annotations

import numpy as np
import pytest
from uav_attitude_env.baselines.distributed import DistributedObserverFNTSMC

from uav_attitude_env import quaternion as quat
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import rollout_batched
from uav_attitude_env.task import OBS_DIM, OBS_SLICES

_OWN, _LEAD, _SLOT = OBS_DIM, OBS_DIM + 7, OBS_DIM + 19


def _align(q, ref):
    return q * np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)


def _predict(q, w, a, steps, dt):
    h = (np.asarray(steps, dtype=np.float64) * dt)[..., None]
    return quat.multiply(q, quat.exp_rotvec((w + 0.5 * a * h) * h)), w + a * h


class NumpyObserver(DistributedObserverFNTSMC):
    """The observer written with numpy array operations over the whole batch."""

    def act_batch(self, obs):
        o = np.asarray(obs, dtype=np.float64)
        B, N, dt, M = self._B, self._N, self._dt, self._M
        Qi, lmask, lp = o[..., _OWN:_OWN + 4], o[..., _LEAD] > 0.5, o[..., _LEAD + 2:_LEAD + 12]
        ql, wl = _predict(lp[..., :4], lp[..., 4:7], lp[..., 7:10], o[..., _LEAD + 1], dt)
        al = lp[..., 7:10]
        init = self._init[:, None] & np.ones((B, N), dtype=bool)
        qp, wp = _predict(self._q, self._w, self._a, np.ones((B, N)), dt)
        q = quat.normalize(np.where(init[..., None], np.where(lmask[..., None], ql, Qi), qp))
        w = np.where(init[..., None], np.where(lmask[..., None], wl, 0.0), wp)
        a = np.where(init[..., None], np.where(lmask[..., None], al, 0.0), self._a)
        K = (o.shape[-1] - _SLOT) // (9 + M)
        wsum = np.where(lmask, o[..., OBS_SLICES["pinning"].start], 0.0)
        acc_q, acc_w, acc_a = (wsum[..., None] * _align(ql, q), wsum[..., None] * wl,
                               wsum[..., None] * al)
        for s in range(K):
            base = _SLOT + s * (9 + M)
            msg = o[..., base + 9:base + 19]
            mk = (o[..., base] > 0.5) & (np.linalg.norm(msg[..., :4], axis=-1) > 0.5)
            wt = np.where(mk, o[..., base + 1], 0.0)
            qj, wj = _predict(msg[..., :4], msg[..., 4:7], msg[..., 7:10], o[..., base + 2] + 1.0, dt)
            qj = quat.normalize(np.where(mk[..., None], qj, q))
            acc_q += wt[..., None] * _align(qj, q)
            acc_w += wt[..., None] * wj
            acc_a += wt[..., None] * msg[..., 7:10]
            wsum = wsum + wt
        has = (wsum > 0)[..., None]
        safe = np.where(has, wsum[..., None], 1.0)
        q = np.where(has, quat.normalize(np.where(has, acc_q / safe, q)), q)
        w, a = np.where(has, acc_w / safe, w), np.where(has, acc_a / safe, a)
        direct = ((~self._pinned[:, None]) & lmask)[..., None]
        q, w, a = np.where(direct, _align(ql, q), q), np.where(direct, wl, w), np.where(direct, al, a)
        self._q, self._w, self._a = q, w, a
        self._init[:] = False
        qe = quat.multiply(quat.conjugate(q), Qi)
        v = np.array(o[..., :OBS_DIM])
        wd = quat.rotate(qe, w)
        v[..., OBS_SLICES["attitude_error"]] = qe
        v[..., OBS_SLICES["leader_rate"]] = wd
        v[..., OBS_SLICES["rate_error"]] = o[..., _OWN + 4:_OWN + 7] - wd
        v[..., OBS_SLICES["leader_acceleration"]] = quat.rotate(qe, a)
        out = np.zeros((B, N, 3 + M))
        out[..., :3] = self.inner.act_batch(v)
        out[..., 3:13] = np.concatenate([q, w, a], axis=-1)
        return out


@pytest.mark.parametrize("scenario,steps,overrides", [
    ("realistic", 250, {}),  # pinned, delay, bursty loss, lag, sensor delay and noise
    ("switching", 520, {}),  # the links switch at 5 s
    ("comm-loss", 150, {}),  # broadcast access
    ("pinned", 250, {"num_followers": 6,
                     "communication": {"leader_access": "pinned", "message_dim": 10,
                                       "delay": 0.05, "loss": 0.3}}),
])
def test_compiled_observer_matches_numpy(scenario, steps, overrides):
    """Fed the same observations (those of a closed-loop episode), the compiled and the
    numpy observer give the same estimates, torques and messages to 1e-12 at every step,
    from the first step (initialisation) through delays, losses and link switches."""
    seeds = [3, 4]
    trajs = rollout_batched(scenario, make_policy("fntsmc-do"), seeds, max_steps=steps,
                            record=("observations",), **overrides)
    obs = np.stack([t.observations for t in trajs], axis=1).astype(np.float64)  # (T+1, B, N, D)
    from uav_attitude_env.batched import BatchedCoopAttitude

    env = BatchedCoopAttitude(scenario, len(seeds), autoreset=False, **overrides)
    env.reset(seed=seeds)
    fast, ref = make_policy("fntsmc-do"), NumpyObserver()
    fast.reset_batch(env.nominal_models(), seeds)
    ref.reset_batch(env.nominal_models(), seeds)
    worst = 0.0
    for k in range(obs.shape[0] - 1):
        a, b = fast.act_batch(obs[k]), ref.act_batch(obs[k])
        scale = np.maximum(1.0, np.abs(b))
        worst = max(worst, float(np.max(np.abs(a - b) / scale)))
        est = fast.internals_batch()["leader_estimate"]
        np.testing.assert_allclose(est, np.concatenate([ref._q, ref._w, ref._a], axis=-1),
                                   rtol=0, atol=1e-12, err_msg=f"step {k}")
    assert worst < 1e-12, worst
    # the team follows the moving leader through the graph
    assert np.max(np.abs(est[..., 4:7])) > 0.01
