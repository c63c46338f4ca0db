"""The package's import structure (issue 25, item 6): no import cycles, every module imports on
its own, and no module imports another of the package inside a function to dodge a cycle.

The graph is read from the sources with :mod:`ast`: the imports a module runs when it is
imported (module level, class bodies and ``try``/``if`` blocks included; ``if TYPE_CHECKING:``
blocks and function bodies aside). Importing ``varsph.a.b`` also runs the package
``varsph.a``: an import of a module in another subpackage is an edge to that subpackage too.

This file imports nothing of ``varsph`` at module level: run as a script (``--alone``) it is
the worker of :func:`test_every_module_imports_on_its_own`, which must start with no ``varsph``
module loaded.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
import subprocess
import sys
import traceback
import types
from collections.abc import Iterator
from pathlib import Path

import pytest

PKG = "varsph"

DEFERRED = {
    "varsph.cli": {"varsph.plotting", "varsph.validate", "varsph.bench"},
}
"""The only imports of the package's modules allowed inside functions, importer -> imported.
The command line loads the modules of its heavier commands when they run, not at start-up
(every ``varsph`` start would pay 10-20 ms for each): start-up time, not a cycle."""


# ----------------------------------------------------------------------------- the graph
def package_dir(pkg: str = PKG) -> Path:
    """The source folder of the package ``pkg``, found without importing it."""
    spec = importlib.util.find_spec(pkg)
    assert spec is not None and spec.submodule_search_locations, f"{pkg} is not installed"
    return Path(next(iter(spec.submodule_search_locations)))


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the package in folder ``root``."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = (root.name, *path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return ast.unparse(test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")


def _run_at_import(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements that run when the module is imported."""
    todo: list[ast.AST] = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            todo.extend(node.orelse)
        else:
            todo.extend(c for c in ast.iter_child_nodes(node)
                        if isinstance(c, (ast.stmt, ast.excepthandler, ast.match_case)))


