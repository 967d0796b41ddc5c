"""Static detection of submissions that call the navbook function they should write.

The student module's AST is scanned (never executed): imports of ``navbook`` and its
submodules are followed through aliases (``import navbook.geometry as g``, ``from
navbook.geometry import compound as c``, ``from navbook import *``, module-level
assignments ``_c = g.compound``), and every name or attribute chain that resolves to a
forbidden qualified name is attributed to the module-level function that contains it.
Calls between the module's own functions are followed, so hiding the call in a helper
does not help. Dynamic tricks (``importlib.import_module`` with a computed name,
``getattr`` with a string) find nothing at run time: the sandboxed worker holds no
navbook beyond the modules an exercise allows (:mod:`navbook.grading.sandbox`).

A submission may also *carry* navbook's implementation instead of importing it. Every
staged file is scanned (:func:`module_uses`), and a helper module's findings count for
the exercise functions that import it (``modules=``). Copies are recognised by the shape
of their syntax tree (:func:`fingerprint`: docstrings, annotations and every local name
normalised away) against the forbidden navbook functions (:func:`navbook_fingerprints`);
and code built from data at run time (``exec``, ``eval``, ``compile``, ``marshal``,
``zipimport``), the way an encoded copy would be unpacked, is flagged as well.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterable
from pathlib import Path

__all__ = ["find_forbidden_uses", "module_uses", "module_references", "fingerprint",
           "navbook_fingerprints", "DYNAMIC_CODE"]

# what unpacks code carried as data: never needed to write an exercise
DYNAMIC_CODE = {"exec": "the builtin exec", "eval": "the builtin eval", "compile": "compile()",
                "marshal": "marshal (compiled code)", "zipimport": "zipimport"}
MIN_FINGERPRINT_NODES = 25  # smaller functions are too plain to call a copy


class _Normalise(ast.NodeTransformer):
    """Local names numbered in order of appearance; docstrings, annotations and the text of
    string constants gone."""

    def __init__(self) -> None:
        self.names: dict[str, str] = {}

    def _n(self, name: str) -> str:
        return self.names.setdefault(name, f"v{len(self.names)}")

    def visit_Name(self, node: ast.Name) -> ast.AST:
        return ast.copy_location(ast.Name(id=self._n(node.id), ctx=node.ctx), node)

    def visit_Constant(self, node: ast.Constant) -> ast.AST:
        if isinstance(node.value, str):  # messages name the variables
            return ast.copy_location(ast.Constant(value=""), node)
        return node

    def visit_arg(self, node: ast.arg) -> ast.AST:
        return ast.copy_location(ast.arg(arg=self._n(node.arg), annotation=None), node)

    def _body(self, node: ast.AST) -> ast.AST:
        body = getattr(node, "body", [])
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]  # type: ignore[attr-defined]
        return node

    def visit_FunctionDef(self, node: ast.FunctionDef) -> ast.AST:
        node = self._body(node)  # type: ignore[assignment]
        node.name = "f"
        node.returns = None
        node.decorator_list = []
        self.generic_visit(node)
        return node

    visit_AsyncFunctionDef = visit_FunctionDef  # type: ignore[assignment]

    def visit_AnnAssign(self, node: ast.AnnAssign) -> ast.AST:
        if node.value is None:
            return ast.Pass()
        return self.visit(ast.Assign(targets=[node.target], value=node.value, lineno=0))


def fingerprint(node: ast.AST) -> str | None:
    """The shape of function ``node``: equal for copies that differ in names, docstrings,
    annotations or layout; ``None`` for a function too small to tell."""
    import copy

    if sum(1 for _ in ast.walk(node)) < MIN_FINGERPRINT_NODES:
        return None
    tree = _Normalise().visit(copy.deepcopy(node))
    return ast.dump(tree, annotate_fields=False, include_attributes=False)


@functools.lru_cache(maxsize=256)
def _navbook_fingerprint(qualified: str) -> str | None:
    import navbook

    parts = qualified.split(".")
    if parts[0] != "navbook":
        return None
    pkg = Path(navbook.__file__).resolve().parent
    for cut in range(len(parts) - 1, 1, -1):
        rel = Path(*parts[1:cut])
        for f in (pkg / rel.with_suffix(".py"), pkg / rel / "__init__.py"):
            if not f.is_file():
                continue
            node: ast.AST | None = ast.parse(f.read_text(encoding="utf-8"))
            for name in parts[cut:]:
                node = next((n for n in getattr(node, "body", [])
                             if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef
                                           | ast.ClassDef) and n.name == name), None)
                if node is None:
                    break
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                return fingerprint(node)
            return None
    return None


def navbook_fingerprints(forbidden: Iterable[str]) -> dict[str, str]:
    """``{fingerprint: qualified name}`` of the forbidden navbook functions (read from
    navbook's source on the trusted side)."""
    out: dict[str, str] = {}
    for q in forbidden:
        fp = _navbook_fingerprint(q)
        if fp is not None:
            out.setdefault(fp, q)
    return out


def _dotted(node: ast.AST) -> str | None:
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


class _Scanner:
    def __init__(self, forbidden: Iterable[str], modules: dict[str, set[str]] | None = None,
                 fingerprints: dict[str, str] | None = None) -> None:
        self.forbidden = set(forbidden)
        self.modules = modules or {}
        self.fingerprints = fingerprints or {}
        # short names forbidden in a navbook module: "navbook.geometry" -> {"compound"}
        self.aliases: dict[str, str] = {}
        self.star: list[str] = []
        self.local_defs: set[str] = set()

    def _resolve(self, dotted: str) -> str | None:
        head, _, rest = dotted.partition(".")
        if head in self.aliases:
            q = self.aliases[head] + ("." + rest if rest else "")
        elif self.star and head not in self.local_defs:
            q = None
            for mod in self.star:
                cand = f"{mod}.{dotted}"
                if self._hits(cand):
                    q = cand
                    break
            if q is None:
                return None
        else:
            return None
        return q

    def _hits(self, qualified: str) -> str | None:
        """The forbidden name ``qualified`` is, contains, or re-exports, if any."""
        for f in self.forbidden:
            if qualified == f or qualified.startswith(f + "."):
                return f
            # navbook re-exports some names at the top level: navbook.compound
            mod, _, name = f.rpartition(".")
            if qualified == f"navbook.{name}" and mod.startswith("navbook"):
                return f
            # a class method through the class: navbook.features.PointFeature.integrate
        return None

    def add_import(self, node: ast.Import | ast.ImportFrom) -> None:
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] != "navbook":
                    continue
                if a.asname:
                    self.aliases[a.asname] = a.name
                else:
                    self.aliases["navbook"] = "navbook"
        else:
            mod = node.module or ""
            if node.level or mod.split(".")[0] != "navbook":
                return
            for a in node.names:
                if a.name == "*":
                    self.star.append(mod)
                else:
                    self.aliases[a.asname or a.name] = f"{mod}.{a.name}"

    def uses(self, tree: ast.AST) -> tuple[set[str], set[str]]:
        """Forbidden names and plain names (possible local helpers) used inside ``tree``."""
        hits: set[str] = set()
        names: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and self.fingerprints:
                q = self.fingerprints.get(fingerprint(node) or "")
                if q:
                    hits.add(f"a copy of {q}")
            if isinstance(node, ast.Import | ast.ImportFrom):
                for mod in _imported(node):
                    if mod in DYNAMIC_CODE:
                        hits.add(DYNAMIC_CODE[mod])
                    hits.update(self.modules.get(mod, ()))
            if isinstance(node, ast.Name) and node.id in DYNAMIC_CODE and \
                    node.id not in self.local_defs:
                hits.add(DYNAMIC_CODE[node.id])
            if isinstance(node, ast.Attribute | ast.Name):
                d = _dotted(node)
                if d is None:
                    continue
                if isinstance(node, ast.Name):
                    names.add(node.id)
                q = self._resolve(d)
                if q is not None:
                    h = self._hits(q)
                    if h:
                        hits.add(h)
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                # "navbook.geometry" handed to importlib / __import__
                if node.value.startswith("navbook"):
                    h = self._hits(node.value)
                    if h:
                        hits.add(h)
                # a helper module that carries the oracle, named in a string
                if node.value in self.modules:
                    hits.update(self.modules[node.value])
        return hits, names


