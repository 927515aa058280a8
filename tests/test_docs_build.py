"""The documentation's generators, without building the site: the environment tables
come from the task definition, and the docstring rewriter turns this project's Markdown
tables and |x| notation into valid reStructuredText (checked with docutils itself)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
sys.path.insert(0, str(DOCS / "_ext"))


def test_environment_tables_are_the_task_definition():
    from uav_tables import tables_markdown

    import uav_attitude_env
    from uav_attitude_env.suites import SUITE_V1
    from uav_attitude_env.task import markdown_tables

    md = tables_markdown()
    for table in markdown_tables().values():
        assert table in md
    for name in uav_attitude_env.list_scenarios():
        assert f"| `{name}` |" in md
    for e in SUITE_V1.entries:
        assert f"| `{e.name}` | `{e.scenario}` |" in md


def test_docstring_rewriter_gives_valid_rst():
    docutils = pytest.importorskip("docutils.core")
    from uav_docstrings import rewrite

    doc = ["Peak |u| and |ω| are bounded; ``|x|`` stays literal.", "",
           "| a | b |", "|---|---|", "| 1 | 2 |", "",
           "A factory f(nominal=None, **overrides) and **bold** text."]
    out = rewrite(doc)
    assert "    | a | b |" in out and "::" in out
    assert "\\|u\\|" in out[0] and "``|x|``" in out[0]
    assert "\\*\\*overrides" in out[-1] and "**bold**" in out[-1]
    msgs = []
    docutils.publish_doctree("\n".join(out), settings_overrides={
        "report_level": 1, "warning_stream": type("W", (), {"write": msgs.append})()})
    assert not [m for m in msgs if "ERROR" in m or "WARNING" in m], msgs
    # the input as it is would not be valid
    msgs.clear()
    docutils.publish_doctree("\n".join(doc), settings_overrides={
        "report_level": 1, "warning_stream": type("W", (), {"write": msgs.append})()})
    assert msgs
