"""Classical controllers: the FNTSMC+NDO expert and the comparison baselines.

Every entry of :data:`BASELINES` is a factory ``f(nominal=None, **overrides) -> Policy``.
The table is declared as the package's ``uav_attitude_env.policies`` entry point, so
``uav_attitude_env.registry.make_policy(name)`` (and ``uav-attitude evaluate NAME``) finds it. All policies output physical torque (N·m) and implement the
:class:`uav_attitude_env.policy.Policy` interface; the classical ones also have a
batch-first ``reset_batch``/``act_batch`` pair.

========================  =============================================================
name                      controller
========================  =============================================================
``fntsmc``                FNTSMC+NDO, law (C), sat(·/0.05), observer O2 (recommended)
``fntsmc-faithful``       law (C), sgn, O2 (the paper as corrected, docs/spec.md)
``fntsmc-d``              law (D) decentralised, sat, O2
``fntsmc-j``              law (J) neighbour-only Jacobi, sat, O2
``fntsmc-o1``/``-o3``     law (C), sat, Chen NDO O1 / super-twisting O3
``fntsmc-quadrotor``      ``fntsmc`` with time scale λ = 4 (Crazyflie-scale scenario)
``fntsmc-do``             distributed leader observer + law (D), sat, O2: the expert under
                          limited information (delays, loss, pinned access; messages)
``fntsmc-do-quadrotor``   ``fntsmc-do`` at quadrotor scale with 60 ms motors: λ = 2 and
                          φ = 0.2 (the λ = 4 tuning oscillates with that lag)
``rfc-a/-b/-c``           FNTSMC without NDO (docs/spec.md §B.8), sgn
``rfc-a-do`` …            the same RFC gains (no NDO, sgn) with ``fntsmc-do``'s distributed
                          leader observer and law (D): the RFCs under limited information
``pd``, ``pd-ndo``        quaternion PD floor, without / with the O2 observer
``zero``, ``random``      floors (zero torque, seeded uniform torque)
========================  =============================================================
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

from uav_attitude_env.baselines.distributed import DistributedObserverFNTSMC
from uav_attitude_env.baselines.fntsmc import FNTSMC, FNTSMCGains
from uav_attitude_env.baselines.pd import QuaternionPD
from uav_attitude_env.baselines.rfc import RFC_VARIANTS, rfc_a, rfc_b, rfc_c

from uav_attitude_env.policy import Policy, RandomPolicy, ZeroPolicy
from uav_attitude_env.scenario import NominalModel

__all__ = ["BASELINES", "FNTSMC", "FNTSMCGains", "DistributedObserverFNTSMC",
           "QuaternionPD", "ZeroPolicy", "RandomPolicy"]


def _fntsmc(name: str, nominal: NominalModel | None = None, **kw: Any) -> FNTSMC:
    kw.setdefault("policy_id", name)
    return FNTSMC(nominal, **kw)


def _pd(name: str, nominal: NominalModel | None = None, **kw: Any) -> QuaternionPD:
    kw.setdefault("policy_id", name)
    return QuaternionPD(nominal, **kw)


def _floor(cls: type[Policy], nominal: NominalModel | None = None, **kw: Any) -> Policy:
    if kw:
        raise ValueError(f"{cls.__name__} takes no options, got {sorted(kw)}")
    return cls(nominal)


def _rfc_do(variant: str, nominal: NominalModel | None = None,
            **kw: Any) -> DistributedObserverFNTSMC:
    """RFC gains (no NDO, sgn) behind ``fntsmc-do``'s distributed leader observer, law (D)."""
    return DistributedObserverFNTSMC(nominal, **{
        "policy_id": f"rfc-{variant.lower()}-do", "observer": None, "faithful": True,
        "beta": RFC_VARIANTS[variant][1], **kw})


def _with(factory: Callable[..., Policy], name: str, **defaults: Any) -> Callable[..., Policy]:
    def make(nominal: NominalModel | None = None, **kw: Any) -> Policy:
        return factory(name, nominal, **{**defaults, **kw})

    make.__doc__ = f"{name}: {defaults}"
    return make


#: name -> factory(nominal=None, **overrides)
BASELINES: dict[str, Callable[..., Policy]] = {
    "fntsmc": _with(_fntsmc, "fntsmc", law="C", observer="O2", faithful=False),
    "fntsmc-faithful": _with(_fntsmc, "fntsmc-faithful", law="C", observer="O2", faithful=True),
    "fntsmc-d": _with(_fntsmc, "fntsmc-d", law="D", observer="O2", faithful=False),
    "fntsmc-j": _with(_fntsmc, "fntsmc-j", law="J", observer="O2", faithful=False),
    "fntsmc-o1": _with(_fntsmc, "fntsmc-o1", law="C", observer="O1", faithful=False),
    "fntsmc-o3": _with(_fntsmc, "fntsmc-o3", law="C", observer="O3", faithful=False),
    "fntsmc-quadrotor": _with(_fntsmc, "fntsmc-quadrotor", law="C", observer="O2",
                              faithful=False, time_scale=4.0),
    "fntsmc-do": lambda nominal=None, **kw: DistributedObserverFNTSMC(
        nominal, **{"policy_id": "fntsmc-do", **kw}),
    "fntsmc-do-quadrotor": lambda nominal=None, **kw: DistributedObserverFNTSMC(
        nominal, **{"policy_id": "fntsmc-do-quadrotor", "time_scale": 2.0, "phi": 0.2, **kw}),
    **{f"rfc-{v.lower()}-do": partial(_rfc_do, v) for v in RFC_VARIANTS},
    "rfc-a": rfc_a,
    "rfc-b": rfc_b,
    "rfc-c": rfc_c,
    "pd": _with(_pd, "pd", observer=None),
    "pd-ndo": _with(_pd, "pd-ndo", observer="O2"),
    "zero": partial(_floor, ZeroPolicy),
    "random": partial(_floor, RandomPolicy),
}
