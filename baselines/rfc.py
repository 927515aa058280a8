"""RFC comparison controllers (docs/spec.md §B.8, erratum E32): the FNTSMC without the NDO.

The paper compares against an "RFC" from its reference [36], which is not in the
reference list. docs/spec.md §B.8 substitutes the same FTSM surface and reaching law with ΔM̂ ≡ 0:

* **RFC-A**: law (C), paper gains (β = 0.2 N·m).
* **RFC-B**: law (C), β = 3 N·m ≥ ‖L+B‖∞·ρ with ρ ≈ 0.9 N·m (robust switching gain).
* **RFC-C**: law (D), β = 1 N·m.

Φ = sgn by default (a classical SMC without an observer); ``faithful=False`` gives sat.
"""

from __future__ import annotations

from typing import Any

from uav_attitude_env.baselines.fntsmc import FNTSMC

from uav_attitude_env.scenario import NominalModel

__all__ = ["rfc_a", "rfc_b", "rfc_c", "RFC_VARIANTS"]

#: variant -> (law, β in N·m)
RFC_VARIANTS: dict[str, tuple[str, float]] = {"A": ("C", 0.2), "B": ("C", 3.0), "C": ("D", 1.0)}


def _rfc(variant: str, nominal: NominalModel | None, **overrides: Any) -> FNTSMC:
    law, beta = RFC_VARIANTS[variant]
    kw: dict[str, Any] = {"law": law, "observer": None, "faithful": True, "beta": beta,
                          "policy_id": f"rfc-{variant.lower()}"}
    kw.update(overrides)
    if kw.get("observer") is not None:
        raise ValueError("RFC baselines have no observer (observer must be None)")
    return FNTSMC(nominal, **kw)


def rfc_a(nominal: NominalModel | None = None, **overrides: Any) -> FNTSMC:
    """RFC-A: law (C), ΔM̂ ≡ 0, paper gains."""
    return _rfc("A", nominal, **overrides)


def rfc_b(nominal: NominalModel | None = None, **overrides: Any) -> FNTSMC:
    """RFC-B: law (C), ΔM̂ ≡ 0, β = 3 N·m."""
    return _rfc("B", nominal, **overrides)


def rfc_c(nominal: NominalModel | None = None, **overrides: Any) -> FNTSMC:
    """RFC-C: law (D), ΔM̂ ≡ 0, β = 1 N·m."""
    return _rfc("C", nominal, **overrides)
