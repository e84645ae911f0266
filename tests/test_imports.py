"""No import circles among sphkit's modules.

The imports are read from the source with :mod:`ast` (nothing is imported):
an edge ``a -> b`` for every ``import``/``from ... import`` of a sphkit
module in ``a``, marked *lazy* when it sits inside a function (run only when
the function is called) and *module-level* otherwise (``if TYPE_CHECKING:``
blocks are skipped: they never run). An import of an ancestor package (``from
. import __version__``) is not an edge: a package is always initialised
before its submodules.

A circle through module-level imports breaks at import time; one through
lazy imports works but ties two rooms into one (``cli`` <-> ``studies`` was
one). Both are refused; the lazy imports are listed separately in the
failure message.
"""
from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import sphkit

ROOT = Path(sphkit.__file__).parent

#: circles known and being removed elsewhere; each entry must still be a circle
#: (delete it once it is gone: the test below says so)
KNOWN: set[frozenset] = set()


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path, known: set[str]):
    """``[(target, lazy, line)]``: the sphkit modules ``name`` imports."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    out = []

    def resolve(node: ast.ImportFrom) -> list[str]:
        if node.level:
            base = package.split(".")
            base = base[:len(base) - (node.level - 1)]
            mod = ".".join(base + ([node.module] if node.module else []))
        else:
            mod = node.module or ""
        targets = []
        for alias in node.names:
            sub = f"{mod}.{alias.name}"
            targets.append(sub if sub in known else mod)
        return targets

    def visit(node, lazy):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for c in child.orelse:
                    visit_one(c, lazy)
                continue
            visit_one(child, lazy)

    def visit_one(child, lazy):
        if isinstance(child, ast.Import):
            for alias in child.names:
                out.append((alias.name, lazy, child.lineno))
        elif isinstance(child, ast.ImportFrom):
            for t in resolve(child):
                out.append((t, lazy, child.lineno))
        else:
            inner = lazy or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                               ast.Lambda))
            visit(child, inner)

    visit(ast.parse(path.read_text(), str(path)), False)
    edges = []
    for target, lazy, line in out:
        while target and target not in known:
            target = target.rpartition(".")[0]     # sphkit.io.atomic.write_json -> module
        if not target or target == name or name.startswith(target + "."):
            continue                                # outside sphkit, itself, or an ancestor
        edges.append((target, lazy, line))
    return edges


def import_graph():
    """``{module: {target: (lazy, line)}}`` (module-level wins over lazy)."""
    mods = _modules()
    known = set(mods)
    graph = {}
    for name, path in mods.items():
        g = graph.setdefault(name, {})
        for target, lazy, line in _imports(name, path, known):
            if target not in g or (g[target][0] and not lazy):
                g[target] = (lazy, line)
    return graph


def circles(graph, lazy_too: bool):
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def succ(v):
        return [w for w, (lazy, _) in graph.get(v, {}).items() if lazy_too or not lazy]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in succ(v):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def _describe(graph, comp) -> str:
    lines = []
    for a in sorted(comp):
        for b, (lazy, line) in sorted(graph[a].items()):
            if b in comp:
                lines.append(f"  {a}:{line} -> {b}" + (" (lazy, inside a function)"
                                                       if lazy else ""))
    return "\n".join(lines)


def test_every_module_imports():
    """Every sphkit module imports on its own (a module-level circle would fail here)."""
    for name in _modules():
        importlib.import_module(name)


def test_no_module_level_import_circle():
    graph = import_graph()
    found = circles(graph, lazy_too=False)
    assert not found, "module-level import circles:\n" + "\n\n".join(
        _describe(graph, c) for c in found)


def test_no_import_circle_through_lazy_imports():
    graph = import_graph()
    found = [c for c in circles(graph, lazy_too=True) if c not in KNOWN]
    assert not found, "import circles (lazy imports inside functions included):\n" + \
        "\n\n".join(_describe(graph, c) for c in found)


def test_known_circles_are_still_there():
    """A KNOWN entry that is no longer a circle is stale: delete it."""
    found = set(circles(import_graph(), lazy_too=True))
    stale = [sorted(k) for k in KNOWN if k not in found]
    assert not stale, f"no longer circles, delete from KNOWN: {stale}"


def test_the_graph_sees_a_lazy_circle(tmp_path, monkeypatch):
    """The reader finds a circle made only of imports inside functions."""
    graph = {"p.a": {"p.b": (True, 3)}, "p.b": {"p.a": (True, 7)}, "p.c": {"p.a": (False, 1)}}
    assert circles(graph, lazy_too=True) == [frozenset({"p.a", "p.b"})]
    assert circles(graph, lazy_too=False) == []


@pytest.mark.parametrize("source, lazy", [("from .b import x\n", False),
                                          ("def f():\n    from .b import x\n", True)])
def test_reader_marks_lazy_imports(source, lazy, tmp_path):
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "a.py").write_text(source)
    (pkg / "b.py").write_text("x = 1\n")
    edges = _imports("sphkit.a", pkg / "a.py", {"sphkit.a", "sphkit.b"})
    assert edges == [("sphkit.b", lazy, source.count("\n"))]
