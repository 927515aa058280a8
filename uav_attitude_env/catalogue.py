"""The named-scenario catalogue: one builder per name, in the table :data:`SCENARIOS`.

The schema (what a scenario is, and its validation) is :mod:`uav_attitude_env.scenario`;
this module only fills it in. Builders take ``num_followers`` and any
:class:`~uav_attitude_env.scenario.Scenario` field as keyword overrides; use
:func:`uav_attitude_env.scenario.make_scenario` to build one by name.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from uav_attitude_env import graph as _graph
from uav_attitude_env.communication import Actuator, Communication
from uav_attitude_env.disturbances import no_disturbance, paper_disturbance
from uav_attitude_env.scenario import (
    InitialStateSpec,
    LeaderReference,
    Randomization,
    Scenario,
    SensorNoise,
    register_scenario,
)

__all__ = ["SCENARIOS", "PUBLISHED", "PAPER_INERTIA", "CRAZYFLIE_INERTIA", "CRAZYFLIE_TORQUE_LIMIT",
           "LADDER_HORIZON", "COMM_MESSAGE_DIM"]

#: The paper's eq. (28) inertias (kg·m²), *as printed* (J2–J4 are not symmetric).
PAPER_INERTIA = np.array(
    [
        [[20, 2, 0.5], [2, 22, 0.9], [0.5, 0.9, 30]],
        [[22, 1, 0.9], [1, 25, 0.3], [1.5, 0.7, 25]],
        [[23, 0.5, 1], [1, 21, 1.5], [1, 1.5, 22]],
        [[25, 0.5, 1.5], [0.9, 28, 0.5], [0.5, 0.7, 25]],
    ],
    dtype=np.float64,
)


def paper2022(num_followers: int = 4, **fields) -> Scenario:
    """Section 4 of the paper as docs/spec.md corrects it.

    J symmetrised (erratum E7), J* = 20 I, L of eq. (27) transposed with B = diag(1,0,0,0)
    (erratum E6, A1), the paper's disturbances d_1..d_4, Q_d = identity, ω_d = 0, 30 s,
    ICs of docs/spec.md §B.9. For N ≠ 4 the inertias and disturbances repeat cyclically on the
    directed ring with follower 0 pinned (identical to the paper's graph for N = 4).
    """
    idx = np.arange(num_followers) % 4
    J = 0.5 * (PAPER_INERTIA + np.swapaxes(PAPER_INERTIA, 1, 2))[idx]
    A, b = _graph.paper_ring() if num_followers == 4 else _graph.ring(num_followers)
    base = dict(
        name="paper2022",
        num_followers=num_followers,
        inertia=J,
        nominal_inertia=np.broadcast_to(20.0 * np.eye(3), (num_followers, 3, 3)),
        adjacency=A,
        pinning=b,
        disturbance=paper_disturbance(num_followers),
        leader=LeaderReference.constant(),
        initial_state=InitialStateSpec(60.0, 0.1),
        control_dt=0.01,
        physics_substeps=1,
        horizon=30.0,
        torque_limit=np.full(3, 100.0),
        max_rate=10.0,
    )
    base.update(fields)
    return Scenario(**base)


def paper2022_tv(num_followers: int = 4, **fields) -> Scenario:
    """``paper2022`` with the time-varying leader ``ω_d = 0.1·[sin .2t, cos .2t, sin .1t]``."""
    fields.setdefault("name", "paper2022-tv")
    fields.setdefault("leader", LeaderReference.paper_time_varying())
    return paper2022(num_followers, **fields)


def randomized(num_followers: int = 4, **fields) -> Scenario:
    """Domain-randomised family for RL: graph, inertia (±20 %), disturbance, ICs per seed.

    Nominal J* = 20 I; the concrete values of ``inertia``/``adjacency``/``pinning``/
    ``disturbance`` here are placeholders replaced by :meth:`Scenario.sample` at reset.
    """
    A, b = _graph.chain(num_followers)
    base = dict(
        name="randomized",
        num_followers=num_followers,
        inertia=np.broadcast_to(20.0 * np.eye(3), (num_followers, 3, 3)),
        nominal_inertia=np.broadcast_to(20.0 * np.eye(3), (num_followers, 3, 3)),
        adjacency=A,
        pinning=b,
        disturbance=paper_disturbance(num_followers),
        initial_state=InitialStateSpec(90.0, 0.2),
        randomization=Randomization(),
    )
    base.update(fields)
    return Scenario(**base)


#: Crazyflie 2.0 inertia tensor, kg·m², from J. Förster, "System Identification of the
#: Crazyflie 2.0 Nano Quadrocopter", BSc thesis, ETH Zürich, 2015 (Table 4.4).
CRAZYFLIE_INERTIA = 1e-6 * np.array(
    [[16.571710, 0.830806, 0.718277], [0.830806, 16.655602, 1.800197], [0.718277, 1.800197, 29.261652]]
)

#: Per-axis torque limits, N·m, from the Crazyflie 2.x parameters in gym-pybullet-drones
#: (``cf2x.urdf``: arm 0.0397 m, kf = 3.16e-10 N/rpm², km = 7.94e-12 N·m/rpm², max rpm ≈
#: 21 702): roll/pitch 2·l·kf·rpm²/√2 ≈ 8.4e-3, yaw 2·km·rpm² ≈ 7.5e-3.
CRAZYFLIE_TORQUE_LIMIT = np.array([8.4e-3, 8.4e-3, 7.5e-3])


def quadrotor(num_followers: int = 4, **fields) -> Scenario:
    """Crazyflie-class quadrotors (J ≈ 1.7e-5 kg·m²) at 500 Hz control, 1 kHz physics.

    Nominal J* is the diagonal of the identified tensor (products of inertia unknown to
    the controller). Disturbances are the paper's sinusoids scaled to 1e-4 (≈ 1 % of the
    torque limit). Divergence at 35 rad/s (the gyro range, 2000 °/s).
    """
    A, b = _graph.paper_ring() if num_followers == 4 else _graph.ring(num_followers)
    J = np.broadcast_to(CRAZYFLIE_INERTIA, (num_followers, 3, 3))
    base = dict(
        name="quadrotor",
        num_followers=num_followers,
        inertia=J,
        nominal_inertia=np.broadcast_to(np.diag(np.diag(CRAZYFLIE_INERTIA)), (num_followers, 3, 3)),
        adjacency=A,
        pinning=b,
        disturbance=paper_disturbance(num_followers, scale=1e-4),
        initial_state=InitialStateSpec(60.0, 0.5),
        control_dt=0.002,
        physics_substeps=2,
        horizon=5.0,
        torque_limit=CRAZYFLIE_TORQUE_LIMIT,
        max_rate=35.0,
    )
    base.update(fields)
    return Scenario(**base)


#: Episode length of the ladder rungs, s. The expert needs up to 5.1 s to bring every
#: follower within 1° on the paper's initial states; with the suite's 5 s success window a
#: 10 s rung would fail it on 15 % of seeds, 12 s does not.
LADDER_HORIZON = 12.0


def ladder_1(num_followers: int = 1, **fields) -> Scenario:
    """Rung 1: one follower (the paper's J₁, J* = 20 I), no disturbance, small initial
    errors (ZYX angles ±30°, rates ±0.05 rad/s), 12 s. Learn to stabilise one body."""
    fields.setdefault("name", "ladder-1")
    fields.setdefault("disturbance", no_disturbance(num_followers))
    fields.setdefault("initial_state", InitialStateSpec(30.0, 0.05))
    fields.setdefault("horizon", LADDER_HORIZON)
    return paper2022(num_followers, **fields)


def ladder_2(num_followers: int = 4, **fields) -> Scenario:
    """Rung 2: adds the team: four followers on the paper's graph with the paper's
    initial states (±60°, ±0.1 rad/s) and the disagreement term, still no disturbance, 12 s."""
    fields.setdefault("name", "ladder-2")
    fields.setdefault("disturbance", no_disturbance(num_followers))
    fields.setdefault("horizon", LADDER_HORIZON)
    return paper2022(num_followers, **fields)


def ladder_3(num_followers: int = 4, **fields) -> Scenario:
    """Rung 3: adds the paper's disturbance torques (up to 0.8 N·m, unobserved), which a
    memoryless policy can only reject by stiffness near the target, 12 s. The next rung is
    ``paper2022`` itself (20 s in the suite: precision held for longer)."""
    fields.setdefault("name", "ladder-3")
    fields.setdefault("horizon", LADDER_HORIZON)
    return paper2022(num_followers, **fields)


# --------------------------------------------------------------------------------------
# Limited information (docs/communication.md). Each adds one effect to a paper scenario;
# ``message_dim = 10`` is what the distributed expert ``fntsmc-do`` sends (its leader
# estimate), learned policies may use the messages freely.
# --------------------------------------------------------------------------------------

#: message size of the communication scenarios (the expert's leader estimate)
COMM_MESSAGE_DIM = 10


def _comm(fields: dict, **comm: Any) -> dict:
    c = {"message_dim": COMM_MESSAGE_DIM, **comm}
    fields.setdefault("communication", Communication(**c))
    return fields


def comm_delay(num_followers: int = 4, **fields) -> Scenario:
    """``paper2022-tv`` with a 50 ms delay on every link (leader broadcast): the
    time-varying leader is only known 5 steps late."""
    fields.setdefault("name", "comm-delay")
    return paper2022_tv(num_followers, **_comm(fields, delay=0.05))


def comm_loss(num_followers: int = 4, **fields) -> Scenario:
    """``paper2022-tv`` with 20 % bursty packet loss on every link (Gilbert–Elliott, mean
    burst 4 steps); receivers hold the last packet."""
    fields.setdefault("name", "comm-loss")
    return paper2022_tv(num_followers, **_comm(fields, loss=0.2,
                                               loss_model="gilbert-elliott"))


def pinned(num_followers: int = 4, **fields) -> Scenario:
    """``paper2022-tv`` where only the pinned follower (b = diag(1, 0, 0, 0)) hears the
    leader: the others learn it only through their neighbours. The leader moves
    (``ω_d ≠ 0``), so a follower cannot succeed by regulating to a constant attitude."""
    fields.setdefault("name", "pinned")
    return paper2022_tv(num_followers, **_comm(fields, leader_access="pinned"))


def switching(num_followers: int = 4, **fields) -> Scenario:
    """``pinned`` on a switching topology: the links alternate between a chain
    0 → 1 → … and a star from follower 0 every 5 s (a periodic schedule, period 10 s;
    each graph has a spanning tree from the leader)."""
    fields.setdefault("name", "switching")
    n = num_followers
    chain_A, chain_b = _graph.chain(n)
    star_A, star_b = _graph.star(n)
    return paper2022_tv(n, **_comm(fields, leader_access="pinned",
                                   schedule=((0.0, chain_A, chain_b), (5.0, star_A, star_b)),
                                   schedule_period=10.0))


def motor_lag(num_followers: int = 4, **fields) -> Scenario:
    """``paper2022`` with first-order actuators, τ = 0.05 s (integrated with the body)."""
    fields.setdefault("name", "motor-lag")
    fields.setdefault("actuator", Actuator(0.05))
    return paper2022(num_followers, **_comm(fields))


def sensor_delay(num_followers: int = 4, **fields) -> Scenario:
    """``paper2022`` where each follower's own measured state is 20 ms old."""
    fields.setdefault("name", "sensor-delay")
    fields.setdefault("sensor_delay", 0.02)
    return paper2022(num_followers, **_comm(fields))


def realistic(num_followers: int = 4, **fields) -> Scenario:
    """All effects at once on ``paper2022-tv``: pinned leader, 30 ms links with 10 %
    bursty loss, τ = 0.05 s actuators, 10 ms sensor latency and sensor noise."""
    fields.setdefault("name", "realistic")
    fields.setdefault("actuator", Actuator(0.05))
    fields.setdefault("sensor_delay", 0.01)
    fields.setdefault("sensor_noise", SensorNoise(attitude_std=0.002, rate_std=0.002))
    return paper2022_tv(num_followers, **_comm(fields, leader_access="pinned", delay=0.03,
                                               loss=0.1, loss_model="gilbert-elliott"))


def realistic_quadrotor(num_followers: int = 4, **fields) -> Scenario:
    """``quadrotor`` with the realistic effects at Crazyflie scale: τ = 0.06 s motors
    (identified Crazyflie-class values are 0.05–0.07 s), 10 ms links with 10 % bursty loss,
    4 ms sensor latency, pinned leader; 10 s (the expert's λ = 2 tuning needs ~2.5 s to
    settle, see docs/communication.md). The leader moves as in ``paper2022-tv``
    (``ω_d = 0.1·[sin .2t, cos .2t, sin .1t]`` rad/s, about 1 rad in 10 s), so, as on
    ``pinned``, a follower cannot succeed by regulating to a constant attitude."""
    fields.setdefault("name", "realistic-quadrotor")
    fields.setdefault("leader", LeaderReference.paper_time_varying())
    fields.setdefault("horizon", 10.0)
    fields.setdefault("actuator", Actuator(0.06))
    fields.setdefault("sensor_delay", 0.004)
    return quadrotor(num_followers, **_comm(fields, leader_access="pinned", delay=0.01,
                                            loss=0.1, loss_model="gilbert-elliott"))


def graph_family(num_followers: int = 4, family: str = "tree", graph_seed: int = 0,
                 **fields) -> Scenario:
    """``paper2022`` dynamics on a graph of a family (:func:`graph.family_graph`):
    ``family`` and ``graph_seed`` pick it. Held-out families are refused inside training
    code (:func:`uav_attitude_env.suites.check_graph_allowed`)."""
    from uav_attitude_env.suites import check_graph_allowed

    check_graph_allowed(family, "scenario 'graph'")
    A, b = _graph.family_graph(family, num_followers, graph_seed)
    fields.setdefault("name", f"graph-{family}")
    fields.setdefault("adjacency", A)
    fields.setdefault("pinning", b)
    return paper2022(num_followers, **fields)


#: The named-scenario table. Builders take ``num_followers`` and any Scenario field.
SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper2022": paper2022,
    "paper2022-tv": paper2022_tv,
    "randomized": randomized,
    "quadrotor": quadrotor,
    "ladder-1": ladder_1,
    "ladder-2": ladder_2,
    "ladder-3": ladder_3,
    "comm-delay": comm_delay,
    "comm-loss": comm_loss,
    "pinned": pinned,
    "switching": switching,
    "motor-lag": motor_lag,
    "sensor-delay": sensor_delay,
    "realistic": realistic,
    "realistic-quadrotor": realistic_quadrotor,
    "graph": graph_family,
}

#: The scenarios published as Gymnasium ids ``uav_attitude_env/<name>-v0`` and as
#: BenchMARL tasks (``uav_attitude_env.GYM_IDS``, ``agents.benchmarl.CoopAttitudeTask``).
PUBLISHED: dict[str, str] = {
    "paper2022": "CoopAttitude",
    "paper2022-tv": "CoopAttitudeTV",
    "randomized": "CoopAttitudeRandomized",
    "quadrotor": "CoopAttitudeQuadrotor",
}

for _name, _builder in SCENARIOS.items():
    register_scenario(_name, _builder)