def _in_functions(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """The import statements inside function bodies (``TYPE_CHECKING`` blocks aside)."""
    todo: list[tuple[ast.AST, bool]] = [(n, False) for n in tree.body]
    while todo:
        node, inside = todo.pop()
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            todo.extend((c, inside) for c in node.orelse)
            continue
        if inside and isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        inside = inside or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        todo.extend((c, inside) for c in ast.iter_child_nodes(node))


def _ancestors(name: str) -> list[str]:
    """``varsph.a.b.c`` -> ``["varsph", "varsph.a", "varsph.a.b"]``."""
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def _targets(name: str, mods: dict[str, Path], node: ast.Import | ast.ImportFrom) -> set[str]:
    """The package's modules an import statement of module ``name`` imports by name."""
    if isinstance(node, ast.Import):
        wanted = [a.name for a in node.names]
    else:
        if node.level:
            base = name if mods[name].name == "__init__.py" else name.rpartition(".")[0]
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            source = f"{base}.{node.module}" if node.module else base
        else:
            source = node.module or ""
        # ``from p import x``: the submodule p.x when there is one, else an attribute of p
        wanted = [f"{source}.{a.name}" if f"{source}.{a.name}" in mods else source for a in node.names]
    out = set()
    for target in wanted:
        if target.split(".")[0] != name.split(".")[0]:
            continue
        while target not in mods and "." in target:
            target = target.rpartition(".")[0]
        if target in mods and target != name:
            out.add(target)
    return out


def import_graph(mods: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the package's modules its import runs first.

    Besides the modules named, importing ``p.q.m`` runs the packages ``p.q`` (and ``p``) first:
    those count too, except the importer's own packages, which Python has already started.
    """
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        own = set(_ancestors(name))
        edges = set()
        for node in _run_at_import(tree):
            for target in _targets(name, mods, node):
                edges.add(target)
                edges.update(a for a in _ancestors(target) if a not in own and a != name)
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle ``[a, b, ..., a]`` through each strongly connected group of modules."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[set[str]] = []

    def visit(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    out = []
    for group in groups:  # the shortest way from the group's first module back to it
        start = min(group)
        came_from = {start: None}
        frontier = [start]
        end = None
        while frontier and end is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & group):
                    if w == start:
                        end = v
                        break
                    if w not in came_from:
                        came_from[w] = v
                        nxt.append(w)
                if end is not None:
                    break
            frontier = nxt
        path = [start]
        v = end
        while v is not None and v != start:
            path.append(v)
            v = came_from[v]
        out.append([start, *reversed(path[1:]), start])
    return out


# ----------------------------------------------------------------------------- the tests
def test_no_import_cycles() -> None:
    found = cycles(import_graph(modules(package_dir())))
    assert not found, "import cycles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_cycle_finder_names_the_cycle(tmp_path: Path) -> None:
    """The walk sees a cycle closed by ``from . import name`` (an attribute of the package) and
    one closed through a subpackage's ``__init__``, and ignores ``TYPE_CHECKING`` blocks and
    imports inside functions."""
    root = tmp_path / PKG
    (root / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "from .a import A\n",
        "_version.py": "V = 1\n",
        "a.py": "from typing import TYPE_CHECKING\nfrom . import V\nA = 1\n"
                "if TYPE_CHECKING:\n    from .b import B\n",
        "b.py": "from .sub.c import C\n\ndef f():\n    from . import a\n",
        "sub/__init__.py": "from . import d\n",
        "sub/c.py": "C = 1\n",
        "sub/d.py": "from ..b import f\n",
    }
    for rel, text in files.items():
        (root / rel).write_text(text)
    found = sorted(" -> ".join(c) for c in cycles(import_graph(modules(root))))
    # the second one closes through the package varsph.sub, which importing varsph.sub.c runs
    assert found == ["varsph -> varsph.a -> varsph", "varsph.b -> varsph.sub -> varsph.sub.d -> varsph.b"]


def test_imports_inside_functions_only_where_deferred() -> None:
    root = package_dir()
    mods = modules(root)
    hidden = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in sorted(_in_functions(tree), key=lambda n: n.lineno):
            for target in sorted(_targets(name, mods, node) - DEFERRED.get(name, set())):
                hidden.append(f"{path.relative_to(root.parent)}:{node.lineno}: {name} imports "
                              f"{target} inside a function")
    assert not hidden, "\n".join(hidden)


def _imported_alone(root: Path, out: Path) -> dict[str, str]:
    """module -> ``"ok"`` or why it failed, from :func:`_import_alone` in a new interpreter, for
    the package in folder ``root``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root.parent), env.get("PYTHONPATH")) if p)
    proc = subprocess.run([sys.executable, __file__, "--alone", root.name, str(out)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    mods = [m for m in modules(root) if not m.endswith(".__main__")]
    return {m: (out / m).read_text() if (out / m).exists() else "not tried" for m in mods}


needs_fork = pytest.mark.skipif(not hasattr(os, "fork"), reason="the worker forks (POSIX only)")


@needs_fork
def test_every_module_imports_on_its_own(tmp_path: Path) -> None:
    """Each module imports in a process where only the modules its own imports name (and
    theirs) have been loaded, so a module that imports only when another was imported first
    fails. See :func:`_import_alone` for how the processes are made."""
    bad = {m: r for m, r in _imported_alone(package_dir(), tmp_path).items() if r != "ok"}
    assert not bad, "\n\n".join(f"{m}:\n{r}" for m, r in sorted(bad.items()))


@needs_fork
def test_importing_alone_catches_a_module_that_needs_another_first(tmp_path: Path) -> None:
    """``a`` reads ``b`` through the package without importing it: it imports after the
    package's ``__init__`` (which imports ``b`` first), and only then."""
    pkg = "varsph_import_probe"
    root = tmp_path / "src" / pkg
    root.mkdir(parents=True)
    files = {"__init__.py": "from . import b\nfrom . import a\n",
             "a.py": f"import {pkg}\nX = {pkg}.b.Y\n",
             "b.py": "Y = 1\n",
             "c.py": "from .b import Y\n"}
    for rel, text in files.items():
        (root / rel).write_text(text)
    got = _imported_alone(root, tmp_path / "out")
    assert got[pkg] == got[f"{pkg}.b"] == got[f"{pkg}.c"] == "ok"
    assert "has no attribute 'b'" in got[f"{pkg}.a"]


def test_version_lives_apart() -> None:
    """``varsph.__version__`` is the one of ``varsph._version``, and pyproject.toml agrees."""
    import varsph
    from varsph._version import __version__

    assert varsph.__version__ == __version__
    pyproject = package_dir().parents[1] / "pyproject.toml"
    if not pyproject.exists():  # (not a source checkout)
        return
    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")
    project = tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]
    if "version" not in project.get("dynamic", []):
        assert project["version"] == __version__


# ----------------------------------------------------------------------------- worker
def _import_alone(pkg: str, out: Path) -> None:
    """Import every module "alone" and write ``out/<module>`` (``ok`` or the traceback).

    One fresh interpreter per module would take a minute (numba is slow to import), so the
    processes are forked: after numpy and numba are loaded (not part of the package), and with
    ``varsph`` itself replaced by an empty package (its ``__init__`` imports nearly everything,
    and is tested first, for real), a process that has imported module ``p`` forks one child
    per module ``m`` whose imports need ``p``; the child imports the rest of what ``m`` needs,
    then ``m``, and serves in turn as the parent of the modules that need ``m``. Each child thus
    starts from modules ``m`` itself (transitively) imports, and checks that importing ``m``
    loaded exactly those. ``__main__`` (it runs the command line) is left out.
    """
    import warnings

    warnings.simplefilter("ignore")  # (a warning is not a failure to import)
    if pkg == PKG:
        import numba  # noqa: F401
        import numpy  # noqa: F401

    out.mkdir(parents=True, exist_ok=True)
    root = package_dir(pkg)
    mods = {m: p for m, p in modules(root).items() if not m.endswith(".__main__")}
    graph = import_graph(mods)
    # what importing m runs: its packages (the root aside: replaced) and the modules named
    needs = {}
    for m in mods:
        seen: set[str] = set()
        todo = [a for a in _ancestors(m) if a != pkg] + sorted(graph[m])
        while todo:
            v = todo.pop()
            if v in seen or v == m or v == pkg:
                continue
            seen.add(v)
            todo.extend(a for a in _ancestors(v) if a != pkg)
            todo.extend(graph[v])
        needs[m] = seen
    order: list[str] = []  # dependencies first (cycles are another test's failure)
    placed: set[str] = set()

    def place(v: str) -> None:
        if v in placed:
            return
        placed.add(v)
        for w in sorted(graph[v]):
            place(w)
        order.append(v)

    for m in sorted(mods):
        place(m)
    # the parent of m: the module m needs that needs the most without needing m
    children: dict[str | None, list[str]] = {}
    for m in sorted(mods):
        if m == pkg:
            continue
        parents = [p for p in needs[m] if m not in needs[p]]
        parent = max(parents, key=lambda p: (len(needs[p]), p)) if parents else None
        children.setdefault(parent, []).append(m)

    def loaded() -> set[str]:
        return {k for k in sys.modules if k == pkg or k.startswith(pkg + ".")}

    def fork(m: str, setup) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # (the child)
            status = 1
            try:
                try:
                    setup()
                    importlib.import_module(m)
                    extra = loaded() - needs[m] - {m, pkg}
                    if m != pkg and extra:
                        raise AssertionError(f"importing {m} loaded {sorted(extra)} too, which its "
                                             "imports do not name")
                except BaseException:
                    (out / m).write_text(traceback.format_exc())
                else:
                    (out / m).write_text("ok")
                    for c in children.get(m, []):
                        fork(c, lambda c=c: _import_needs(c))
                    status = 0
            finally:
                os._exit(status)
        os.waitpid(pid, 0)

    def _import_needs(m: str) -> None:
        for v in order:
            if v in needs[m] and v not in sys.modules:
                importlib.import_module(v)

    fork(pkg, lambda: None)  # the package itself, for real
    stub = types.ModuleType(pkg)
    stub.__path__ = [str(root)]
    sys.modules[pkg] = stub
    for c in children.get(None, []):
        fork(c, lambda c=c: _import_needs(c))


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--alone":
        _import_alone(sys.argv[2], Path(sys.argv[3]))
    else:
        sys.exit(f"usage: python {sys.argv[0]} --alone PACKAGE DIR")
