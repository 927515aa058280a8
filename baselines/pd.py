"""Quaternion PD floor (docs/spec.md §B.8), optionally with the NDO of docs/spec.md §B.6.

``uᵢ = −K_p q̃ᵢ − K_d ω̃ᵢ − ΔM̂ᵢ`` with K_p = K_d = 40 (N·m, N·m·s) at the paper's scale
(J* = 20 I). ΔM̂ ≡ 0 without an observer (``pd``) and the O2 estimate with one
(``pd-ndo``). Gains scale with the nominal inertia c and time scale λ like the FNTSMC
(:mod:`baselines.fntsmc`): ``K_p · cλ²``, ``K_d · cλ``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.baselines.common import (
    REFERENCE_INERTIA,
    ClassicalController,
    NominalBatch,
    check_gain,
)
from uav_attitude_env.baselines.fntsmc import FNTSMCGains
from uav_attitude_env.baselines.kernels import OBSERVERS, pd_rows

from uav_attitude_env.scenario import NominalModel

__all__ = ["QuaternionPD"]


class QuaternionPD(ClassicalController):
    """Quaternion PD ``u = −K_p q̃ − K_d ω̃ (− ΔM̂)`` per follower (docs/spec.md §B.8).

    Args:
        nominal: controller model knowledge.
        kp, kd: gains at the paper's scale, N·m and N·m·s.
        observer: None (PD floor) or ``"O1"``/``"O2"``/``"O3"`` (adds −ΔM̂).
        observer_gains: :class:`~uav_attitude_env.baselines.fntsmc.FNTSMCGains` supplying
            n1, n2, n3, nm, Ld.
        time_scale, reference_inertia: as for :class:`~uav_attitude_env.baselines.fntsmc.FNTSMC`.
    """

    policy_id = "pd"

    def __init__(self, nominal: NominalModel | None = None, *, kp: float = 40.0,
                 kd: float = 40.0, observer: str | None = None,
                 observer_gains: FNTSMCGains | None = None, time_scale: float = 1.0,
                 reference_inertia: float | None = REFERENCE_INERTIA,
                 policy_id: str | None = None) -> None:
        super().__init__(nominal)
        self.kp = check_gain("kp", kp)
        self.kd = check_gain("kd", kd)
        if observer not in OBSERVERS:
            raise ValueError(f"observer: {observer!r} not in ['O1', 'O2', 'O3', None]")
        self.observer = None if observer in (None, "none") else observer
        self.observer_gains = observer_gains if observer_gains is not None else FNTSMCGains()
        self.time_scale = check_gain("time_scale", time_scale)
        self.reference_inertia = reference_inertia
        if policy_id is not None:
            self.policy_id = policy_id
        self.observer_kind = OBSERVERS[self.observer]

    def config(self) -> dict[str, Any]:
        return {"policy": self.policy_id, "kp": self.kp, "kd": self.kd,
                "observer": self.observer, "time_scale": self.time_scale,
                "observer_gains": self.observer_gains.to_dict() if self.observer else None}

    def configure(self, nb: NominalBatch) -> NDArray[np.float64]:
        lam = self.time_scale
        eff = [self.observer_gains.effective(float(c), lam) for c in nb.scale]
        self._kp = np.array([self.kp * c * lam**2 for c in nb.scale])
        self._kd = np.array([self.kd * c * lam for c in nb.scale])
        n2 = self.observer != "O1"
        og = np.array([[e["n1"], e["n2"] if n2 else 0.0, e["n3"] if n2 else 0.0,
                        self.observer_gains.nm, e["l1"], e["l2"], e["l3"]] for e in eff])
        return og

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        """Torques ``(B, N, 3)`` N·m for observations ``(B, N, 21)``."""
        nb, o = self.checked_obs(obs)
        st = self.state
        pd_rows(o, nb.Js, nb.lim, nb.dt, self._kp, self._kd, st.gains, st.kind,
                 st.init, st.p1, st.p2, st.U, st.DMH)
        return st.U.copy()

    def internals_batch(self) -> dict[str, NDArray[np.float64]]:
        """``{"dM_hat": (B, N, 3)}`` N·m when an observer is used, else ``{}``."""
        return {"dM_hat": self.state.DMH.copy()} if self.observer else {}
