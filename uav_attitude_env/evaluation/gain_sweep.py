"""The expert's gain sweep: the family of tunings that the Pareto view draws as a front.

The FNTSMC+NDO expert (``baselines/fntsmc.py``) is specified at the paper's scale and
mapped to other scales by its similarity law: a **time scale** λ multiplies the surface,
reaching-law and observer gains so that the closed loop runs λ times faster
(``k₁, k₂, Z, n₁ ∝ λ``, ``β ∝ λ²``, ``α ∝ λ^{2−r}``, …). Sweeping λ is therefore the
expert's one-parameter family of tunings from gentle (λ < 1: slower, less torque) to
aggressive (λ > 1: faster, more torque), with every gain kept consistent with the others.

:func:`expert_gain_sweep` evaluates each entry's reference expert (``SuiteEntry.expert``)
at ``λ = λ₀·m`` for the multipliers :data:`GAIN_MULTIPLIERS` (λ₀ = 1 for ``fntsmc``, 4
for ``fntsmc-quadrotor``) on the suite's core entries and writes one result file per
(expert, multiplier), policy id ``<expert>-gain-x<m>``. The files are ordinary result
files (verified like any other); the committed ones are cached in
``results/<suite>/gain-sweep/``.
"""

from __future__ import annotations

from pathlib import Path

from uav_attitude_env.suites import Suite, get_suite

__all__ = ["GAIN_MULTIPLIERS", "expert_gain_sweep", "sweep_policy_id", "SWEEP_TAG"]

#: multipliers m of the expert's time scale (m = 1 is the expert itself)
GAIN_MULTIPLIERS = (0.5, 0.7, 1.0, 1.4, 2.0)

#: what marks a sweep result's policy id (``<expert>-gain-x<m>``)
SWEEP_TAG = "-gain-x"


def sweep_policy_id(expert: str, m: float) -> str:
    """``<expert>-gain-x<m>``, e.g. ``fntsmc-gain-x0.5``."""
    return f"{expert}{SWEEP_TAG}{m:g}"


def expert_gain_sweep(suite: str | Suite = "v1", out_dir: str | Path = "results/v1/gain-sweep",
                      multipliers: tuple[float, ...] = GAIN_MULTIPLIERS, *,
                      split: str = "test", workers: int = 1, batch: int = 10,
                      progress: bool = True, overwrite: bool = False) -> list[Path]:
    """Evaluate the experts at scaled gains on the core entries; return the files.

    Args:
        suite: the suite (its core entries and their experts).
        out_dir: where ``<policy id>.json`` files go; existing files are kept (a cache)
            unless ``overwrite``.
        multipliers: time-scale multipliers m (> 0).
        split, workers, batch, progress: as for :func:`~uav_attitude_env.evaluation.runner.evaluate`.

    Raises:
        ValueError: a multiplier is not positive.
    """
    from uav_attitude_env.evaluation.runner import evaluate, write_result
    from uav_attitude_env.registry import make_policy

    s = get_suite(suite)
    bad = [m for m in multipliers if not (isinstance(m, (int, float)) and m > 0)]
    if bad:
        raise ValueError(f"multipliers: must be > 0, got {bad}")
    by_expert: dict[str, list[str]] = {}
    for e in s.entries:
        if e.core:
            by_expert.setdefault(e.expert, []).append(e.name)
    out = Path(out_dir)
    written = []
    for expert, names in by_expert.items():
        base = make_policy(expert)
        lam0 = float(getattr(base, "time_scale", 1.0))
        for m in multipliers:
            pid = sweep_policy_id(expert, m)
            path = out / f"{pid}.json"
            if path.exists() and not overwrite:
                written.append(path)
                continue
            pol = make_policy(expert, time_scale=lam0 * m, policy_id=pid)
            res = evaluate(pol, s, split=split, entries=names, workers=workers, batch=batch,
                           progress=progress)
            res["policy"]["gain_sweep"] = {"expert": expert, "multiplier": m,
                                           "time_scale": lam0 * m}
            written.append(write_result(res, path))
    return written
