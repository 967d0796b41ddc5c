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
"""

from __future__ import annotations

import ast
from collections.abc import Iterable

__all__ = ["find_forbidden_uses"]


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
    def __init__(self, forbidden: Iterable[str]) -> None:
        self.forbidden = set(forbidden)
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
        return hits, names


def find_forbidden_uses(source: str, functions: Iterable[str],
                        forbidden: Iterable[str]) -> dict[str, list[str]]:
    """Which of ``functions`` use one of the ``forbidden`` navbook names.

    Parameters
    ----------
    source : str
        The student module's source text.
    functions : iterable of str
        The graded function names.
    forbidden : iterable of str
        Qualified navbook names, e.g. ``"navbook.geometry.compound"``.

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
    sc = _Scanner(forbidden)
    sc.local_defs = {n.name for n in tree.body
                     if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            sc.add_import(node)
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
            for a in node.names:
                bound = (a.asname or a.name).split(".")[0]
                q = sc.aliases.get(bound)
                if q is not None:
                    h = sc._hits(q)
                    if h:
                        direct.setdefault(bound, set()).add(h)
    out: dict[str, list[str]] = {}
    for fn in functions:
        seen: set[str] = set()
        todo = [fn]
        found: set[str] = set()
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
