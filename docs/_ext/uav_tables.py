"""Sphinx extension: the environment tables, generated from the task definition.

At ``builder-inited`` it writes ``docs/_generated/tables.md`` from
:func:`uav_attitude_env.task.markdown_tables` (observation layout, reward terms), the
scenario table and the entries of suite v1, so the manual cannot drift from the code;
``tables.md`` includes it.
"""

from __future__ import annotations

from pathlib import Path


def _md_escape(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def tables_markdown() -> str:
    """The generated Markdown."""
    import uav_attitude_env
    from uav_attitude_env.scenario import make_scenario
    from uav_attitude_env.suites import SUITE_V1
    from uav_attitude_env.task import markdown_tables

    t = markdown_tables()
    out = ["## Observations (per follower, float32)", "", t["observation"], "",
           "## Reward terms", "", t["reward"], "", "## Scenarios", "",
           "| name | followers | control dt [s] | horizon [s] | torque limit [N·m] |",
           "|---|---|---|---|---|"]
    for name in uav_attitude_env.list_scenarios():
        s = make_scenario(name)
        lim = ", ".join(f"{x:g}" for x in s.torque_limit)
        out.append(f"| `{name}` | {s.num_followers} | {s.control_dt:g} | {s.horizon:g} | {lim} |")
    out += ["", f"## Suite {SUITE_V1.name} entries", "",
            "| entry | scenario | core | expert | description |", "|---|---|---|---|---|"]
    for e in SUITE_V1.entries:
        out.append(f"| `{e.name}` | `{e.scenario}` | {'yes' if e.core else 'no'} | "
                   f"`{e.expert}` | {_md_escape(e.description)} |")
    return "\n".join(out) + "\n"


def _write(app) -> None:
    gen = Path(app.srcdir) / "_generated"
    gen.mkdir(exist_ok=True)
    text = tables_markdown()
    p = gen / "tables.md"
    if not p.exists() or p.read_text() != text:  # unchanged: keep Sphinx's cache valid
        p.write_text(text)


def setup(app):
    app.connect("builder-inited", _write)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
