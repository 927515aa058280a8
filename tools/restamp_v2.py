"""Move the committed suite-v2 artefacts from the scheme-1 hash to the scheme-2 hash.

Suite v2 moved from hash scheme 1 to scheme 2 (docs/evaluation.md, "What the suite hash
covers") with no change to what it runs, so its results stand and only their stamp
changes. This tool rewrites the stamp and nothing else, and it is checked:

* a file is refused unless every suite hash it carries (``suite.hash`` of a result,
  ``suite_hash`` of a random reference) is the **scheme-1 hash of the current v2
  definition** (``SUITE_V2.digest(1)``), i.e. it was produced under exactly this
  definition; a file already at the scheme-2 hash is left alone;
* the new text is the old text with the old hash replaced by the new one, and the tool
  checks that the parsed JSON differs from the old only in those strings;
* ``data/references/random-v2.json`` is rewritten by the project's own
  :func:`~uav_attitude_env.data.tiers.write_random_reference` from the restamped
  ``results/v2/random.json``, and must come out as the restamped text;
* the packaged references ``evaluation/references/v2/*.json`` must stay byte copies of
  their ``results/v2`` originals (results/v2/regenerate.sh copies them).

The leaderboard pages are not restamped: rebuild them with the commands at the end of
results/v2/regenerate.sh. Re-evaluating a few policies (``uav-attitude evaluate P --suite
v2 --split test``) and comparing the per-seed values is the check that the definition is
the one the results were made under.

Run from the repository root: ``python tools/restamp_v2.py [--check] [FILE ...]``
(default: every committed v2 artefact; ``--check`` writes nothing and exits 1 if a file
would change).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from uav_attitude_env.suites import SUITE_V2

ROOT = Path(__file__).resolve().parents[1]
#: the committed v2 artefacts that carry the suite hash (the pages are rebuilt instead)
DEFAULT_GLOBS = ("results/v2/*.json", "results/v2/agents/*.json",
                 "results/v2/gain-sweep/*.json",
                 "uav_attitude_env/evaluation/references/v2/*.json",
                 "uav_attitude_env/data/references/random-v2.json")
RANDOM_REFERENCE = ROOT / "uav_attitude_env" / "data" / "references" / "random-v2.json"


class RestampError(ValueError):
    """A file cannot be restamped (its hash is not the old one, or more than it changed)."""


def hashes() -> tuple[str, str]:
    """``(old, new)``: v2's scheme-1 hash of its current definition and its hash now."""
    if SUITE_V2.hash_scheme != 2:
        raise RestampError(f"suite v2 is on hash scheme {SUITE_V2.hash_scheme}, not 2")
    return SUITE_V2.digest(1), SUITE_V2.hash


def stamps(data: Any) -> list[str]:
    """The suite hashes a result or reference file carries."""
    if not isinstance(data, dict):
        return []
    out = []
    if isinstance(data.get("suite"), dict) and "hash" in data["suite"]:
        out.append(data["suite"]["hash"])
    if "suite_hash" in data:
        out.append(data["suite_hash"])
    return out


def _replaced(x: Any, old: str, new: str) -> Any:
    if isinstance(x, dict):
        return {_replaced(k, old, new): _replaced(v, old, new) for k, v in x.items()}
    if isinstance(x, list):
        return [_replaced(v, old, new) for v in x]
    return x.replace(old, new) if isinstance(x, str) else x


def restamp_text(text: str, where: str, old: str, new: str) -> str | None:
    """The restamped text of one file, or None if it already carries ``new``.

    Raises:
        RestampError: no stamp, a stamp other than ``old`` (a hash mismatch: the file was
            not produced under the current v2 definition), or a change beyond the stamp.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise RestampError(f"{where}: not JSON ({e})") from None
    found = stamps(data)
    if not found:
        raise RestampError(f"{where}: carries no suite hash")
    if all(h == new for h in found):
        return None
    bad = [h for h in found if h != old]
    if bad:
        raise RestampError(
            f"{where}: suite hash mismatch: the file carries {str(bad[0])[:12]}…, not "
            f"{old[:12]}…, the scheme-1 hash of the current v2 definition; it was not "
            "produced under this definition (re-evaluate it instead)")
    if new in text:
        raise RestampError(f"{where}: carries both the old and the new hash")
    out = text.replace(old, new)
    if json.loads(out) != _replaced(data, old, new) or stamps(json.loads(out)) != \
            [new] * len(found):
        raise RestampError(f"{where}: restamping would change more than the suite hash")
    return out


def default_files() -> list[Path]:
    return sorted({p for g in DEFAULT_GLOBS for p in ROOT.glob(g)})


def _check_random_reference(texts: dict[Path, str]) -> None:
    """The restamped random reference must be what write_random_reference writes from the
    restamped results/v2/random.json."""
    from uav_attitude_env.data.tiers import write_random_reference

    src = ROOT / "results" / "v2" / "random.json"
    with tempfile.TemporaryDirectory() as d:
        res, out = Path(d) / "random.json", Path(d) / "random-v2.json"
        res.write_text(texts.get(src, src.read_text()))
        write_random_reference(res, out)
        made = out.read_text()
    if made != texts.get(RANDOM_REFERENCE, RANDOM_REFERENCE.read_text()):
        raise RestampError(f"{RANDOM_REFERENCE}: write_random_reference does not reproduce "
                           "the restamped file from results/v2/random.json")


def _check_reference_copies(texts: dict[Path, str]) -> None:
    refs = ROOT / "uav_attitude_env" / "evaluation" / "references" / "v2"
    for p in sorted(refs.glob("*.json")):
        orig = ROOT / "results" / "v2" / p.name
        a, b = texts.get(p, p.read_text()), texts.get(orig, orig.read_text())
        if a != b:
            raise RestampError(f"{p}: is not a copy of {orig} after restamping")


def restamp(files: list[Path], write: bool = True) -> list[Path]:
    """Restamp ``files`` (all checked before any is written); the files that change."""
    old, new = hashes()
    texts: dict[Path, str] = {}
    for p in files:
        t = restamp_text(p.read_text(), str(p), old, new)
        if t is not None:
            texts[p.resolve()] = t
    if RANDOM_REFERENCE.resolve() in {p.resolve() for p in files}:
        _check_random_reference(texts)
        _check_reference_copies(texts)
    if write:
        for p, t in texts.items():
            p.write_text(t)
    return sorted(texts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path, help="default: the committed v2 artefacts")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a file "
                    "would change")
    a = ap.parse_args(argv)
    files = a.files or default_files()
    try:
        changed = restamp(files, write=not a.check)
    except RestampError as e:
        print(f"restamp_v2: {e}", file=sys.stderr)
        return 2
    old, new = hashes()
    verb = "would restamp" if a.check else "restamped"
    print(f"{verb} {len(changed)} of {len(files)} files: {old[:12]}… → {new[:12]}…")
    for p in changed:
        print(f"  {p.relative_to(ROOT) if p.is_relative_to(ROOT) else p}")
    return 1 if a.check and changed else 0


if __name__ == "__main__":
    raise SystemExit(main())
