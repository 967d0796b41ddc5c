"""Index strings: the comma-separated MATLAB index expressions of ``params.sensorN.indexstr``.

An index string such as ``'1,2,3,4:2:floor(end/2),5:2:end'`` says which tokens of a data
line go into which field of a reading (toolbox functions ``segmentstr`` and
``readoneline``; ``spec/ALGORITHMS.md`` section 3). Tokens are numbered from 1; ``end`` is
the number of tokens on the line (label included).

Grammar of one element (no Python ``eval``; a hand-written recursive-descent parser)::

    element := expr [ ":" expr [ ":" expr ] ]          a, a:b or a:s:b (s may be negative)
    expr    := term { ("+" | "-") term }
    term    := unary { ("*" | "/") unary }
    unary   := ("+" | "-") unary | primary
    primary := NUMBER | "end" | FUNC "(" expr ")" | "(" expr ")"
    FUNC    := "floor" | "ceil" | "round" | "fix"

``round`` rounds halves away from zero and ``fix`` towards zero, as in MATLAB. An element
with a colon yields a vector field (possibly empty), any other element a scalar field.

Limits, so that no input can crash the evaluator: every number, intermediate result and
range bound must be finite (``1e400``, ``floor(1e400)``, ``end-1e400:end`` and
``end*1e300*1e300`` are errors naming the element, never an ``OverflowError``); at most
``MAX_DEPTH`` (100) nested parentheses, function calls and unary signs per element; a range
has at most 10 million elements. Ranges are checked arithmetically (their length, first,
second and last element against the line) before they are built, so any index string is
accepted or rejected in milliseconds. Numbers are ASCII digits.

Which element is what: on a *labelled* line (the sensor's ``label`` is not empty) an
element whose text is exactly ``1`` yields the reading's ``label`` and exactly ``2`` its
``time``; on an *unlabelled* line exactly ``1`` yields ``time``. Every other element yields
``data1, data2, ...`` in order of appearance. Surrounding blanks of an element are
ignored (``'1, 2, 3'`` works like ``'1,2,3'``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from navbook.io.errors import IndexStringError, excerpt

__all__ = ["IndexString", "IndexPlan", "parse_index_string", "MAX_DEPTH"]

_TOKEN = re.compile(  # ASCII only: a Unicode digit such as '٣' is not a number
    r"\s*(?:(\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?)|([A-Za-z_]\w*)|(.))",
    re.ASCII,
)
_FUNCS = {
    "floor": math.floor,
    "ceil": math.ceil,
    "fix": math.trunc,
    "round": lambda v: math.copysign(math.floor(abs(v) + 0.5), v),
}
_MAX_RANGE = 10_000_000
#: Most nested parentheses, function calls and unary signs in one index-string element.
MAX_DEPTH = 100


class _Syntax(Exception):
    pass


# --- expression trees: tuples ("num", v) | ("end",) | ("neg", a) | (op, a, b) | ("fn", f, a)


def _tokenize(text: str) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    pos = 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:  # pragma: no cover - the pattern always matches a character
            raise _Syntax(f"cannot read {text[pos:]!r}")
        pos = m.end()
        num, ident, ch = m.groups()
        if num is not None:
            v = float(num)
            if not math.isfinite(v):
                raise _Syntax(f"the number {excerpt(num, 30)} is not finite (too large for a "
                              "float)")
            out.append(("num", v))
        elif ident is not None:
            if ident == "end":
                out.append(("end", None))
            elif ident in _FUNCS:
                out.append(("fn", ident))
            else:
                raise _Syntax(f"unknown name {excerpt(ident, 30)!r} (allowed: end, floor, ceil, "
                              "round, fix)")
        elif ch in "+-*/():":
            out.append((ch, None))
        else:
            raise _Syntax(f"unexpected character {ch!r}")
    return out


class _Parser:
    def __init__(self, tokens: list[tuple[str, object]]) -> None:
        self.toks = tokens
        self.i = 0
        self.depth = 0

    def enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise _Syntax(
                f"expression nested too deeply (more than {MAX_DEPTH} levels of "
                "parentheses, function calls or signs)"
            )

    def peek(self) -> str | None:
        return self.toks[self.i][0] if self.i < len(self.toks) else None

    def take(self, kind: str | None = None) -> tuple[str, object]:
        if self.i >= len(self.toks):
            raise _Syntax("unexpected end of expression")
        tok = self.toks[self.i]
        if kind is not None and tok[0] != kind:
            raise _Syntax(f"expected {kind!r}, found {tok[0]!r}")
        self.i += 1
        return tok

    def element(self) -> tuple:
        parts = [self.expr()]
        while self.peek() == ":":
            self.take()
            parts.append(self.expr())
        if self.peek() is not None:
            raise _Syntax(f"unexpected {self.peek()!r}")
        if len(parts) > 3:
            raise _Syntax("a range has at most two colons (a:s:b)")
        return tuple(parts)

    def expr(self) -> tuple:
        # a chain a + b - c is one flat node, so that its length adds no nesting depth
        first = self.term()
        rest = []
        while self.peek() in ("+", "-"):
            op = self.take()[0]
            rest.append((op, self.term()))
        return ("chain", first, tuple(rest)) if rest else first

    def term(self) -> tuple:
        first = self.unary()
        rest = []
        while self.peek() in ("*", "/"):
            op = self.take()[0]
            rest.append((op, self.unary()))
        return ("chain", first, tuple(rest)) if rest else first

    def unary(self) -> tuple:
        if self.peek() in ("-", "+"):
            op = self.take()[0]
            self.enter()
            inner = self.unary()
            self.depth -= 1
            return ("neg", inner) if op == "-" else inner
        return self.primary()

    def primary(self) -> tuple:
        kind, value = self.take()
        if kind == "num":
            return ("num", value)
        if kind == "end":
            return ("end",)
        if kind == "fn":
            self.take("(")
            self.enter()
            inner = self.expr()
            self.take(")")
            self.depth -= 1
            return ("fn", value, inner)
        if kind == "(":
            self.enter()
            inner = self.expr()
            self.take(")")
            self.depth -= 1
            return inner
        raise _Syntax(f"unexpected {kind!r}")


def _eval(node: tuple, end: int) -> float:
    """Value of an expression tree; raises ``_Syntax`` for a non-finite result."""
    kind = node[0]
    if kind == "num":
        return node[1]
    if kind == "end":
        return float(end)
    if kind == "neg":
        return -_eval(node[1], end)
    if kind == "fn":
        return float(_FUNCS[node[1]](_eval(node[2], end)))  # the argument is finite
    v = _eval(node[1], end)
    for op, sub in node[2]:
        b = _eval(sub, end)
        if op == "+":
            v = v + b
        elif op == "-":
            v = v - b
        elif op == "*":
            v = v * b
        elif b == 0:
            raise ZeroDivisionError("division by zero")
        else:
            v = v / b
        if not math.isfinite(v):
            raise _Syntax(f"the value overflows ({v}, not a finite number)")
    return v


def _uses_end(node: tuple) -> bool:
    kind = node[0]
    if kind == "end":
        return True
    if kind == "num":
        return False
    if kind == "neg":
        return _uses_end(node[1])
    if kind == "fn":
        return _uses_end(node[2])
    return _uses_end(node[1]) or any(_uses_end(sub) for _, sub in node[2])


def _colon_count(a: float, s: float, b: float) -> int:
    """Number of elements of MATLAB's ``a:s:b`` (0 when empty), computed, not built."""
    if not (math.isfinite(a) and math.isfinite(s) and math.isfinite(b)):  # pragma: no cover
        raise _Syntax("a range bound or step is not a finite number")  # _eval rejects these
    if s == 0 or (s > 0 and a > b) or (s < 0 and a < b):
        return 0
    q = (b - a) / s * (1 + 1e-15) + 1e-10
    if not q <= _MAX_RANGE:  # also an overflow to inf, e.g. -1e300:1e-300:1e300
        raise _Syntax(f"range of {_fmt(q)} elements is too long")
    return math.floor(q) + 1


