"""FNTSMC + NDO: the paper's expert, as corrected by docs/spec.md §B.4-B.7.

One control step (docs/spec.md §B.10), per environment of a batch, rows = agents:

1. From each observation: q̃ᵢ, ω̃ᵢ, sᵢ* = ω̃ᵢ + k₁q̃ᵢ + k₂h(q̃ᵢ), σᵢ = J*sᵢ*, fᵢ and xᵢ
   (eqs. (8), (9), (12); errata E15, E16, 19), see :mod:`baselines.common`.
2. S = (L+B)Σ (eq. (10), erratum E17).
3. ΔM̂ᵢ(t_k) from the observer state (eqs. (14)-(16) corrected, erratum E22).
4. Reaching law w = −Z S − β Φ(S) − α sig^r(S) (eq. (20)) and one of
   (C) U = −X − ΔM̂ + (L+B)⁻¹w (paper-faithful, centralised, erratum E25),
   (D) uᵢ = −xᵢ − ΔM̂ᵢ − zσᵢ − βΦ(σᵢ) − α sig^r(σᵢ) (decentralised),
   (J) vᵢ[k] = (wᵢ[k] + Σⱼ a_ij vⱼ[k−1])/(dᵢ + bᵢ), uᵢ = −xᵢ − ΔM̂ᵢ + vᵢ[k]
   (neighbours only, one-step-delay Jacobi iteration towards (L+B)⁻¹w).
5. Clip u to the torque limit and step the observer with the applied torque.

The command returned to the environment is the unclipped u, so the env can count
saturation; the observer always integrates the clipped torque.

**Scaling.** Gains are specified at the paper's scale (J* = 20 I kg·m², time scale 1).
For a nominal model with mean inertia c·20 kg·m² and a requested time scale λ (the loop
runs λ times faster), the effective gains follow the similarity law that maps the
paper's closed loop onto ``J → cJ, t → t/λ`` exactly::

    k₁, k₂, Z, n₁, λ₃ · λ        β · cλ²        α · c^{1−r} λ^{2−r}       φ · cλ
    n₂ · c^{1−n_m} λ^{3−n_m}      n₃, L_d · cλ³   λ₁ = 1.5 √L_d (scaled L_d)

c = 1 for ``paper2022``/``randomized`` (J* = 20 I), so their gains are the paper's.
For ``quadrotor`` (J* ≈ 1.7e-5 kg·m², 5 s episodes) use ``time_scale=4``
(registry name ``fntsmc-quadrotor``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from uav_attitude_env.baselines.common import (
    REFERENCE_INERTIA,
    ClassicalController,
    NominalBatch,
    check_gain,
)
from uav_attitude_env.baselines.kernels import OBSERVERS, fntsmc_rows

from uav_attitude_env.scenario import NominalModel

__all__ = ["FNTSMCGains", "FNTSMC", "LAWS"]

Law = Literal["C", "D", "J"]
#: law name -> kernel code
LAWS: dict[str, int] = {"C": 0, "D": 1, "J": 2}
_SWITCHING = {"sgn": 0, "sat": 1}


@dataclass(frozen=True)
class FNTSMCGains:
    """Gains at the paper's scale (docs/spec.md §B.9, erratum E31). Validated on construction.

    Attributes:
        k1, k2: sliding-surface gains, 1/s (eq. (8)).
        r: FNTSM power, 0 < r < 1 (surface and reaching law).
        g: half-width of the C¹ patch of h (erratum E16), dimensionless.
        z, beta, alpha: reaching-law gains Z (1/s), β (N·m), α; scalar or per axis (3,).
        phi: boundary layer of sat(·/φ), units of S (N·m·s); used when switching = sat.
        n1, n2, n3, nm: observer O1/O2 gains (n₁ 1/s; n₂ = n₃ = 0 gives O1).
        Ld: O3 bound on |ΔṀ|, N·m/s; λ₁ = 1.5√L_d, λ₂ = 1.1 L_d, λ₃ = n₁.
    """

    k1: float = 1.0
    k2: float = 0.3
    r: float = 0.6
    g: float = 0.01
    z: Any = 2.0
    beta: Any = 0.2
    alpha: Any = 2.0
    phi: float = 0.05
    n1: float = 20.0
    n2: float = 0.5
    n3: float = 0.5
    nm: float = 0.4
    Ld: float = 5.0

    def __post_init__(self) -> None:
        for n in ("k1", "k2", "g", "phi", "n1", "Ld"):
            object.__setattr__(self, n, check_gain(n, getattr(self, n)))
        object.__setattr__(self, "r", check_gain("r", self.r, upper=1.0))
        object.__setattr__(self, "nm", check_gain("nm", self.nm, upper=1.0))
        if self.g >= 1.0:
            raise ValueError(f"gain 'g': must be < 1 (|q̃| ≤ 1), got {self.g}")
        for n in ("n2", "n3"):
            object.__setattr__(self, n, check_gain(n, getattr(self, n), positive=False))
        object.__setattr__(self, "z", check_gain("z", self.z, vector=True))
        object.__setattr__(self, "beta", check_gain("beta", self.beta, positive=False, vector=True))
        object.__setattr__(self, "alpha", check_gain("alpha", self.alpha, positive=False, vector=True))

    def to_dict(self) -> dict[str, Any]:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in dataclasses.asdict(self).items()}

    def effective(self, c: float, lam: float = 1.0) -> dict[str, Any]:
        """Gains for inertia scale ``c`` and time scale ``lam`` (module docstring)."""
        r, nm = self.r, self.nm
        Ld = self.Ld * c * lam**3
        return {
            "k1": self.k1 * lam, "k2": self.k2 * lam, "r": r, "g": self.g,
            "z": self.z * lam, "beta": self.beta * c * lam**2,
            "alpha": self.alpha * c ** (1 - r) * lam ** (2 - r), "phi": self.phi * c * lam,
            "n1": self.n1 * lam, "n2": self.n2 * c ** (1 - nm) * lam ** (3 - nm),
            "n3": self.n3 * c * lam**3,
            "l1": 1.5 * np.sqrt(Ld), "l2": 1.1 * Ld, "l3": self.n1 * lam,
        }


# --------------------------------------------------------------------------------------
# Policy
# --------------------------------------------------------------------------------------


class FNTSMC(ClassicalController):
    """FNTSMC + NDO expert (docs/spec.md §B.4-B.7), batch-first.

    Args:
        nominal: the controller's model knowledge (graph, J*, dt, torque limit); may be
            given later through :meth:`reset` / :meth:`reset_batch`.
        law: ``"C"`` (centralised, paper eq. (20)), ``"D"`` (decentralised) or ``"J"``
            (neighbour-only Jacobi with one-step delay).
        observer: ``"O2"`` (default), ``"O1"`` (Chen), ``"O3"`` (super-twisting) or
            ``None`` (ΔM̂ ≡ 0, the RFC baselines).
        faithful: use Φ = sgn (the paper) instead of sat(·/φ).
        gains: a :class:`FNTSMCGains`; keyword gains (``k1=…``) override its fields.
        time_scale: λ of the similarity scaling (module docstring), > 0.
        reference_inertia: inertia (kg·m²) at which gains are given; None disables
            inertia scaling.
        policy_id: leaderboard name.
    """

    policy_id = "fntsmc"
    #: gains :meth:`set_gain_multipliers` can schedule (surface and reaching law; the
    #: observer gains are not schedulable so the NDO stays a valid estimator)
    SCHEDULABLE_GAINS = ("k1", "k2", "z", "beta", "alpha", "phi")

    def __init__(self, nominal: NominalModel | None = None, *, law: Law = "C",
                 observer: str | None = "O2", faithful: bool = False,
                 gains: FNTSMCGains | None = None, time_scale: float = 1.0,
                 reference_inertia: float | None = REFERENCE_INERTIA,
                 policy_id: str | None = None, **gain_overrides: Any) -> None:
        super().__init__(nominal)
        if law not in LAWS:
            raise ValueError(f"law: {law!r} not in {sorted(LAWS)}")
        if observer not in OBSERVERS:
            raise ValueError(f"observer: {observer!r} not in ['O1', 'O2', 'O3', None]")
        base = gains if gains is not None else FNTSMCGains()
        if not isinstance(base, FNTSMCGains):
            raise ValueError(f"gains: expected FNTSMCGains, got {type(base).__name__}")
        unknown = set(gain_overrides) - {f.name for f in dataclasses.fields(FNTSMCGains)}
        if unknown:
            raise ValueError(f"unknown gain(s) {sorted(unknown)}; valid are "
                             f"{[f.name for f in dataclasses.fields(FNTSMCGains)]}")
        self.gains = dataclasses.replace(base, **gain_overrides)
        self.time_scale = check_gain("time_scale", time_scale)
        if reference_inertia is not None:
            check_gain("reference_inertia", reference_inertia)
        self.reference_inertia = reference_inertia
        self.law = law
        self.observer = None if observer in (None, "none") else observer
        self.faithful = bool(faithful)
        if policy_id is not None:
            self.policy_id = policy_id
        self.observer_kind = OBSERVERS[self.observer]
        self._smode = _SWITCHING["sgn" if self.faithful else "sat"]
        self._lawk = LAWS[self.law]

    # ------------------------------------------------------------------ config
    def config(self) -> dict[str, Any]:
        return {
            "policy": self.policy_id, "law": self.law, "observer": self.observer,
            "switching": "sgn" if self.faithful else "sat", "time_scale": self.time_scale,
            "reference_inertia": self.reference_inertia, "gains": self.gains.to_dict(),
        }

    # ------------------------------------------------------------------ batch API
    def reset_batch(self, nominals, seeds=None) -> None:
        """As :meth:`ClassicalController.reset_batch`, after checking that the law can run
        on the information the links deliver (docs/controller.md §6)."""
        noms = list(nominals)
        for m in noms:
            comm = getattr(m, "communication", None)
            if comm is None or comm.is_default:
                continue
            if self.law in ("C", "J"):
                raise ValueError(
                    f"{self.policy_id}: law ({self.law}) is centralised: it needs every "
                    "neighbour's σ_j (and (C) all followers' through (L + B)⁻¹) at every "
                    "step, which links with delay, loss, messages or pinned access do not "
                    "deliver; use 'fntsmc-do' (distributed leader observer + law D)")
            if comm.leader_access == "pinned":
                raise ValueError(
                    f"{self.policy_id}: law (D) tracks the leader packet, which only pinned "
                    "followers receive under leader_access='pinned'; use 'fntsmc-do'")
        super().reset_batch(noms, seeds)

    def configure(self, nb: NominalBatch) -> NDArray[np.float64]:
        if self.law == "J":
            M = nb.A / nb.db[:, :, None]
            rho = max(float(np.max(np.abs(np.linalg.eigvals(m)))) for m in M)
            if rho >= 1.0:
                raise ValueError(f"law 'J': Jacobi iteration diverges, ρ((D+B)⁻¹A) = {rho:.3f} ≥ 1")
        eff = [self.gains.effective(float(c), self.time_scale) for c in nb.scale]
        self._kin0 = np.array([[e["k1"], e["k2"], e["r"], e["g"]] for e in eff])
        self._reach0 = np.array([[e["z"], e["beta"], e["alpha"]] for e in eff])
        self._phi0 = np.array([e["phi"] for e in eff])
        self._kin, self._reach, self._phi = self._kin0, self._reach0, self._phi0
        n2 = self.observer != "O1"
        og = np.array([[e["n1"], e["n2"] if n2 else 0.0, e["n3"] if n2 else 0.0,
                        self.gains.nm, e["l1"], e["l2"], e["l3"]] for e in eff])
        self._S = np.zeros((nb.B, nb.N, 3))
        self._Sig = np.zeros((nb.B, nb.N, 3))
        return og

    def set_gain_multipliers(self, multipliers: dict[str, Any] | None) -> None:
        """Scale the gains used from the next :meth:`act_batch` on (gain scheduling).

        Args:
            multipliers: ``{gain: factor}`` for gains in :attr:`SCHEDULABLE_GAINS`, each a
                scalar or one factor per env ``(B,)``; the effective gain is the base gain
                (:attr:`gains`, scaled for J* and the time scale) times the factor. ``None``
                or ``{}`` restores the base gains. The observer state and law-J memory are
                untouched (they do not depend on these gains).

        The effective surface and reaching-law gains are linear in each of these gains
        (similarity law of the module docstring), so scaling the base arrays is exact.
        """
        if self.batch is None:
            raise RuntimeError("set_gain_multipliers() before reset_batch()")
        mult = dict(multipliers or {})
        bad = sorted(set(mult) - set(self.SCHEDULABLE_GAINS))
        if bad:
            raise ValueError(f"set_gain_multipliers: gain(s) {bad} cannot be scheduled; "
                             f"schedulable are {list(self.SCHEDULABLE_GAINS)}")
        B = self.batch.B
        f = {}
        for k, v in mult.items():
            a = np.broadcast_to(np.asarray(v, dtype=np.float64), (B,))
            if not np.all(np.isfinite(a)) or np.any(a <= 0):
                raise ValueError(f"set_gain_multipliers: {k!r} factors must be finite and > 0")
            f[k] = a
        kin, reach, phi = self._kin0.copy(), self._reach0.copy(), self._phi0.copy()
        for k, col in (("k1", 0), ("k2", 1)):
            if k in f:
                kin[:, col] *= f[k]
        for k, row in (("z", 0), ("beta", 1), ("alpha", 2)):
            if k in f:
                reach[:, row, :] *= f[k][:, None]
        if "phi" in f:
            phi *= f["phi"]
        self._kin, self._reach, self._phi = kin, reach, phi

    def act_batch(self, obs: NDArray) -> NDArray[np.float64]:
        """Torques ``(B, N, 3)`` N·m (body frame, unclipped) for observations ``(B, N, 21)``."""
        nb, o = self.checked_obs(obs)
        st = self.state
        fntsmc_rows(o, nb.Js, nb.nptr, nb.nidx, nb.nw, nb.db, nb.Minv, nb.lim, nb.dt,
                     self._kin, self._reach, self._phi, st.gains, self._lawk, st.kind,
                     self._smode, st.init, st.p1, st.p2, st.v, st.U, self._S,
                     self._Sig, st.DMH)
        return st.U.copy()

    def internals_batch(self) -> dict[str, NDArray[np.float64]]:
        """Last step's S, Σ = J*s* (N·m·s) and ΔM̂ (N·m), each ``(B, N, 3)``."""
        return {"s": self._S.copy(), "sigma": self._Sig.copy(), "dM_hat": self.state.DMH.copy()}
