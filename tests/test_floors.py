"""The floors of navbook (issue 14, item 1): imports point down only.

Every module of the package is parsed with :mod:`ast` (nothing is imported) and every
``import`` statement in it is checked -- at module level, inside functions and classes,
under ``if TYPE_CHECKING:``, absolute and relative. A module may import modules of its
own floor or of floors below, never above; imports within a floor must not form a cycle.
The one exception is a ``draw`` method reaching up to :mod:`navbook.plotting`, lazily
(inside the method). Below the top floor no module imports matplotlib, ipywidgets or
tqdm, not even lazily.

The table is :data:`FLOORS`; CONTRIBUTING.md ("Floors") shows the same table.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "navbook"

#: Bottom to top. A module's floor is that of its first name below ``navbook``
#: (``navbook.io.setup`` is on the floor of ``io``); the package itself (its
#: ``__init__``, the facade of ``import navbook``) and ``__main__`` are on the top floor.
FLOORS: list[tuple[str, ...]] = [
    ("geometry", "stats", "registry"),
    ("io",),
    ("datasets", "fetch", "robots", "features"),
    ("map", "extraction", "conformance"),
    ("slam", "association", "management", "fej", "localization", "ukf", "mcl", "sim",
     "graphslam", "fastslam", "consistency"),
    ("plotting", "widgets", "gallery", "cli", "grading", "exercises", "__main__", ""),
]
TOP = len(FLOORS) - 1
#: Third-party packages only the top floor may import.
TOP_ONLY = ("matplotlib", "ipywidgets", "tqdm")
#: The allowed upward reference: a ``draw`` function importing this module.
DRAW_TARGET = "navbook.plotting"


def floor_of(module: str) -> int:
    """The floor of a navbook module (``"navbook.io.setup"`` -> 1)."""
    parts = module.split(".")
    assert parts[0] == "navbook", module
    head = parts[1] if len(parts) > 1 else ""
    for i, names in enumerate(FLOORS):
        if head in names:
            return i
    raise AssertionError(f"module {module} has no floor: add it to FLOORS (and to the "
                         "table in CONTRIBUTING.md)")


def _module_name(path: Path) -> tuple[str, bool]:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    is_pkg = parts[-1] == "__init__"
    if is_pkg:
        parts = parts[:-1]
    return ".".join(parts), is_pkg


MODULES: dict[str, Path] = {}
PACKAGES: set[str] = set()
for _p in sorted(PACKAGE.rglob("*.py")):
    _name, _is_pkg = _module_name(_p)
    MODULES[_name] = _p
    if _is_pkg:
        PACKAGES.add(_name)


@dataclass(frozen=True)
class Import:
    module: str          # the importing module
    target: str          # what it imports (a navbook module, or a top-level package name)
    line: int
    function: str | None  # the innermost enclosing function, None at module level


def _resolve_from(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if module in PACKAGES else module.split(".")[:-1]
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(module: str) -> list[Import]:
    """Every import statement of ``module`` (module and function level)."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"), str(MODULES[module]))
    out: list[Import] = []

    def visit(node: ast.AST, function: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, child.name)
                continue
            if isinstance(child, ast.Import):
                for a in child.names:
                    out.append(Import(module, a.name, child.lineno, function))
            elif isinstance(child, ast.ImportFrom):
                base = _resolve_from(module, child)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    # `from navbook import io` imports the module navbook.io
                    target = sub if sub in MODULES else base
                    out.append(Import(module, target, child.lineno, function))
            visit(child, function)

    visit(tree, None)
    return out


ALL_IMPORTS = [imp for m in MODULES for imp in imports_of(m)]


def _navbook_target(target: str) -> str | None:
    """The navbook module an import names (``navbook.io.errors``), or None."""
    if target != "navbook" and not target.startswith("navbook."):
        return None
    while target not in MODULES:   # `import navbook.io.errors.X`: an attribute path
        target = target.rsplit(".", 1)[0]
    return target


def _where(imp: Import) -> str:
    at = f"in {imp.function}()" if imp.function else "at module level"
    return f"{MODULES[imp.module].relative_to(PACKAGE.parent)}:{imp.line} ({at})"


def test_every_module_has_a_floor():
    for m in MODULES:
        floor_of(m)


def test_the_parser_sees_function_level_and_relative_imports():
    """The checker itself: a lazy import inside a method and a relative one are found."""
    src = ("from . import geometry\n"
           "class A:\n"
           "    def draw(self):\n"
           "        from navbook.plotting import draw_map\n"
           "        import matplotlib.pyplot as plt\n")
    tree = ast.parse(src)
    froms = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert _resolve_from("navbook.features", froms[0]) == "navbook"
    assert _resolve_from("navbook.io.setup", ast.parse("from ..stats import x").body[0]) \
        == "navbook.stats"
    assert _resolve_from("navbook.io", ast.parse("from .data import x").body[0]) \
        == "navbook.io.data"
    # the real modules: function-level imports are collected with their function
    lazy = [i for i in ALL_IMPORTS if i.function is not None]
    assert lazy, "no function-level import found: the walker is broken"
    assert any(i.module == "navbook.features" and i.function == "draw"
               and i.target == DRAW_TARGET for i in ALL_IMPORTS)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module):
    here = floor_of(module)
    bad = []
    for imp in imports_of(module):
        target = _navbook_target(imp.target)
        if target is None:
            continue
        there = floor_of(target)
        if there <= here:
            continue
        if imp.function == "draw" and target == DRAW_TARGET:
            continue     # the one allowed upward reference: a draw() convenience method
        bad.append(f"{_where(imp)} imports {target} (floor {there}) from floor {here}")
    assert not bad, "upward imports:\n" + "\n".join(bad)


@pytest.mark.parametrize("module", sorted(m for m in MODULES if floor_of(m) < TOP))
def test_no_plotting_libraries_below_the_top_floor(module):
    bad = [f"{_where(i)} imports {i.target}" for i in imports_of(module)
           if i.target.split(".")[0] in TOP_ONLY]
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    """Imports within a floor form no cycle (a cycle across floors is an upward import).
    The package ``navbook`` itself is left out: importing any submodule runs it first."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for imp in ALL_IMPORTS:
        t = _navbook_target(imp.target)
        if t is None or t == imp.module or t == "navbook" or imp.module == "navbook":
            continue
        if imp.function == "draw" and t == DRAW_TARGET:
            continue
        if imp.module.startswith(t + "."):    # a module importing its own package
            continue
        graph[imp.module].add(t)
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    assert not cycles, f"import cycles: {cycles}"


def test_floor_table_is_documented():
    text = (PACKAGE.parent / "CONTRIBUTING.md").read_text(encoding="utf-8")
    assert "## Floors" in text
    section = text.split("## Floors", 1)[1].split("\n## ", 1)[0]
    for names in FLOORS:
        for name in names:
            if name and name != "__main__":
                assert f"`{name}`" in section, f"{name} missing from CONTRIBUTING's floors"
