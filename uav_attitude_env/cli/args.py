"""Argument types and checks shared by every ``uav-attitude`` sub-command.

Each type is an ``argparse`` ``type=`` callable that raises ``ArgumentTypeError``, so a
bad value is a one-line usage error (exit code 2), reported before any work starts.
:func:`fail` turns errors found after parsing (an unwritable ``--out``, a bad policy) into
the same one-line form, and :func:`guard` wraps a handler so that no user error prints a
traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

__all__ = ["int_range", "positive_float", "finite_float", "json_object", "seed_list",
           "float_list", "int_list", "name_list", "fail", "guard", "UserError",
           "writable_file", "writable_dir", "existing_path", "printable", "interrupted"]


class UserError(Exception):
    """An error in what the user asked for (reported in one line, exit code 2)."""


def int_range(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An integer in ``[lo, hi]``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {v}")
        return v
    parse.__name__ = "integer"
    return parse


def finite_float(text: str) -> float:
    """A finite real number."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def json_object(text: str) -> dict[str, Any]:
    """A JSON object (``'{"n_steps": 512}'``)."""
    try:
        v = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"not valid JSON: {e}") from None
    if not isinstance(v, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {type(v).__name__}")
    return v


def seed_list(text: str) -> list[int]:
    """Seeds: ``'0-4'`` (inclusive range) or ``'0,1,2'``; non-negative, not empty."""
    t = text.strip()
    try:
        if "-" in t and "," not in t:
            a, b = (int(x) for x in t.split("-"))
            if b < a:
                raise argparse.ArgumentTypeError(f"empty seed range {text!r} (end < start)")
            seeds = list(range(a, b + 1))
        else:
            seeds = [int(x) for x in t.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds like '0-4' or '0,1,2', got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}")
    if any(s < 0 or s >= 2**31 for s in seeds):
        raise argparse.ArgumentTypeError(f"seeds must lie in [0, 2**31), got {text!r}")
    if len(seeds) > 100_000:
        raise argparse.ArgumentTypeError(f"too many seeds ({len(seeds)}; at most 100000)")
    return seeds


def float_list(positive: bool = True) -> Callable[[str], list[float]]:
    """Comma-separated finite numbers (> 0 if ``positive``), not empty."""
    def parse(text: str) -> list[float]:
        items = [x for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
        return [(positive_float if positive else finite_float)(x) for x in items]
    parse.__name__ = "numbers"
    return parse


def int_list(lo: int = 1, hi: int | None = None) -> Callable[[str], list[int]]:
    """Comma-separated integers in ``[lo, hi]``, not empty."""
    one = int_range(lo, hi)

    def parse(text: str) -> list[int]:
        items = [x for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}")
        return [one(x.strip()) for x in items]
    parse.__name__ = "integers"
    return parse


def name_list(valid: list[str] | None = None) -> Callable[[str], list[str]]:
    """Comma-separated names (checked against ``valid`` if given), not empty."""
    def parse(text: str) -> list[str]:
        items = [x.strip() for x in text.split(",") if x.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"expected comma-separated names, got {text!r}")
        if valid is not None:
            bad = [x for x in items if x not in valid]
            if bad:
                raise argparse.ArgumentTypeError(f"unknown name(s) {bad}; valid are {valid}")
        return items
    parse.__name__ = "names"
    return parse


def fail(prog: str, message: str) -> NoReturn:
    """Exit like argparse does for a usage error: one line on stderr, exit code 2."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def writable_file(prog: str, path: str | Path) -> Path:
    """``path`` as a file we can write (checked before any work; parents are created)."""
    from uav_attitude_env.io import check_writable

    try:
        return check_writable(path)
    except ValueError as e:
        fail(prog, f"--out {e}")


def writable_dir(prog: str, path: str | Path, flag: str = "--out") -> Path:
    """``path`` as a directory we can write into (checked before any work)."""
    from uav_attitude_env.io import check_writable

    try:
        return check_writable(path, directory=True)
    except ValueError as e:
        fail(prog, f"{flag} {e}")


def existing_path(prog: str, path: str | Path, flag: str, kind: str = "any") -> Path:
    """``path`` must exist (``kind``: ``"file"``, ``"dir"`` or ``"any"``)."""
    p = Path(path)
    ok = p.is_file() if kind == "file" else p.is_dir() if kind == "dir" else p.exists()
    if not ok:
        what = {"file": "file", "dir": "directory"}.get(kind, "path")
        fail(prog, f"{flag}: {what} {str(p)!r} does not exist")
    return p


def printable(text: object) -> str:
    """``text`` on one line, control characters (ANSI escapes in a submitted id) shown
    escaped (``\\x1b``) instead of being sent to the terminal."""
    flat = " ".join(str(text).split())
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in flat)


def interrupted(prog: str) -> NoReturn:
    """Ctrl-C: one line on stderr and exit code 130, at once. The cleanup of the code that
    was interrupted (temporary files, worker pools, a private Ray instance) has run while
    the KeyboardInterrupt unwound; exit handlers are skipped, because some wait for work
    that a second Ctrl-C would have to interrupt (seen: a process pool's, numba's)."""
    print(f"{prog}: interrupted", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130)


def guard(prog: str, handler: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Run ``handler``; every error becomes one line on stderr instead of a traceback: user
    errors (bad values found late, missing files, a refused agent) with their message,
    anything else with its type too; exit code 2. Ctrl-C prints one line and exits with
    130. Set ``UAV_ATTITUDE_DEBUG=1`` to see the traceback instead."""
    import os

    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except KeyboardInterrupt:
            if os.environ.get("UAV_ATTITUDE_DEBUG"):
                raise
            interrupted(prog)
        except (UserError, ValueError, TypeError, FileNotFoundError, FileExistsError,
                NotADirectoryError, PermissionError, RuntimeError) as e:
            if os.environ.get("UAV_ATTITUDE_DEBUG"):
                raise
            fail(prog, printable(str(e) or type(e).__name__))
        except (SystemExit, GeneratorExit):
            raise
        except Exception as e:  # noqa: BLE001 - the last resort: never a traceback
            if os.environ.get("UAV_ATTITUDE_DEBUG"):
                raise
            fail(prog, printable(f"{type(e).__name__}: {e}" if str(e) else type(e).__name__))
    return run
