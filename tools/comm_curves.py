"""Measured curves of the expert under limited information (docs/communication.md).

Sweeps link delay, packet loss, motor time constant and sensor delay on ``paper2022-tv``
(time-varying leader) for the distributed expert ``fntsmc-do`` under broadcast and pinned
leader access, and writes ``docs/communication/curves.json``, ``curves.md`` and
``curves.png``. Run: ``python tools/comm_curves.py [--seeds 8]`` (a few minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from uav_attitude_env.metrics import episode_metrics
from uav_attitude_env.registry import make_policy
from uav_attitude_env.rollout import rollout_batched
from uav_attitude_env.scenario import make_scenario

OUT = Path(__file__).resolve().parents[1] / "docs" / "communication"
SCENARIO = "paper2022-tv"
SWEEPS = {
    "delay": ("link delay [s]", [0.0, 0.02, 0.05, 0.1, 0.15, 0.2]),
    "loss": ("packet loss", [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]),
    "time_constant": ("motor time constant [s]", [0.0, 0.02, 0.05, 0.1, 0.2, 0.3]),
    "sensor_delay": ("sensor delay [s]", [0.0, 0.01, 0.02, 0.05, 0.1, 0.2]),
}


def overrides(kind: str, x: float, access: str) -> dict:
    comm = {"leader_access": access, "message_dim": 10}
    kw: dict = {}
    if kind == "delay":
        comm["delay"] = x
    elif kind == "loss":
        comm["loss"] = x
    elif kind == "time_constant":
        kw["actuator"] = {"time_constant": x}
    else:
        kw["sensor_delay"] = x
    return {"communication": comm, **kw}


def consensus_margin(scen) -> float:
    """Directed first-order consensus with pinning and one uniform delay τ: stable iff
    τ|μ| < π/2 − |arg μ| for every eigenvalue μ of L + B (docs/communication.md §5)."""
    M = scen.laplacian + np.diag(scen.pinning)
    mu = np.linalg.eigvals(M)
    return float(np.min((np.pi / 2 - np.abs(np.angle(mu))) / np.abs(mu)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args()
    seeds = list(range(1000, 1000 + args.seeds))
    rows = []
    jobs = [(k, x, a) for k, (_, xs) in SWEEPS.items() for x in xs
            for a in ("broadcast", "pinned")]
    for kind, x, access in tqdm(jobs, desc="comm curves"):
        trajs = rollout_batched(SCENARIO, make_policy("fntsmc-do"), seeds,
                                **overrides(kind, x, access))
        ms = [episode_metrics(t) for t in trajs]
        rows.append({"sweep": kind, "value": x, "access": access,
                     "success": float(np.mean([m["success"] for m in ms])),
                     "itae": float(np.mean([m["itae"] for m in ms])),
                     "ss_error_deg": float(np.mean([m["steady_state_error_deg"] for m in ms]))})
    scen = make_scenario(SCENARIO)
    out = {"scenario": SCENARIO, "policy": "fntsmc-do", "seeds": seeds, "rows": rows,
           "consensus_delay_margin_s": consensus_margin(scen)}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "curves.json").write_text(json.dumps(out, indent=1) + "\n")
    lines = ["# Measured curves of the expert under limited information", "",
             f"`python tools/comm_curves.py`: `fntsmc-do` on `{SCENARIO}`, {len(seeds)} seeds "
             f"(seeds {seeds[0]}–{seeds[-1]}); see docs/communication.md §5.", "",
             "| sweep | value | access | success | ITAE [deg·s²] | ss error [deg] |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['sweep']} | {r['value']:g} | {r['access']} | {r['success']:.2f} "
                     f"| {r['itae']:.4g} | {r['ss_error_deg']:.3g} |")
    (OUT / "curves.md").write_text("\n".join(lines) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axs = plt.subplots(2, 4, figsize=(15, 6.5), sharex="col")
    for c, (kind, (label, xs)) in enumerate(SWEEPS.items()):
        for access, style in (("broadcast", "o-"), ("pinned", "s--")):
            rs = [r for r in rows if r["sweep"] == kind and r["access"] == access]
            axs[0, c].plot(xs, [r["success"] for r in rs], style, label=access)
            axs[1, c].semilogy(xs, [r["itae"] for r in rs], style, label=access)
        axs[0, c].set_title(label)
        axs[1, c].set_xlabel(label)
        axs[0, c].set_ylim(-0.05, 1.05)
    axs[0, 0].set_ylabel("success (within 1° over the last 5 s)")
    axs[1, 0].set_ylabel("ITAE [deg·s²]")
    axs[0, 0].legend()
    fig.suptitle(f"fntsmc-do on {SCENARIO}, {len(seeds)} seeds")
    fig.tight_layout()
    fig.savefig(OUT / "curves.png", dpi=110)
    print((OUT / "curves.md").read_text())
    print("consensus delay margin [s]:", out["consensus_delay_margin_s"])


if __name__ == "__main__":
    main()