def _check_range(a: float, s: float, n: int, ntok: int) -> None:
    """Check that every element ``a + s*k`` (``k < n``) of a range is a token index of a
    line of ``ntok`` tokens -- arithmetically, without building the range: the elements
    lie between the first and the last, and they are all integers exactly when the first
    is and (for more than one) the step is."""
    if n == 0:
        return
    first, last = a, a + s * (n - 1)
    _check_index(first, ntok)
    if n > 1:
        if s != math.floor(s):
            _check_index(a + s, ntok)  # not an integer: the message names it
        _check_index(min(first, last), ntok)
        _check_index(max(first, last), ntok)


def _colon(a: float, s: float, b: float) -> NDArray[np.float64]:
    """MATLAB's ``a:s:b`` as a float array (empty when the range is empty)."""
    if not (math.isfinite(a) and math.isfinite(s) and math.isfinite(b)):  # pragma: no cover
        raise _Syntax("a range bound or step is not a finite number")  # _eval rejects these
    if s == 0 or (s > 0 and a > b) or (s < 0 and a < b):
        return np.empty(0)
    q = (b - a) / s * (1 + 1e-15) + 1e-10
    if not q <= _MAX_RANGE:  # also an overflow to inf, e.g. -1e300:1e-300:1e300
        raise _Syntax(f"range of {_fmt(q)} elements is too long")
    n = math.floor(q) + 1
    if n > _MAX_RANGE:
        raise _Syntax(f"range of {n} elements is too long")
    return a + s * np.arange(n, dtype=float)


