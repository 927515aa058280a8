"""Scoring: the one definition of how result files are validated and scored.

The rendering (Markdown, HTML, plots) lives in :mod:`uav_attitude_env.evaluation.leaderboard`
and only formats what this module computes.

**Ranking** (:func:`ranked`, docs/evaluation.md has a worked example), lexicographic:

1. the number of core entries **solved** (at least :data:`SOLVED_AT` of the test episodes
   succeed), so a policy that fails on more entries never outranks one that succeeds on
   them;
2. whether it **succeeds anywhere** (some successful episode on a core entry), so a
   policy with 0 % success ranks below every policy that succeeds somewhere;
3. the **score**: the LQR-style cost ``J = ∫ (θ² + ρ ‖u ⊘ u_max‖²) dt`` (θ in rad,
   ρ = :data:`RHO`, :func:`cost`), normalised per entry on ln J so that the zero policy
   scores 0 and the entry's reference expert (``SuiteEntry.expert``: ``fntsmc``;
   ``fntsmc-quadrotor`` on the quadrotor entry) scores 1 (:func:`cost_scores`), mean
   over the core entries.

**ITAE score** (D4RL style, the v1 headline before this version), per entry::

    score_e(p) = (ITAE_e(zero) − ITAE_e(p)) / (ITAE_e(zero) − ITAE_e(expert_e))

mean over the core entries; the **log-score** is the same on ``ln ITAE``. Both rank speed
only (a bang-bang controller wins them), so they are columns, not the ranking.

**Verification** (:func:`verify_result`): a result that was not produced under the suite
(truncated episodes, other seeds or episode lengths, another split, means that disagree
with the per-seed values, values out of range) is set apart with a one-line reason.

**References.** The normalisation needs the zero policy's and the reference experts'
results. They ship with the package (``uav_attitude_env/evaluation/references/<suite>/``;
``<suite>/rescored/`` holds them re-evaluated with the cost fields and is preferred),
so a user's own result file is enough; a reference given on the command line takes
precedence. If a reference is missing (or was made for another suite definition), a
``UserWarning`` names it and the command that makes it, and its columns show "–".
"""

from __future__ import annotations

import functools
import json
import math
import warnings
from pathlib import Path
from typing import Any

from uav_attitude_env.evaluation.runner import RESULT_FORMAT
from uav_attitude_env.suites import SUITES

__all__ = ["ResultFileError", "load_result", "load_results", "normalised_scores",
           "verify_result", "screen", "cost", "cost_scores", "ranked", "rank_key",
           "solved_entries", "RHO", "SOLVED_AT",
           "reference_ids", "with_references", "REFERENCES_DIR", "energy_ratio",
           "entry_mean", "entry_meta", "success_mean", "order_by", "sweeps"]

#: where the packaged reference results live, one folder per suite name
REFERENCES_DIR = Path(__file__).with_name("references")


class ResultFileError(ValueError):
    """A result file is unreadable, malformed, or from a different suite definition."""


