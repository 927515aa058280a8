"""One SHA-256 of every output of the batched env over many configurations.

::

    python tools/output_hash.py            # prints a line per run, then the total
    git stash; python tools/output_hash.py > before.txt; git stash pop
    python tools/output_hash.py > after.txt; diff before.txt after.txt

For changes that must leave the simulation bit for bit as it was (a faster kernel, a new
buffer layout): run it before and after and compare. Each run steps one configuration
400 times with seeded random actions in [-1.2, 1.2] (so torques and messages saturate),
episodes of 150 steps (auto-resets) and a masked step every 97 steps, and hashes the
observations, rewards, end flags, final observations, applied torques, reward terms and
link ages of every step. The configurations cover perfect links, every named scenario with
a communication stage, scalar and per-link delays, independent and Gilbert–Elliott loss,
total loss, pinned access, switching, motor lag, sensor delay and sensor noise, on the
paper's graph and on randomized graphs, at B = 1, 3 and 70 and on 1 and 2 threads.

The hash is a comparison between two versions of the code, not a reference value: no
test checks it against a stored number.
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

from uav_attitude_env.batched import BatchedCoopAttitude
from uav_attitude_env.scenario import SensorNoise

N = 4


def configurations() -> list[tuple[str, dict]]:
    """``[(scenario, overrides)]``: 20 configurations (see the module docstring)."""
    D = np.zeros((N, N + 1))
    D[:, 0] = 0.03
    D[:, 1:] = 0.01 * (1 + np.arange(N * N).reshape(N, N) % 4)  # 1–4 steps per link
    P = np.full((N, N + 1), 0.15)
    P[0, 0] = 0.0
    P[2, :] = 0.5
    out: list[tuple[str, dict]] = [
        (s, {}) for s in ("paper2022", "comm-delay", "comm-loss", "pinned", "switching",
                          "motor-lag", "sensor-delay", "realistic", "realistic-quadrotor")]
    for comm in ({"delay": 0.05, "loss": 0.1, "message_dim": 4},
                 {"delay": D.tolist(), "loss": P.tolist(), "message_dim": 2},
                 {"delay": D.tolist(), "loss": 0.3, "loss_model": "gilbert-elliott",
                  "leader_access": "pinned"},
                 {"loss": 1.0},
                 {"delay": 0.2, "message_dim": 1, "leader_access": "pinned"}):
        out.append(("paper2022", {"communication": comm}))
        out.append(("randomized", {"communication": comm}))
    out.append(("paper2022", {"communication": {"delay": 0.02, "loss": 0.2},
                              "sensor_noise": SensorNoise(attitude_std=0.01, rate_std=0.01)}))
    return out


def run_hash(scenario: str, overrides: dict, B: int, threads: int, steps: int = 400) -> str:
    """Hex SHA-256 of every output of one configuration (see the module docstring)."""
    env = BatchedCoopAttitude(scenario, B, threads=threads, max_cycles=150, **overrides)
    rng = np.random.default_rng(7)
    obs, _ = env.reset(seed=11)
    h = hashlib.sha256(obs.tobytes())
    for t in range(steps):
        a = rng.uniform(-1.2, 1.2, (B, N) + env.single_action_space.shape).astype(np.float32)
        mask = None
        if t % 97 == 50 and B > 1:
            mask = np.ones(B, bool)
            mask[0] = False
        r = env.step(a, mask=mask)
        for x in (r.obs, r.reward, r.terminated, r.truncated, r.final_obs, r.torque, r.terms,
                  r.link_age):
            if x is not None:
                h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=400, help="steps per run (default 400)")
    args = p.parse_args()
    total = hashlib.sha256()
    runs = 0
    for scenario, overrides in configurations():
        for B in (1, 3, 70):
            for threads in (1, 2):
                d = run_hash(scenario, overrides, B, threads, args.steps)
                print(f"{scenario} {sorted(overrides)} B={B} threads={threads} {d[:16]}",
                      flush=True)
                total.update(bytes.fromhex(d))
                runs += 1
    print(f"TOTAL {runs} runs {total.hexdigest()}")


if __name__ == "__main__":
    main()