@dataclass(frozen=True)
class _Element:
    text: str
    kind: str  # "label" | "time" | "data"
    parts: tuple  # 1 expression (scalar) or 2-3 (range a:b or a:s:b)

    @property
    def is_range(self) -> bool:
        return len(self.parts) > 1


@dataclass(frozen=True)
class IndexPlan:
    """An index string resolved for lines of one token count.

    Attributes
    ----------
    ntok : int
        Number of tokens on the line (label included), the value of ``end``.
    label : bool
        Whether the reading gets a ``label``.
    time : int
        0-based position of the timestamp among the line's *numeric* tokens.
    data : tuple of (int or ndarray)
        For each data field, the 0-based position (scalar field) or the array of
        positions (vector field, spatial downsampling applied) among the numeric tokens.
    """

    ntok: int
    label: bool
    time: int
    data: tuple


class IndexString:
    """A parsed index string (toolbox ``segmentstr`` + the index part of ``readoneline``).

    Parameters
    ----------
    text : str
        The index string, e.g. ``'1,2,4,3'``.
    labelled : bool
        Whether the sensor's lines start with a label (its ``label`` is not empty).
    source : str, optional
        Where the string comes from, for error messages, e.g. ``"setup file x.m"``.
    line : int, optional
        Line of the setup file it was read from.
    field : str, optional
        Setup field name, e.g. ``"params.sensor2.indexstr"``.

    Raises
    ------
    IndexStringError
        When an element does not parse, an index is not a positive integer, or there is
        no timestamp element (``2`` on labelled lines, ``1`` on unlabelled ones).
    """

    def __init__(
        self,
        text: str,
        labelled: bool = True,
        *,
        source: str | None = None,
        line: int | None = None,
        field: str | None = None,
    ) -> None:
        self.text = text
        self.labelled = bool(labelled)
        self._where = {"file": source, "line": line, "field": field}
        elements: list[_Element] = []
        if not isinstance(text, str) or not text.strip():
            self._fail("the index string is empty")
        for raw in text.split(","):
            t = raw.strip()
            if not t:
                self._fail(f"empty element in index string {_short(text)}")
            try:
                parts = _Parser(_tokenize(t)).element()
            except _Syntax as e:
                self._fail(f"index string {_short(text)}, element {_short(t)}: {e}")
            except RecursionError:  # pragma: no cover - MAX_DEPTH keeps well below the limit
                self._fail(f"index string {_short(text)}, element {_short(t)}: expression "
                           "nested too deeply")
            if self.labelled and t == "1":
                kind = "label"
            elif (self.labelled and t == "2") or (not self.labelled and t == "1"):
                kind = "time"
            else:
                kind = "data"
            elements.append(_Element(t, kind, parts))
        if not any(e.kind == "time" for e in elements):
            need = "2" if self.labelled else "1"
            what = "labelled" if self.labelled else "unlabelled"
            self._fail(
                f"index string {_short(text)} has no timestamp element: on {what} lines the "
                f"element {need!r} maps the timestamp"
            )
        for e in elements:
            if sum(1 for x in elements if x.kind == e.kind and e.kind != "data") > 1:
                self._fail(f"index string {_short(text)} maps the {e.kind} twice")
        self.elements = tuple(elements)
        # constant indices can be checked now, whatever the line length
        for e in self.elements:
            if e.kind == "data" and not any(_uses_end(p) for p in e.parts):
                try:
                    self._positions(e, 10**9, build=False)
                except (_Syntax, ZeroDivisionError, _IndexFit) as err:
                    self._fail(f"index string {_short(text)}, element {_short(e.text)}: {err}")

    def _fail(self, message: str):
        raise IndexStringError(message, **self._where)

    @property
    def n_data(self) -> int:
        """Number of data fields (``data1 .. dataN``)."""
        return sum(1 for e in self.elements if e.kind == "data")

    @property
    def has_label(self) -> bool:
        """Whether readings get a ``label``."""
        return any(e.kind == "label" for e in self.elements)

    @property
    def scalar_fields(self) -> tuple[bool, ...]:
        """For each data field, whether it is a scalar (``True``) or a vector (``False``)."""
        return tuple(not e.is_range for e in self.elements if e.kind == "data")

    def _positions(self, e: _Element, ntok: int, build: bool = True
                   ) -> NDArray[np.float64] | float:
        """Token indices of an element on a line of ``ntok`` tokens (checked before a
        range is built; ``build=False`` only checks)."""
        vals = [_eval(p, ntok) for p in e.parts]
        if len(vals) == 1:
            idx = vals[0]
            _check_index(idx, ntok)
            return idx
        a, s, b = (vals[0], 1.0, vals[1]) if len(vals) == 2 else vals
        n = _colon_count(a, s, b)
        _check_range(a, s, n, ntok)
        if not build:
            return np.empty(0)
        arr = _colon(a, s, b)
        bad = (arr != np.floor(arr)) | (arr < 1) | (arr > ntok)  # rounding at the edges
        if bad.any():
            _check_index(float(arr[int(np.argmax(bad))]), ntok)
        return arr

    def plan(self, ntok: int, sdownsample: int = 1) -> IndexPlan:
        """Resolve the index string for a line of ``ntok`` tokens.

        Parameters
        ----------
        ntok : int
            Number of tokens on the line, label included.
        sdownsample : int
            Spatial downsampling: keep every ``sdownsample``-th element of vector fields.

        Returns
        -------
        IndexPlan
            Positions among the line's numeric tokens (the label token excluded).

        Raises
        ------
        _IndexFit
            (internal) when an index falls outside the line; callers turn it into an
            :class:`IndexStringError` naming the data file and line.
        """
        return _plan(self, ntok, sdownsample)

    def __repr__(self) -> str:
        return f"IndexString({self.text!r}, labelled={self.labelled})"