def _imported(node: ast.Import | ast.ImportFrom) -> set[str]:
    """Every module name an import may bind or load: each dotted part, and the names of
    ``from m import a`` (``a`` may be a module of package ``m``)."""
    out: set[str] = set()
    if isinstance(node, ast.Import):
        for a in node.names:
            out.update(a.name.split("."))
    else:
        if node.module:
            out.update(node.module.split("."))
        out.update(a.name for a in node.names)
    return out


def module_references(source: str) -> set[str]:
    """Every name, attribute and string constant in ``source``: which helper modules it may
    import (a syntax error: none)."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set()
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            out |= _imported(node)
        elif isinstance(node, ast.Name):
            out.add(node.id)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.add(node.value)
    return out


def module_uses(source: str, forbidden: Iterable[str], *,
                fingerprints: dict[str, str] | None = None) -> set[str]:
    """What a staged helper module carries or uses anywhere (module level included): the
    forbidden names it reaches, the copies of forbidden functions it holds, and code built
    from data. A syntax error returns nothing (importing it fails anyway)."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set()
    sc = _Scanner(forbidden, fingerprints=fingerprints)
    sc.local_defs = {n.name for n in tree.body
                     if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            sc.add_import(node)
    hits, _ = sc.uses(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            for a in node.names:
                q = sc.aliases.get((a.asname or a.name).split(".")[0])
                h = sc._hits(q) if q else None
                if h:
                    hits.add(h)
    return hits


def find_forbidden_uses(source: str, functions: Iterable[str],
                        forbidden: Iterable[str], *,
                        modules: dict[str, set[str]] | None = None,
                        fingerprints: dict[str, str] | None = None) -> dict[str, list[str]]:
    """Which of ``functions`` use one of the ``forbidden`` navbook names.

    Parameters
    ----------
    source : str
        The student module's source text.
    functions : iterable of str
        The graded function names.
    forbidden : iterable of str
        Qualified navbook names, e.g. ``"navbook.geometry.compound"``.
    modules : dict, optional
        ``{helper module name: what it carries}`` (:func:`module_uses` of the submission's
        other files): a function that imports, or names, such a helper inherits it.
    fingerprints : dict, optional
        :func:`navbook_fingerprints` of ``forbidden``: a function that is, or contains, a
        copy of one of them is flagged.

    Returns
    -------
    dict
        ``{function: [forbidden names it uses, directly or through module helpers]}``,
        only for functions that use at least one. A syntax error returns ``{}`` (the
        import of the module then fails and reports it).
    """
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return {}
    modules = {m: h for m, h in (modules or {}).items() if h}
    sc = _Scanner(forbidden, modules=modules, fingerprints=fingerprints)
    sc.local_defs = {n.name for n in tree.body
                     if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            sc.add_import(node)
    # module-level code that is not a definition (a loop that rebinds names, exec at import
    # time, a helper named in a string) counts for every function
    everywhere: set[str] = set()
    for node in tree.body:
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef
                          | ast.Assign | ast.AnnAssign | ast.Import | ast.ImportFrom):
            everywhere |= sc.uses(node)[0]
    # module-level definitions: functions, classes, and aliases by assignment
    direct: dict[str, set[str]] = {}
    calls: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            h, n = sc.uses(node)
            direct[node.name] = h
            calls[node.name] = n
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            value = node.value
            if value is None:
                continue
            h, n = sc.uses(value)
            for t in targets:
                for tn in ast.walk(t):
                    if isinstance(tn, ast.Name):
                        direct.setdefault(tn.id, set()).update(h)
                        calls.setdefault(tn.id, set()).update(n)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            carried = sc.uses(node)[0]  # a helper module that carries the oracle
            for a in node.names:
                bound = (a.asname or a.name).split(".")[0]
                if carried:
                    direct.setdefault(bound, set()).update(carried)
                q = sc.aliases.get(bound)
                if q is not None:
                    h = sc._hits(q)
                    if h:
                        direct.setdefault(bound, set()).add(h)
    out: dict[str, list[str]] = {}
    for fn in functions:
        seen: set[str] = set()
        todo = [fn]
        found: set[str] = set(everywhere)
        while todo:
            cur = todo.pop()
            if cur in seen:
                continue
            seen.add(cur)
            found |= direct.get(cur, set())
            todo.extend(c for c in calls.get(cur, ()) if c in direct or c in calls)
        if found:
            out[fn] = sorted(found)
    return out
