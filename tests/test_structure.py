"""The shape of the code base, checked by reading its source (AST), not by importing it.

* **No import cycle** between the installed modules. ``agents/`` and ``baselines/`` are
  mapped to the names they install as (``uav_attitude_env.agents…``,
  ``uav_attitude_env.baselines…``, pyproject's ``package-dir``). Every ``import`` and
  ``from … import`` statement is an edge, at module level *and* inside functions (the lazy
  imports that break a cycle at import time but not in the design); only imports under
  ``if TYPE_CHECKING:`` are left out, since they never run. ``from pkg import name`` is an
  edge to ``pkg.name`` when that is a module, else to ``pkg``. The implicit import of a
  parent package's ``__init__`` is not counted as an edge. Plug-ins named by
  ``"module:attribute"`` strings (entry points, :data:`agents.constants.TRAINERS`) are
  data, not imports.
* **No private attribute read across modules**: ``obj._x`` where ``obj`` is not
  ``self``/``cls`` is allowed only when ``_x`` is defined in the same module (an attribute
  set on ``self``, a class attribute, method or module-level name), so one class does not
  reach into another module's internals.
* **No file over 600 lines** in the package, the tools and the tests.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: source folder → installed package name (pyproject.toml [tool.setuptools.package-dir])
PACKAGES = {"uav_attitude_env": "uav_attitude_env", "agents": "uav_attitude_env.agents",
            "baselines": "uav_attitude_env.baselines"}
#: private names of other libraries that are read on purpose, each with the reason
FOREIGN_PRIVATE = {
    "os._exit": "the standard library's exit without cleanup (a forked worker's end)",
    "policy._predict": "stable-baselines3's BasePolicy._predict: the deterministic action as "
                       "a tensor with gradients, which behaviour cloning fits (predict() "
                       "returns numpy)",
}
MAX_LINES = 600
#: files allowed over MAX_LINES, each with the reason (none)
LONG_FILE_EXCEPTIONS: dict[str, str] = {}


def _modules() -> dict[str, Path]:
    """``{installed module name: source file}`` of every module of the three packages."""
    out = {}
    for folder, pkg in PACKAGES.items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            rel = f.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out[".".join([pkg, *parts])] = f
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree`` outside ``if TYPE_CHECKING:`` blocks."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for c in child.orelse:
                    visit_stmt(c)
                continue
            visit_stmt(child)

    def visit_stmt(child: ast.AST) -> None:
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            found.append(child)
        visit(child)

    visit(tree)
    return found


def import_graph() -> dict[str, set[str]]:
    """``{module: {internal modules it imports}}`` (module docstring for what counts)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = mod.split(".")
                    anchor = anchor if is_pkg else anchor[:-1]
                    anchor = anchor[:len(anchor) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                           for a in node.names]
            for t in targets:
                while t and t not in mods:  # import a.b.c of a module a.b's attribute
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_scan_sees_lazy_imports_and_the_remapped_packages():
    g = import_graph()
    # a function-level import (agents/cli.py imports train inside its handler)
    assert "uav_attitude_env.agents.train" in g["uav_attitude_env.agents.cli"]
    # a module-level import into the remapped baselines package
    assert "uav_attitude_env.baselines.kernels" in g["uav_attitude_env.baselines.common"]
    # a cycle is found when one is there
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    cycles = _cycles(import_graph())
    assert not cycles, "import cycles (module groups that import each other): " + "; ".join(
        " ↔ ".join(c) for c in cycles)


def _defined_private_names(tree: ast.AST) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
    return {n for n in names if n.startswith("_")}


def private_reads() -> list[str]:
    """``file:line obj._x`` for each private attribute of another module that is read."""
    files = [f for m, f in _modules().items()] + sorted((ROOT / "tools").glob("*.py"))
    bad = []
    for f in files:
        tree = ast.parse(f.read_text(encoding="utf-8"))
        own = _defined_private_names(tree)
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue
            if node.attr in own or ast.unparse(node) in FOREIGN_PRIVATE:
                continue
            bad.append(f"{f.relative_to(ROOT)}:{node.lineno} {ast.unparse(node)}")
    return bad


def test_no_private_attribute_read_across_modules():
    bad = private_reads()
    assert not bad, "private attributes of other modules: " + ", ".join(bad)


def test_no_file_over_600_lines():
    files = [f for m, f in _modules().items()]
    files += sorted((ROOT / "tools").glob("*.py")) + sorted((ROOT / "tests").glob("*.py"))
    long = {str(f.relative_to(ROOT)): n for f in files
            if (n := len(f.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert set(long) <= set(LONG_FILE_EXCEPTIONS), f"files over {MAX_LINES} lines: {long}"


def test_release_02_parallel_names_still_import_with_a_warning():
    """``run_tasks``/``TaskError`` were renamed ``run_jobs``/``JobError`` ("task" is the
    observation/reward spec); the old names are the same objects, with a warning."""
    import uav_attitude_env.parallel as par

    with pytest.warns(DeprecationWarning, match="run_tasks is renamed run_jobs"):
        assert par.run_tasks is par.run_jobs
    with pytest.warns(DeprecationWarning, match="TaskError is renamed JobError"):
        assert par.TaskError is par.JobError
    with pytest.raises(AttributeError, match="no attribute 'run_task'"):
        par.run_task  # noqa: B018


def test_release_02_reward_term_names_still_work_with_a_warning():
    """``BatchStep.cost``/``reward_info()`` were renamed ``terms``/``term_info()`` (one
    name for the per-step reward-term values; "cost" is the score's J)."""
    from uav_attitude_env.batched import BatchedCoopAttitude

    env = BatchedCoopAttitude("paper2022", 2, horizon=0.03)
    env.reset(seed=0)
    r = env.step(np.zeros((2, 4, 3)))
    with pytest.warns(DeprecationWarning, match="BatchStep.cost is renamed terms"):
        assert r.cost is r.terms
    with pytest.warns(DeprecationWarning, match=r"reward_info\(\) is renamed term_info\(\)"):
        old = r.reward_info()
    new = r.term_info()
    assert old.keys() == new.keys() and all(np.array_equal(old[k], new[k]) for k in new)
    col = [t.name for t in r.task.step_terms].index("attitude")
    assert new["reward/attitude"].shape == (2, 4)
    assert np.array_equal(new["reward/attitude"], r.terms[..., col])