class _IndexFit(Exception):
    """An index that does not fit a given line (raised by :meth:`IndexString.plan`)."""


def _check_index(v: float, ntok: int) -> None:
    if v != math.floor(v) or v < 1:
        raise _IndexFit(f"index {_fmt(v)} is not a positive integer")
    if v > ntok:
        raise _IndexFit(f"index {_fmt(v)} is beyond the end of the line ({ntok} tokens)")


def _short(text: str, limit: int = 80) -> str:
    """``repr`` of a text, shortened in the middle when longer than ``limit``."""
    if len(text) <= limit:
        return repr(text)
    return repr(text[: limit // 2] + " ... " + text[-limit // 4 :]) + f" ({len(text)} characters)"


def _fmt(v: float) -> str:
    return str(int(v)) if math.isfinite(v) and v == math.floor(v) and abs(v) < 1e15 else repr(v)


def _plan(ix: IndexString, ntok: int, sdownsample: int) -> IndexPlan:
    cache = ix.__dict__.setdefault("_plans", {})
    key = (ntok, sdownsample)
    got = cache.get(key)
    if got is not None:
        return got
    shift = 2 if ix.labelled else 1  # token p (1-based) -> numeric position p - shift
    time_pos = -1
    label = False
    data: list = []
    for e in ix.elements:
        if e.kind == "label":
            label = True
            continue
        if e.kind == "time":
            if ntok < int(e.text):
                raise _IndexFit(f"element {_short(e.text)}: the line has no timestamp")
            time_pos = int(e.text) - shift
            continue
        try:
            pos = ix._positions(e, ntok)
        except _IndexFit as err:
            raise _IndexFit(f"element {_short(e.text)}: {err}") from None
        except (_Syntax, ZeroDivisionError) as err:
            raise _IndexFit(f"element {_short(e.text)}: {err}") from None
        if isinstance(pos, np.ndarray):
            if ix.labelled and np.any(pos == 1):
                raise _IndexFit(
                    f"element {_short(e.text)} includes token 1, the label (not a number)"
                )
            data.append(pos[::sdownsample].astype(np.intp) - shift)
        else:
            if ix.labelled and pos == 1:
                raise _IndexFit(f"element {_short(e.text)} is token 1, the label (not a number)")
            data.append(int(pos) - shift)
    plan = IndexPlan(ntok=ntok, label=label, time=time_pos, data=tuple(data))
    cache[key] = plan
    return plan


def parse_index_string(text: str, labelled: bool = True) -> IndexString:
    """Parse an index string; see :class:`IndexString`."""
    return IndexString(text, labelled)
