"""Speed of the FNTSMC expert: ``python -m uav_attitude_env.baselines.expert_speed``.

Prints the wall time of one control step of :meth:`FNTSMC.act` (the PettingZoo dict API,
B = 1) for several N, and of :meth:`FNTSMC.act_batch` per environment for a batch.
Target: ≤ 100 µs per step for N = 4, linear growth in N. The kernel is
O(N + E) per step for laws D and J (E = edges) plus O(N²) for law C's dense (L+B)⁻¹; on
the ring (E = N) everything but that product is linear, on dense random graphs E ∝ N².
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from uav_attitude_env.baselines.fntsmc import FNTSMC

from uav_attitude_env.env import CoopAttitudeParallelEnv


def _obs(n: int, seed: int = 0, graph: str = "ring"):
    """Observations and nominal model: ``paper2022`` ring (E = N edges, the paper's graph for
    N = 4) or the ``randomized`` family (edge probability 0.3, so E grows like 0.3 N²)."""
    scen = "paper2022" if graph == "ring" else "randomized"
    env = CoopAttitudeParallelEnv(scen, num_followers=n)
    obs, _ = env.reset(seed=seed)
    return obs, env.nominal_model


def time_act(n: int, law: str = "C", reps: int = 5000, graph: str = "ring") -> float:
    """Median-of-5 mean time (µs) of one ``act`` call for N = ``n`` followers."""
    obs, nom = _obs(n, graph=graph)
    pol = FNTSMC(law=law)
    pol.reset(0, nom)
    pol.act(obs)  # compile / warm up
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(reps):
            pol.act(obs)
        runs.append((time.perf_counter() - t0) / reps * 1e6)
    return float(np.median(runs))


def time_act_batch(n: int, B: int, law: str = "C", reps: int = 50) -> float:
    """Time (µs) per environment of one ``act_batch`` call on B environments."""
    obs, nom = _obs(n)
    O = np.repeat(np.stack([obs[a] for a in sorted(obs)])[None], B, axis=0)
    pol = FNTSMC(law=law)
    pol.reset_batch(nom, B)
    pol.act_batch(O)
    t0 = time.perf_counter()
    for _ in range(reps):
        pol.act_batch(O)
    return (time.perf_counter() - t0) / reps / B * 1e6


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="4,8,16,32,64,128")
    p.add_argument("--batch", type=int, default=4096)
    args = p.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    for graph in ("ring", "random"):
        print(f"FNTSMC.act (dict API, B = 1), µs per control step, {graph} graph")
        print(f"{'N':>5} {'law C':>9} {'law D':>9} {'law J':>9} {'D per agent':>12}")
        for n in sizes:
            tc, td, tj = (time_act(n, law, graph=graph) for law in ("C", "D", "J"))
            print(f"{n:>5} {tc:9.1f} {td:9.1f} {tj:9.1f} {td / n:12.2f}")
        print()
    print(f"FNTSMC.act_batch (ring), B = {args.batch}, µs per environment step")
    for n in sizes[:3]:
        print(f"{n:>5} {time_act_batch(n, args.batch):9.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
