"""Sphinx extension: two notations of this project's docstrings that reStructuredText
reads otherwise, rewritten before autodoc renders them.

* Markdown pipe tables (consecutive lines that start and end with ``|``) become literal
  blocks, shown as written.
* ``|u|``-style absolute values outside inline literals are escaped, so they are not
  taken for substitution references; so is an unclosed ``**kwargs`` (not taken for bold).
"""

from __future__ import annotations

import re

_ABS = re.compile(r"(?<![\\|])\|(?=[^\s|])([^|`]*?[^\s|\\])\|(?![|_])")


def _is_row(line: str) -> bool:
    s = line.strip()
    return len(s) > 1 and s.startswith("|") and s.endswith("|")


_KWARGS = re.compile(r"(?<![\\*])\*\*(?=[A-Za-z_]\w*(?![\w*]))")  # **name, not **bold**


def _escape(line: str) -> str:
    parts = line.split("``")
    for i in range(0, len(parts), 2):  # outside ``literals``
        parts[i] = _ABS.sub(r"\\|\1\\|", parts[i])
        if parts[i].count("**") % 2:  # an odd count: ``**name`` is not bold
            parts[i] = _KWARGS.sub(r"\\*\\*", parts[i])
    return "``".join(parts)


def rewrite(lines: list[str]) -> list[str]:
    """The rewritten docstring lines (see the module docstring)."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        if _is_row(lines[i]) and i + 1 < len(lines) and _is_row(lines[i + 1]):
            j = i
            while j < len(lines) and _is_row(lines[j]):
                j += 1
            indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
            if out and out[-1].strip():
                out.append("")
            out += [f"{indent}::", ""] + [f"{indent}    {ln.strip()}" for ln in lines[i:j]] + [""]
            i = j
            continue
        out.append(_escape(lines[i]))
        i += 1
    return out


def _process(app, what, name, obj, options, lines) -> None:
    lines[:] = rewrite(lines)


def setup(app):
    app.connect("autodoc-process-docstring", _process)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