def _num(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _structure_error(data: Any) -> str | None:
    """Why ``data`` is not a well-formed result (types and shapes only), or None."""
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        return f"not an evaluation result (format {got!r:.60}, expected {RESULT_FORMAT!r})"
    suite, pol, entries = data.get("suite"), data.get("policy"), data.get("entries")
    if not isinstance(suite, dict) or not all(
            isinstance(suite.get(k), str) for k in ("name", "hash", "split")):
        return "malformed result, field 'suite' needs string 'name', 'hash' and 'split'"
    if not isinstance(pol, dict) or not isinstance(pol.get("policy_id"), str) \
            or not pol["policy_id"].strip() or len(pol["policy_id"]) > 200:
        return "malformed result, field 'policy' needs a non-empty string 'policy_id'"
    if not isinstance(entries, dict) or not entries:
        return "malformed result, field 'entries' must be a non-empty object"
    ms = data.get("max_steps")
    if ms is not None and not (isinstance(ms, int) and not isinstance(ms, bool)):
        return "malformed result, field 'max_steps' must be null or an integer"
    for en, e in entries.items():
        where = f"entry {en!r:.60}"
        if not isinstance(e, dict) or not isinstance(e.get("metrics"), dict) \
                or not isinstance(e.get("seeds"), list) or not e["seeds"]:
            return f"malformed result, {where} needs 'metrics' and a non-empty 'seeds' list"
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in e["seeds"]):
            return f"malformed result, {where}: 'seeds' must be integers"
        if not isinstance(e.get("core", True), bool):
            return f"malformed result, {where}: 'core' must be true or false"
        sw = e.get("sweep")
        if sw is not None and not (isinstance(sw, list) and len(sw) == 2
                                   and isinstance(sw[0], str) and _num(sw[1])):
            return f"malformed result, {where}: 'sweep' must be null or [axis, value]"
        for m, v in e["metrics"].items():
            if not isinstance(v, dict) or not _num(v.get("mean")):
                return f"{where} metric {m!r:.60} has a non-numeric mean"
            ci = v.get("ci95")
            if not (isinstance(ci, list) and len(ci) == 2 and all(_num(c) for c in ci)):
                return f"{where} metric {m!r:.60} has a malformed 'ci95'"
        per = e.get("per_seed", {})
        if not isinstance(per, dict) or not all(
                isinstance(vs, list) and all(_num(x) for x in vs) for vs in per.values()):
            return f"malformed result, {where}: 'per_seed' must map metrics to number lists"
        for k in ("steps",):
            if k in e and not (isinstance(e[k], list) and all(
                    isinstance(x, int) and not isinstance(x, bool) for x in e[k])):
                return f"malformed result, {where}: {k!r} must be a list of integers"
        hs = e.get("horizon_steps")
        if hs is not None and not (isinstance(hs, int) and not isinstance(hs, bool)):
            return f"malformed result, {where}: 'horizon_steps' must be an integer"
    return None


