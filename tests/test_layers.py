"""The package's layers point one way (issue 28): no module imports, directly or through others,
a module that imports it back; the numerical layers never import the ones above them.

The imports are read from the source (``ast``), every ``import`` and ``from ... import`` in a
module, those inside functions included: a lazy import inside a function is still a dependency,
and a circle closed by one is still a circle. ``from . import x`` counts as importing the
submodule ``x`` when ``x`` is one; importing a package counts as importing its ``__init__``.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mftg_cli"


def _modules() -> dict[str, Path]:
    mods: dict[str, Path] = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = list(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


@functools.cache
def package_graph() -> dict[str, set[str]]:
    """:func:`import_graph` of the package, read once per test process (every test here reads
    the same files)."""
    return import_graph()


def import_graph(mods: dict[str, Path] | None = None) -> dict[str, set[str]]:
    """``{module: the package's modules it imports}``."""
    mods = _modules() if mods is None else mods
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        pkg = m if p.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join([*base, *([node.module] if node.module else [])])
                else:
                    mod = node.module or ""
                targets = [mod, *(f"{mod}.{a.name}" for a in node.names)]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for t in targets:
                if t in mods and t != m:
                    graph[m].add(t)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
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
            visit(v)
    return out


def test_the_finder_sees_a_circle() -> None:
    """A circle of three, closed by a lazy import, is found; a chain is not a circle."""
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_reader_sees_lazy_and_relative_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "mftg_cli"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "one.py").write_text("def f():\n    from .two import g\n")
    (pkg / "sub" / "two.py").write_text("from . import one\nfrom ..sub import three\n")
    (pkg / "sub" / "three.py").write_text("import mftg_cli.sub.one\n")
    mods = {
        "mftg_cli": pkg / "__init__.py", "mftg_cli.sub": pkg / "sub" / "__init__.py",
        "mftg_cli.sub.one": pkg / "sub" / "one.py", "mftg_cli.sub.two": pkg / "sub" / "two.py",
        "mftg_cli.sub.three": pkg / "sub" / "three.py",
    }  # fmt: skip
    g = import_graph(mods)
    assert g["mftg_cli.sub.one"] == {"mftg_cli.sub.two"}
    assert g["mftg_cli.sub.two"] == {"mftg_cli.sub", "mftg_cli.sub.one", "mftg_cli.sub.three"}
    assert cycles(g) == [["mftg_cli.sub.one", "mftg_cli.sub.three", "mftg_cli.sub.two"]]


def test_no_import_cycles() -> None:
    found = cycles(package_graph())
    assert not found, "import circles: " + "; ".join(" <-> ".join(c) for c in found)


#: each numerical layer and the layers it must never import (the ones above it)
NEVER = {
    "mftg_cli.game": ("mftg_cli.coordinator", "mftg_cli.finite", "mftg_cli.runtime",
                      "mftg_cli.plots", "mftg_cli.cli", "mftg_cli.api"),
    "mftg_cli.coordinator": ("mftg_cli.finite", "mftg_cli.runtime", "mftg_cli.plots",
                             "mftg_cli.cli", "mftg_cli.api"),
    "mftg_cli.finite": ("mftg_cli.runtime", "mftg_cli.plots", "mftg_cli.cli", "mftg_cli.api"),
    "mftg_cli.certificates": ("mftg_cli.runtime", "mftg_cli.plots", "mftg_cli.cli",
                              "mftg_cli.api"),
    # a learned solver beside coordinator/: the game in, networks out (numpy to play them)
    "mftg_cli.learned": ("mftg_cli.coordinator", "mftg_cli.finite", "mftg_cli.certificates",
                         "mftg_cli.linear_quadratic", "mftg_cli.runtime", "mftg_cli.plots",
                         "mftg_cli.cli", "mftg_cli.api"),
}  # fmt: skip


@pytest.mark.parametrize("layer", sorted(NEVER))
def test_layers_point_down(layer: str) -> None:
    graph = package_graph()
    bad = sorted(
        f"{m} imports {t}"
        for m, ts in graph.items()
        if m == layer or m.startswith(layer + ".")
        for t in ts
        if any(t == up or t.startswith(up + ".") for up in NEVER[layer])
    )
    assert not bad, "; ".join(bad)
