"""What callers pass to the env, checked: seeds, actions and reset options.

Every check names the environment index and the agent of the first bad entry (``env e,
agent 'follower_i'``; just the agent when B = 1), so a user sees what to fix. The env
shell (:mod:`uav_attitude_env.batched`) calls these with its batch layout; they hold no
state.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from numba import njit
from numpy.typing import NDArray

from uav_attitude_env.errors import check_real

__all__ = ["SeedArg", "ACTION_MODES", "RESET_OPTIONS", "MAX_NUM_ENVS", "MAX_THREADS", "agent_names",
           "batch_seeds", "check_array", "check_threads", "numeric", "where", "check_actions",
           "diagnose_actions", "reset_options", "option_array", "first_nonfinite",
           "scale_clip_rows", "actions_rows", "actions_msg_rows"]

SeedArg = int | Sequence[int | None] | None

ACTION_MODES = ("normalized", "torque")
#: keys ``reset(options=...)`` understands
RESET_OPTIONS = ("attitude", "angular_velocity")
#: largest batch (memory of B·N rows of per-step arrays)
MAX_NUM_ENVS = 1_000_000
#: most threads of the fused step (``BatchedCoopAttitude(threads=...)``)
MAX_THREADS = 256


def agent_names(n: int) -> list[str]:
    """``["follower_0", …, "follower_{n-1}"]``: string ids at the API, integers inside."""
    return [f"follower_{i}" for i in range(n)]


def batch_seeds(seed: SeedArg, num_envs: int) -> list[int | None]:
    """Per-environment seeds: ``int s`` → ``[s, s+1, …]``; a sequence is used as is.

    Raises:
        ValueError: a seed that is not an integer in ``[0, 2**63)``, or a sequence of the
            wrong length.
    """
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        seeds: list[int | None] = [int(seed) + b for b in range(num_envs)]
    elif isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence | np.ndarray):
        raise TypeError(f"seed: expected None, an int or a sequence of ints, got "
                        f"{type(seed).__name__}")
    else:
        seeds = list(seed)
        if len(seeds) != num_envs:
            raise ValueError(f"seed: got {len(seeds)} seeds for {num_envs} environments")
    out: list[int | None] = []
    for s in seeds:
        if s is None:
            out.append(None)
            continue
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
            raise TypeError(f"seed: expected an int, got {s!r}")
        if not 0 <= int(s) < 2**63:
            raise ValueError(f"seed: must lie in [0, 2**63), got {s}")
        out.append(int(s))
    return out


def check_array(x: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric array ({e})") from None
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a


def numeric(x: Any) -> bool:
    try:
        np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return True


def check_threads(threads: Any) -> int:
    """The ``threads`` argument of the env: an integer in ``[1, MAX_THREADS]``."""
    if (isinstance(threads, bool) or not isinstance(threads, (int, np.integer))
            or not 1 <= threads <= MAX_THREADS):
        raise ValueError(f"threads: must be an integer in [1, {MAX_THREADS}], got "
                         f"{threads!r}")
    return int(threads)


def where(e: int, i: int | None, B: int, agents: list[str]) -> str:
    """``env e, agent 'follower_i'`` (just the agent when B = 1)."""
    ag = "" if i is None else f"agent {agents[i]!r}"
    if B == 1 and ag:
        return ag
    return f"env {e}" + (f", {ag}" if ag else "")


def check_actions(actions: Any, B: int, N: int, Ad: int, agents: list[str],
                  finite: bool = True) -> NDArray[np.float64]:
    """Validate a batch action and return it as ``(B, N, A)`` float64, ``A = 3 + M``
    (torque, then the message of ``M = message_dim`` floats).

    Accepts an array ``(B, N, A)``, or a length-B sequence of per-env ``(N, A)`` arrays
    or per-env dicts ``{agent: (A,)}``. Raises ``ValueError`` naming the environment
    index and the agent of the first bad entry (wrong shape, missing, unknown, NaN/inf;
    ``finite=False`` leaves the NaN/inf check to the caller).
    """
    check_real(actions, "actions")  # numpy would drop the imaginary part silently
    a = None
    if isinstance(actions, np.ndarray):
        if actions.shape == (B, N, Ad) and actions.dtype.kind in "fiu":
            a = actions.astype(np.float64, copy=False)
    elif isinstance(actions, (list, tuple)) and actions and isinstance(actions[0], dict):
        ags = agents
        try:  # per-env dicts: exactly the agents, each a (3,) number array
            if len(actions) == B and all(len(r) == N for r in actions):
                if B == 1:
                    a = np.array([actions[0][g] for g in ags], dtype=np.float64)[None]
                else:
                    a = np.array([[r[g] for g in ags] for r in actions], dtype=np.float64)
        except (KeyError, TypeError, ValueError, AttributeError):
            a = None
    else:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            a = None
    if a is None or a.shape != (B, N, Ad):  # slow path: name the first bad entry
        a = diagnose_actions(actions, B, N, Ad, agents)
    if finite:
        k = first_nonfinite(a)
        if k >= 0:
            e, i = divmod(k // Ad, N)
            raise ValueError(f"actions: {where(e, i, B, agents)}: contains NaN or inf: {a[e, i]}")
    return a

def diagnose_actions(actions: Any, B: int, N: int, Ad: int, agents: list[str]
                     ) -> NDArray[np.float64]:
    """Slow path of :func:`check_actions`: name the offending env and agent, or return
    the per-env sequence assembled as ``(B, N, A)`` if every entry is valid."""
    if isinstance(actions, np.ndarray) and actions.ndim >= 1:
        rows = list(actions)
    elif isinstance(actions, (list, tuple)):
        rows = list(actions)
    else:
        raise ValueError(f"actions: expected an array of shape {(B, N, Ad)} or a sequence "
                         f"of {B} per-env actions, got {type(actions).__name__}")
    out = np.empty((B, N, Ad))
    for e in range(max(B, len(rows))):
        if e >= len(rows):
            raise ValueError(f"actions: env {e}: missing (got {len(rows)} envs, expected {B})")
        if e >= B:
            raise ValueError(f"actions: env {e}: unexpected (the batch has {B} envs)")
        r = rows[e]
        if isinstance(r, dict):
            for ag in r:
                if ag not in agents:
                    raise ValueError(f"actions: {where(e, None, B, agents)}: unknown agent {ag!r}; "
                                     f"agents are {agents}")
            per = [r.get(ag) for ag in agents]
        elif isinstance(r, (list, tuple)):  # per-agent rows, possibly ragged
            if len(r) > N:
                raise ValueError(f"actions: {where(e, None, B, agents)}: action for unknown agent "
                                 f"index {N} (got {len(r)} agents, expected {N})")
            per = list(r) + [None] * (N - len(r))
        else:
            try:
                arr = np.asarray(r, dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise ValueError(f"actions: {where(e, None, B, agents)}: not a numeric array "
                                 f"({err})") from None
            if arr.ndim != 2 or arr.shape[0] > N:
                if arr.ndim == 2 and arr.shape[0] > N:
                    raise ValueError(f"actions: {where(e, None, B, agents)}: action for unknown "
                                     f"agent index {N} (got {arr.shape[0]} agents, "
                                     f"expected {N})")
                if arr.ndim == 1 and arr.size % Ad == 0 and arr.size // Ad > N:
                    raise ValueError(f"actions: {where(e, None, B, agents)}: action for unknown "
                                     f"agent index {N}")
                i = 0 if arr.ndim != 1 else min(arr.size // Ad, N - 1)
                shape = arr.shape if arr.ndim != 1 else (arr.size - Ad * i,)
                raise ValueError(f"actions: {where(e, i, B, agents)}: expected shape ({Ad},), "
                                 f"got {shape} (batch shape {arr.shape}, expected "
                                 f"{(N, Ad)})")
            per = list(arr) + [None] * (N - arr.shape[0])
        for i, v in enumerate(per):
            if v is None:
                raise ValueError(f"actions: {where(e, i, B, agents)}: missing action")
            try:
                v = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError) as err:
                raise ValueError(f"actions: {where(e, i, B, agents)}: not a numeric array "
                                 f"({err})") from None
            if v.shape != (Ad,):
                raise ValueError(f"actions: {where(e, i, B, agents)}: expected shape ({Ad},), "
                                 f"got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"actions: {where(e, i, B, agents)}: contains NaN or inf: {v}")
            out[e, i] = v
    return out


def reset_options(options: Any, idx: NDArray, B: int, N: int, agents: list[str]
                  ) -> tuple[Any, Any]:
    """Validated initial-state overrides ``(Q (B,N,4) | None, W (B,N,3) | None)``."""
    if options is None:
        return None, None
    if not isinstance(options, dict):
        raise TypeError(f"reset options: expected a dict or None, got "
                        f"{type(options).__name__}")
    unknown = sorted(set(map(str, options)) - set(RESET_OPTIONS))
    if unknown:
        gymnasium.logger.warn(f"reset options: ignoring unknown key(s) {unknown}; valid "
                              f"are {sorted(RESET_OPTIONS)}")
    Qo = Wo = None
    if options.get("attitude") is not None:
        Qo = option_array(options["attitude"], 4, "options['attitude']", B, N)
        with np.errstate(over="ignore", invalid="ignore"):
            norms = np.linalg.norm(Qo[idx], axis=-1)
        bad = np.argwhere(np.abs(norms - 1.0) > 1e-6)
        if bad.size:
            e, i = idx[bad[0, 0]], bad[0, 1]
            raise ValueError(f"options['attitude']: {where(e, i, B, agents)}: not a unit "
                             f"quaternion (norm {norms[bad[0, 0], i]})")
    if options.get("angular_velocity") is not None:
        Wo = option_array(options["angular_velocity"], 3,
                                "options['angular_velocity']", B, N)
    return Qo, Wo

def option_array(x: Any, k: int, name: str, B: int, N: int) -> NDArray[np.float64]:
    """A per-follower reset option as ``(B, N, k)``; for B = 1 ``(N, k)`` is expected."""
    if B == 1:
        a = np.asarray(x) if numeric(x) else x
        if getattr(a, "shape", None) == (1, N, k):
            a = a[0]
        return check_array(a, (N, k), name)[None]
    return check_array(x, (B, N, k), name)


# --------------------------------------------------------------------------------------
# Compiled action kernels
# --------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def first_nonfinite(x):
    """Flat index of the first NaN/inf entry of ``x``, or -1: a count of them first, a
    loop without an early exit that vectorises, then a scan for the index only when there
    is one."""
    flat = x.reshape(-1)
    n = 0
    for k in range(flat.shape[0]):
        n += not np.isfinite(flat[k])
    if n == 0:
        return -1
    for k in range(flat.shape[0]):
        if not np.isfinite(flat[k]):
            return k
    return -1


@njit(cache=True, error_model="numpy")
def scale_clip_rows(raw, lim, normalized, torque, saturated):
    """torque = clip(raw·lim or raw, ±lim) per row; saturated[m]: an axis was clipped by
    more than 1e-9 relative (a value at the limit up to rounding is not saturated).

    ``raw``/``torque`` ``(M, 3)``, ``lim`` ``(M, 3)`` N·m (the env's per-axis limit, ≥ 0).
    Selects, not branches, so the loop vectorises (for ``lim ≥ 0``, beyond
    ``lim·(1 + 1e-9)`` implies beyond ``lim``).
    """
    for m in range(raw.shape[0]):
        sat = False
        for a in range(3):
            lo = lim[m, a]
            v = raw[m, a] * lo if normalized else raw[m, a]
            sat |= (v > lo * (1 + 1e-9)) | (v < -lo * (1 + 1e-9))
            torque[m, a] = lo if v > lo else (-lo if v < -lo else v)
        saturated[m] = sat


@njit(cache=True, error_model="numpy")
def actions_rows(raw, lim, normalized, torque, saturated):
    """Check and scale actions in one pass: returns the flat index of the first NaN/inf
    entry of ``raw (M, 3)`` (nothing written then), else -1 after scaling and
    clipping (``torque = clip(raw·lim or raw, ±lim)``, ``saturated[m]``: an axis was
    clipped)."""
    k = first_nonfinite(raw)
    if k >= 0:
        return k
    scale_clip_rows(raw, lim, normalized, torque, saturated)
    return -1


@njit(cache=True, error_model="numpy")
def actions_msg_rows(raw, lim, normalized, bound, torque, msg, saturated):
    """:func:`actions_rows` for actions with a message: ``raw (M, 3 + K)``; the torque
    columns are scaled and clipped into ``torque (M, 3)``, the message columns scaled by
    ``bound`` in normalized mode and clipped to ``±bound`` into ``msg (M, K)``. Returns the
    flat index of the first NaN/inf, or -1."""
    k = first_nonfinite(raw)
    if k >= 0:
        return k
    scale_clip_rows(raw[:, :3], lim, normalized, torque, saturated)
    sc = bound if normalized else 1.0
    for m in range(raw.shape[0]):
        for a in range(msg.shape[1]):
            v = raw[m, 3 + a] * sc
            msg[m, a] = bound if v > bound else (-bound if v < -bound else v)
    return -1