def load_result(path: str | Path) -> dict[str, Any]:
    """Read one result file and check its structure (not yet what it claims: see
    :func:`verify_result`).

    Raises:
        ResultFileError: naming the file: not JSON, wrong format, missing or mistyped
            fields, or a suite hash that differs from the registered suite of the same
            name.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError,
            ValueError) as e:
        raise ResultFileError(f"{path}: not a readable JSON result file ({e})") from None
    why = _structure_error(data)
    if why:
        raise ResultFileError(f"{path}: {why}")
    name, h = data["suite"]["name"], data["suite"]["hash"]
    if name in SUITES and SUITES[name].hash != h:
        raise ResultFileError(
            f"{path}: suite hash mismatch for suite {name!r}: the file has {h[:12]!r}…, this "
            f"code defines {SUITES[name].hash[:12]}… (re-run the evaluation with this version)")
    data["_path"] = str(path)
    return data


def load_results(paths: list[str | Path]) -> list[dict[str, Any]]:
    """Load several results; they must share one suite hash and have distinct policy ids
    (errors name the files)."""
    if not paths:
        raise ResultFileError("no result files given")
    res = [load_result(p) for p in paths]
    h0 = res[0]["suite"]["hash"]
    seen: dict[str, str] = {}
    for r in res:
        if r["suite"]["hash"] != h0:
            raise ResultFileError(
                f"{r['_path']}: suite hash {r['suite']['hash'][:12]!r}… differs from "
                f"{res[0]['_path']} ({h0[:12]}…); results of different suite definitions "
                "cannot be mixed")
        pid = r["policy"]["policy_id"]
        if pid in seen:
            raise ResultFileError(
                f"{r['_path']}: policy id {pid!r} is also the policy id of {seen[pid]}; "
                "each row needs its own id (evaluate with another policy_id)")
        seen[pid] = r["_path"]
    return res


# ======================================================================================
# Verification: was a result produced under the suite? (docs/evaluation.md, trust model)
# ======================================================================================

#: relative tolerance of a recorded mean against the mean of its per-seed values
MEAN_RTOL = 1e-9


def verify_result(r: dict[str, Any], split: str | None = None) -> str | None:
    """Why a loaded result cannot be ranked, in one line, or None if it checks out.

    Checks, in order: the split is the board's (``split``); no episode was cut short
    (``max_steps``; every episode ran the entry's horizon unless it diverged); for a
    registered suite, each entry is one of the suite's, with exactly its seeds of that
    split and its horizon; every recorded mean, ``n`` and CI agrees with the per-seed
    values; every value is in range (fractions in [0, 1], success 0 or 1 per episode,
    lower-is-better metrics ≥ 0 and ≤ ``METRIC_CAP``). Result files written before the
    episode lengths were recorded (``steps``) are checked on what they hold
    (``max_steps`` null, per-seed values).
    """
    from uav_attitude_env.metrics import FRACTION_METRICS, METRIC_CAP, METRIC_INFO

    sp = r["suite"]["split"]
    if split is not None and sp != split:
        return f"split {sp!r:.20} differs from the board's split {split!r}"
    if r.get("max_steps") is not None:
        return (f"truncated episodes: evaluated with max_steps={r['max_steps']} (the suite "
                "runs every episode to its horizon)")
    suite = SUITES.get(r["suite"]["name"])
    for en, e in r["entries"].items():
        n = len(e["seeds"])
        if suite is not None:
            if en not in suite.entry_names:
                return f"entry {en!r:.60} is not in suite {suite.name!r}"
            se = suite.entry(en)
            want = list(se.test_seeds if sp == "test" else se.train_seeds)
            if sp not in ("train", "test") or e["seeds"] != want:
                return (f"entry {en!r}: seeds differ from the suite's {sp!r:.20} seeds "
                        f"({_seed_span(e['seeds'])} instead of {_seed_span(want)})")
            horizon = _built(suite.name, en).num_steps
            if e.get("horizon_steps", horizon) != horizon:
                return (f"entry {en!r}: episode length {e['horizon_steps']} steps differs "
                        f"from the suite's {horizon}")
        else:
            horizon = e.get("horizon_steps")
        per = e.get("per_seed", {})
        if "steps" in e:
            st = e["steps"]
            div = per.get("diverged", [0.0] * n)
            if len(st) != n or len(div) != n:
                return f"entry {en!r}: {len(st)} episode lengths for {n} seeds"
            for sd, k, d in zip(e["seeds"], st, div):
                if horizon is not None and (k > horizon or (k < horizon and d != 1.0)):
                    return (f"entry {en!r} seed {sd}: the episode ran {k} of {horizon} "
                            "steps without diverging (truncated)")
        for m, v in e["metrics"].items():
            vals = per.get(m)
            if vals is None:
                return f"entry {en!r} metric {m!r:.60}: a mean without per-seed values"
            if len(vals) != n or v.get("n", n) != n:
                return f"entry {en!r} metric {m!r}: {len(vals)} per-seed values for {n} seeds"
            mean = math.fsum(vals) / n
            if abs(v["mean"] - mean) > MEAN_RTOL * max(1.0, abs(mean)):
                return (f"entry {en!r} metric {m!r}: mean {v['mean']:.6g} disagrees with its "
                        f"per-seed values (mean {mean:.6g})")
            lo, hi = v["ci95"]
            slack = MEAN_RTOL * max(1.0, abs(mean))
            if not (min(vals) - slack <= lo <= v["mean"] + slack
                    and v["mean"] - slack <= hi <= max(vals) + slack):
                return f"entry {en!r} metric {m!r}: 95 % CI [{lo:.6g}, {hi:.6g}] is impossible"
            bad = _out_of_range(m, vals, FRACTION_METRICS, METRIC_INFO, METRIC_CAP)
            if bad is not None:
                return f"entry {en!r} metric {m!r}: value {bad:.6g} is out of range"
    return None


def _seed_span(seeds: list[int]) -> str:
    if not seeds:
        return "none"
    return f"{len(seeds)} seeds {min(seeds)}…{max(seeds)}"


def _out_of_range(m: str, vals: list[float], fractions: tuple[str, ...],
                  info: dict[str, tuple[str, str]], cap: float) -> float | None:
    for x in vals:
        if abs(x) > cap:
            return x
        if m in ("success", "diverged", "settled") and x not in (0.0, 1.0):
            return x
        if m in fractions and not 0.0 <= x <= 1.0:
            return x
        if m in info and info[m][1] == "lower" and x < 0.0:
            return x
    return None


def screen(results: list[dict], split: str | None = None
           ) -> tuple[list[dict], list[tuple[dict, str]]]:
    """Split loaded results into those that :func:`verify_result` accepts and
    ``(result, reason)`` pairs set apart. ``split`` defaults to the first result's."""
    split = split if split is not None else results[0]["suite"]["split"] if results else None
    ok, apart = [], []
    for r in results:
        why = verify_result(r, split)
        if why is None:
            ok.append(r)
        else:
            apart.append((r, why))
    return ok, apart


def reference_ids(results: list[dict]) -> list[str]:
    """Policy ids the normalisation needs: ``zero`` and each entry's reference expert."""
    ids = ["zero"]
    for m in entry_meta(results):
        if m["expert"] not in ids:
            ids.append(m["expert"])
    return ids


#: relative agreement a result claiming a reference's id needs with the packaged reference,
#: per seed, on :data:`SAME_METRICS` (a re-evaluation on another machine or batch size
#: differs in the last digits, and chattering episodes a little more)
SAME_RTOL = 1e-2

#: the per-seed values compared by :func:`_same_values` (what the scores are made of)
SAME_METRICS = ("success", "itae", "control_energy")


def _same_values(a: dict, b: dict) -> bool:
    """Whether ``a`` holds ``b``'s seeds and, per seed, its :data:`SAME_METRICS` values
    (within :data:`SAME_RTOL`; success exactly) on every entry of ``b``."""
    for n, eb in b["entries"].items():
        ea = a["entries"].get(n)
        if ea is None or ea["seeds"] != eb["seeds"]:
            return False
        pa, pb = ea.get("per_seed", {}), eb.get("per_seed", {})
        for k in SAME_METRICS:
            if k not in pb:
                continue
            x, y = pa.get(k), pb[k]
            tol = 0.0 if k == "success" else SAME_RTOL
            if x is None or len(x) != len(y) or any(
                    abs(u - v) > tol * max(abs(v), 1e-9) for u, v in zip(x, y)):
                return False
    return True


def with_references(results: list[dict], references_dir: str | Path | None = None,
                    apart: list[tuple[dict, str]] | None = None) -> list[dict]:
    """``results`` plus the packaged reference results they lack (marked
    ``_reference=True``); warns naming each reference that is still missing and the
    command that makes it.

    A given result that claims a packaged reference's policy id must hold the packaged
    reference's values: otherwise it would displace the reference and shift every score,
    so it is dropped (appended to ``apart`` with the reason when a list is given) and the
    packaged reference is used.
    """
    s = results[0]["suite"]
    root = Path(references_dir) if references_dir is not None else REFERENCES_DIR
    out = list(results)
    for pid in reference_ids(results):
        mine = [r for r in out if r["policy"]["policy_id"] == pid]
        # the re-evaluation with the cost fields, if packaged, else the original
        f = root / s["name"] / "rescored" / f"{pid}.json"
        if not f.is_file():
            f = root / s["name"] / f"{pid}.json"
        why = "is not packaged"
        ref = None
        if f.is_file():
            try:
                ref = load_result(f)
            except ResultFileError as e:
                why = f"could not be used ({e})"
            else:
                if ref["suite"]["hash"] != s["hash"] or ref["suite"]["split"] != s["split"]:
                    why, ref = "was made for another suite definition or split", None
        if mine and ref is not None and not _same_values(mine[0], ref):
            out.remove(mine[0])
            if apart is not None:
                apart.append((mine[0], f"policy id {pid!r} is a reference's id and its values "
                                       "differ from the packaged reference (evaluate with "
                                       "another policy id)"))
            mine = []
        if mine:
            if ref is not None:
                mine[0]["_reference"] = True  # the reference itself, given again
            continue
        if ref is not None:
            ref["_reference"] = True
            out.append(ref)
            continue
        warnings.warn(
            f"leaderboard: reference result {pid!r} for suite {s['name']!r} {why}; its "
            f"normalised scores show '–'. Make it with: uav-attitude evaluate {pid} --suite "
            f"{s['name']} --split {s['split']} --out {pid}.json (and pass {pid}.json too)",
            UserWarning, stacklevel=2)
    return out


def entry_mean(r: dict, entry: str, metric: str) -> float | None:
    try:
        return float(r["entries"][entry]["metrics"][metric]["mean"])
    except KeyError:
        return None


def entry_meta(results: list[dict]) -> list[dict[str, Any]]:
    """Entries in suite order with core/sweep/expert (from the registered suite if known)."""
    name = results[0]["suite"]["name"]
    if name in SUITES:
        return [{"name": e.name, "core": e.core, "sweep": e.sweep, "expert": e.expert}
                for e in SUITES[name].entries]
    seen: dict[str, dict] = {}
    for r in results:
        for en, e in r["entries"].items():
            seen.setdefault(en, {"name": en, "core": e.get("core", True),
                                 "sweep": tuple(e["sweep"]) if e.get("sweep") else None,
                                 "expert": "fntsmc"})
    return list(seen.values())


def normalised_scores(results: list[dict], metric: str = "itae", zero_id: str = "zero",
                      log: bool = False) -> dict[str, dict[str, float | None]]:
    """``{policy_id: {entry: score, ..., "score": mean over core entries}}``.

    With ``log=True`` the score is computed on ``ln(metric)`` (see module docstring).
    """
    def value(r: dict, en: str) -> float | None:
        return entry_mean(r, en, metric)

    def transform(z: float, x: float, v: float) -> tuple[float, float, float]:
        return tuple(math.log(max(a, 1e-12)) for a in (z, x, v)) if log else (z, x, v)

    return _normalised(results, value, transform, zero_id)


def _normalised(results: list[dict], value: Any, transform: Any, zero_id: str
                ) -> dict[str, dict[str, float | None]]:
    """``(T(zero) − T(p)) / (T(zero) − T(expert_e))`` per entry of ``T = transform`` of
    ``value(result, entry)``, and the mean over the core entries as ``"score"``; None
    where a value is missing, ``transform`` returns None, or zero and expert coincide."""
    by_id = {r["policy"]["policy_id"]: r for r in results}
    meta = entry_meta(results)
    out: dict[str, dict[str, float | None]] = {}
    for pid, r in by_id.items():
        row: dict[str, float | None] = {}
        for m in meta:
            en = m["name"]
            z = value(by_id[zero_id], en) if zero_id in by_id else None
            x = value(by_id[m["expert"]], en) if m["expert"] in by_id else None
            v = value(r, en)
            t = None if None in (z, x, v) else transform(z, x, v)
            row[en] = None if t is None or t[0] == t[1] else (t[0] - t[2]) / (t[0] - t[1])
        core = [row[m["name"]] for m in meta if m["core"]]
        row["score"] = None if not core or None in core else sum(core) / len(core)
        out[pid] = row
    return out


def success_mean(r: dict, names: list[str]) -> float | None:
    succ = [entry_mean(r, n, "success") for n in names]
    return None if not succ or None in succ else sum(succ) / len(succ)


def energy_ratio(results: list[dict]) -> dict[str, float | None]:
    """``{policy_id: geometric mean over the core entries of control energy / the entry's
    reference expert's}`` (None if an entry or the expert is missing): the price paid for
    a score, since ITAE rewards speed only."""
    by_id = {r["policy"]["policy_id"]: r for r in results}
    core = [m for m in entry_meta(results) if m["core"]]
    out: dict[str, float | None] = {}
    for pid, r in by_id.items():
        logs = []
        for m in core:
            v = entry_mean(r, m["name"], "control_energy")
            x = entry_mean(by_id[m["expert"]], m["name"], "control_energy") if m["expert"] in by_id else None
            if v is None or x is None or v <= 0 or x <= 0:
                logs = None
                break
            logs.append(math.log(v / x))
        out[pid] = math.exp(sum(logs) / len(logs)) if logs else None
    return out


def order_by(results: list[dict], scores: dict) -> list[dict]:
    def key(r):
        v = scores[r["policy"]["policy_id"]]["score"]
        return -(v if v is not None else -math.inf)

    return sorted(results, key=key)


def sweeps(results: list[dict]) -> dict[str, list[tuple[float, str]]]:
    axes: dict[str, list[tuple[float, str]]] = {}
    for m in entry_meta(results):
        if m["sweep"]:
            axes.setdefault(m["sweep"][0], []).append((float(m["sweep"][1]), m["name"]))
    return {k: sorted(v) for k, v in axes.items()}


# ======================================================================================
# The ranking score: success first, then an LQR-style cost (docs/evaluation.md)
# ======================================================================================

#: ρ of the cost ``J = ∫ (θ² + ρ ‖u / u_max‖²) dt`` (θ in rad): see :func:`cost`.
RHO = 1.0

#: an entry counts as solved when at least this fraction of its test episodes succeed
SOLVED_AT = 0.5


@functools.lru_cache(maxsize=512)
def _built(suite: str, entry: str) -> Any:
    """The scenario of a registered suite's entry (built once per process)."""
    return SUITES[suite].entry(entry).build()


def _effort(r: dict, entry: str) -> float | None:
    """Mean ``effort_cost`` of an entry; for result files made before it was recorded,
    derived from ``control_energy`` when the entry's torque limit is the same on every
    axis (``J_u = E / u_max²``; the suite defines ``u_max``)."""
    v = entry_mean(r, entry, "effort_cost")
    if v is not None:
        return v
    e = entry_mean(r, entry, "control_energy")
    suite = SUITES.get(r["suite"]["name"])
    if e is None or suite is None or suite.hash != r["suite"]["hash"]:
        return None
    if entry not in suite.entry_names:
        return None
    lim = [float(x) for x in _built(suite.name, entry).torque_limit]
    return e / lim[0] ** 2 if max(lim) == min(lim) else None


def cost(r: dict, entry: str, rho: float = RHO) -> float | None:
    """The entry's mean LQR-style cost ``J = J_θ + ρ·J_u`` over its test seeds.

    ``J_θ = ∫ θ² dt`` (rad²·s, :func:`uav_attitude_env.metrics.state_cost`) and ``J_u =
    ∫ ‖u ⊘ u_max‖² dt`` (s, :func:`uav_attitude_env.metrics.effort_cost`), each the mean
    over followers. None if the result lacks ``state_cost``.

    **ρ = 1 rad²** is Bryson's rule: divide each term by the largest value one would
    accept, ``J ∝ ∫ (θ/θ_max)² + ‖u/u_max‖² dt``, so ``ρ = θ_max²``, with ``θ_max = 1 rad``
    (57°, the scale of the suite's initial errors, ±60° on paper2022) and ``u_max`` the
    entry's torque limit. Holding the full torque on one axis costs as much as holding a
    57° error. On paper2022 the expert's whole cost is J ≈ 1.05 (J_θ ≈ 1.01, J_u ≈ 0.04),
    so a policy that spends 30× its effort (J_u ≈ 1.25) costs more than the expert however
    fast it converges, while ρ is small enough that the error term still separates the
    controllers that converge (docs/evaluation.md has a worked example).
    """
    s = entry_mean(r, entry, "state_cost")
    u = _effort(r, entry)
    return None if s is None or u is None else s + rho * u


def cost_scores(results: list[dict], zero_id: str = "zero", rho: float = RHO
                ) -> dict[str, dict[str, float | None]]:
    """``{policy_id: {entry: normalised cost, ..., "score": mean over core entries}}``:

        s_e(p) = (ln J_e(zero) − ln J_e(p)) / (ln J_e(zero) − ln J_e(expert_e))

    so zero = 0, the entry's expert = 1, higher is better (< 0: worse than doing nothing,
    > 1: cheaper than the expert). The normalisation is on ln J because costs compare by
    ratio: the zero policy's J is ~50× the expert's, so on a linear scale every policy
    that converges at all (even one that never meets the success band) would land in
    0.99–1.0; on ln J, twice the expert's cost scores the same on every entry."""
    def value(r: dict, en: str) -> float | None:
        return cost(r, en, rho)

    def transform(z: float, x: float, v: float) -> tuple[float, float, float] | None:
        return None if min(z, x, v) <= 0 else (math.log(z), math.log(x), math.log(v))

    return _normalised(results, value, transform, zero_id)


def solved_entries(r: dict, results: list[dict]) -> int:
    """Number of core entries on which at least :data:`SOLVED_AT` of the episodes
    succeed."""
    core = [m["name"] for m in entry_meta(results) if m["core"]]
    return sum(1 for n in core if (entry_mean(r, n, "success") or 0.0) >= SOLVED_AT)


def rank_key(r: dict, results: list[dict], scores: dict[str, dict[str, float | None]]
             ) -> tuple[int, int, float]:
    """The lexicographic ranking key, larger is better: (core entries solved, succeeds on
    some core entry at all, normalised cost score)."""
    core = [m["name"] for m in entry_meta(results) if m["core"]]
    some = int(any((entry_mean(r, n, "success") or 0.0) > 0.0 for n in core))
    v = scores[r["policy"]["policy_id"]]["score"]
    return solved_entries(r, results), some, (v if v is not None else -math.inf)


def ranked(results: list[dict], rho: float = RHO) -> list[dict]:
    """``results`` best first under :func:`rank_key` (stable: ties keep their order)."""
    scores = cost_scores(results, rho=rho)
    return sorted(results, key=lambda r: rank_key(r, results, scores), reverse=True)
