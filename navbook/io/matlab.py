"""A reader for the MATLAB subset used by the toolbox's setup files -- nothing is executed.

A setup file (``*setup.m``) is a list of assignments ``params.<a>[.<b>...] = <value>;``
with ``%`` comments. This module *parses* them with a small recursive-descent parser and
computes the values itself; any other statement is an error
``setup file X, line N: cannot read '<text>'`` (so ``system('...')``, ``delete(...)``,
Python code etc. are rejected before anything is evaluated -- and nothing ever is).

Accepted syntax
---------------
- statements separated by newlines (LF, CRLF or a lone CR), ``;`` or ``,``; ``...``
  continues a statement on the next line; blank lines and ``%`` comments anywhere;
- the target ``params.a``, ``params.a.b``, ... (assigning a field twice keeps the last);
- numbers (``3``, ``-0.5``, ``1e-4``, ``.5``), ``pi``, ``Inf``, ``NaN``, ``eps``,
  ``true``, ``false``;
- strings in single quotes (``'it''s'``) or double quotes;
- matrices ``[a b; c d]`` (elements separated by blanks or commas, rows by ``;`` or a
  newline; blocks are concatenated, ``[eye(2) zeros(2,1)]``), MATLAB's rule for blanks in
  matrices (``[1 -2]`` has two elements, ``[1 - 2]`` one);
- ``eye``, ``zeros``, ``ones`` with one or two sizes, ``diag``, ``sqrt``, ``abs``,
  ``sin``, ``cos``, ``tan``, ``exp``, ``log``, ``deg2rad``;
- operators ``+ - * / ^`` and the element-wise ``.* ./ .^``, unary ``-``/``+``, ranges
  ``a:b``/``a:s:b``, parentheses and the transposes ``'`` and ``.'``. ``*`` of two
  matrices is the matrix product, ``/`` needs a scalar divisor.

Values come back as ``float`` (1x1), ``str`` or 2-D ``numpy.ndarray``.

Comments: ``%`` to the end of the line, and MATLAB's block comments -- a line holding
only ``%{`` opens one, a line holding only ``%}`` closes it (they nest). A UTF-8 byte
order mark at the start is skipped. Numbers and names are ASCII: a Unicode digit such as
``²`` or ``٣`` is a syntax error.

Limits, so that no file can crash the reader or cost unbounded time or memory: at most
``MAX_DEPTH`` (100) nested parentheses, brackets, function calls and unary signs in one
value, at most ``MAX_PATH`` (32) names in a field path ``params.a.b...``, at most a
million elements in any value or intermediate (checked *before* it is computed, so
``(1:1e6)'*(1:1e6)`` costs nothing), at most ``MAX_STORED`` (2 million) elements in all
the values of a file, and at most ``MAX_WORK`` (50 million) operations to evaluate a
file (every intermediate is charged its elements, a matrix product its multiply-adds).
Beyond them the error is the usual ``cannot read`` one, naming file and line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navbook.io.errors import SetupFileError, excerpt

__all__ = ["parse_matlab_setup", "MatlabSetup", "MAX_DEPTH", "MAX_PATH", "MAX_STORED",
           "MAX_WORK"]

_MAX_ELEMENTS = 1_000_000
#: Most elements a setup file's values may hold in all (every assigned value counted).
MAX_STORED = 2_000_000
#: Most operations evaluating one setup file may cost: every intermediate value is
#: charged its number of elements, a matrix product its multiply-adds.
MAX_WORK = 50_000_000
#: Most nested parentheses, brackets, function calls and unary signs in one value.
MAX_DEPTH = 100
#: Most names in one field path (``params.a.b.c`` has 3).
MAX_PATH = 32
_CONSTANTS = {
    "pi": math.pi,
    "Inf": math.inf,
    "inf": math.inf,
    "NaN": math.nan,
    "nan": math.nan,
    "eps": float(np.finfo(float).eps),
    "true": 1.0,
    "false": 0.0,
}


class _Fail(Exception):
    """A syntax/semantic problem in one statement; carries the 1-based line."""

    def __init__(self, message: str, line: int) -> None:
        super().__init__(message)
        self.line = line


class _Cost(_Fail):
    """A value too large or too costly to compute (the message names the field too)."""


@dataclass
class _Tok:
    kind: str  # num str id op nl eof
    value: object
    line: int
    ws: bool  # whitespace (or start of line) before the token


_DIGITS = frozenset("0123456789")
_ID_START = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_")
_ID_CHARS = _ID_START | _DIGITS


def _block_comment_end(text: str, i: int, line: int) -> tuple[int, int] | None:
    """MATLAB block comments: ``%{`` alone on a line opens one, ``%}`` alone closes it
    (they nest). ``i`` is the start of a line; returns ``(index after the comment, lines
    skipped)`` when a block comment starts there, else ``None``."""
    n = len(text)

    def line_at(j: int) -> tuple[str, int]:
        k = j
        while k < n and text[k] not in "\r\n":
            k += 1
        return text[j:k].strip(" \t\f\v"), k

    first, k = line_at(i)
    if first != "%{":
        return None
    depth, lines, start_line = 0, 0, line
    j = i
    while True:
        here, k = line_at(j)
        if here == "%{":
            depth += 1
        elif here == "%}":
            depth -= 1
        if depth == 0:
            return k, lines
        if k >= n:
            raise _Fail("the block comment '%{' is not closed by a line '%}'", start_line)
        k += 2 if text.startswith("\r\n", k) else 1
        lines += 1
        j = k


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    i, n, line = 0, len(text), 1
    if text.startswith("\ufeff"):  # a UTF-8 byte order mark
        i = 1
    ws = True
    bol = True  # at the start of a line (only blanks before i)
    while i < n:
        c = text[i]
        if c == "%" and bol:
            got = _block_comment_end(text, i, line)
            if got is not None:
                i, skipped = got
                line += skipped
                continue
        if c in " \t\f\v":
            i += 1
            ws = True
            continue
        if c in "\r\n":
            i += 2 if text.startswith("\r\n", i) else 1
            toks.append(_Tok("nl", None, line, ws))
            line += 1
            ws = True
            bol = True
            continue
        if c == "%":
            while i < n and text[i] not in "\r\n":
                i += 1
            continue
        if text.startswith("...", i):  # continuation: ignore the rest of the line
            i += 3
            while i < n and text[i] not in "\r\n":
                i += 1
            if i < n:
                i += 2 if text.startswith("\r\n", i) else 1
                line += 1
            ws = True
            bol = True
            continue
        bol = False
        start = i
        if c in _DIGITS or (c == "." and i + 1 < n and text[i + 1] in _DIGITS):
            while i < n and text[i] in _DIGITS:
                i += 1
            if i < n and text[i] == "." and not text.startswith((".*", "./", ".^", ".'"), i):
                i += 1
                while i < n and text[i] in _DIGITS:
                    i += 1
            if i < n and text[i] in "eE":
                j = i + 1
                if j < n and text[j] in "+-":
                    j += 1
                if j < n and text[j] in _DIGITS:
                    i = j
                    while i < n and text[i] in _DIGITS:
                        i += 1
            if i < n and (text[i] in _ID_CHARS or text[i].isalnum()):
                raise _Fail(f"cannot read the number {excerpt(text[start:i + 1], 20)!r}"
                            " (numbers are ASCII digits)", line)
            toks.append(_Tok("num", float(text[start:i]), line, ws))
        elif c in _ID_START:
            while i < n and text[i] in _ID_CHARS:
                i += 1
            toks.append(_Tok("id", text[start:i], line, ws))
        elif c == "'" and toks and not ws and (
            toks[-1].kind in ("num", "id", "str") or toks[-1].value in (")", "]", "'", ".'")
        ):
            i += 1
            toks.append(_Tok("op", "'", line, ws))
        elif c in "'\"":
            i += 1
            buf = []
            while True:
                if i >= n or text[i] in "\r\n":
                    raise _Fail("unterminated string", line)
                if text[i] == c:
                    if i + 1 < n and text[i + 1] == c:
                        buf.append(c)
                        i += 2
                        continue
                    i += 1
                    break
                buf.append(text[i])
                i += 1
            toks.append(_Tok("str", "".join(buf), line, ws))
        elif text.startswith((".*", "./", ".^", ".'"), i):
            toks.append(_Tok("op", text[i:i + 2], line, ws))
            i += 2
        elif c in "=;,[]()+-*/^:.":
            toks.append(_Tok("op", c, line, ws))
            i += 1
        elif c.isdigit() or c.isnumeric():
            raise _Fail(f"unexpected character {excerpt(c)!r} (numbers are ASCII digits "
                        "0-9)", line)
        else:
            raise _Fail(f"unexpected character {excerpt(c)!r}", line)
        ws = False
    toks.append(_Tok("eof", None, line, True))
    return toks


def _as_mat(v: object, line: int) -> np.ndarray:
    if isinstance(v, str):
        raise _Fail("a string cannot be used in arithmetic", line)
    return np.atleast_2d(np.asarray(v, dtype=float))


def _is_scalar(a: np.ndarray) -> bool:
    return a.shape == (1, 1)


def _elementwise(op: str, a: object, b: object, line: int,
                 budget: _Budget | None = None) -> np.ndarray:
    x, y = _as_mat(a, line), _as_mat(b, line)
    if not (_is_scalar(x) or _is_scalar(y) or x.shape == y.shape):
        raise _Fail(f"sizes {x.shape} and {y.shape} do not agree for {op!r}", line)
    (budget or _NO_BUDGET).charge(max(x.size, y.size), line, f"{op!r}")
    with np.errstate(all="ignore"):
        if op == "+":
            return x + y
        if op == "-":
            return x - y
        if op in ("*", ".*"):
            return x * y
        if op in ("/", "./"):
            return x / y
        return x**y


def _check_size(shape: tuple[int, ...], line: int) -> None:
    n = 1
    for d in shape:
        n *= int(d)
    if n > _MAX_ELEMENTS:
        raise _Cost(f"a matrix of shape {tuple(int(d) for d in shape)} is too large "
                    f"(at most {_MAX_ELEMENTS:,} elements per value)", line)


class _Budget:
    """The cost of evaluating one file: every value and intermediate is charged its
    elements (a matrix product its multiply-adds) before it is computed."""

    def __init__(self) -> None:
        self.work = 0
        self.stored = 0

    def charge(self, n: int, line: int, what: str = "the values") -> None:
        self.work += int(n)
        if self.work > MAX_WORK:
            raise _Cost(
                f"computing {what} costs too much (more than {MAX_WORK:,} operations in "
                "one file)", line)

    def store(self, v: object, line: int) -> None:
        if isinstance(v, np.ndarray):
            self.stored += v.size
        elif isinstance(v, str):
            self.stored += len(v) // 8
        if self.stored > MAX_STORED:
            raise _Cost(
                f"the values of the file have more than {MAX_STORED:,} elements in all",
                line)


_NO_BUDGET = _Budget()
_NO_BUDGET.charge = lambda n, line, what="": None  # type: ignore[method-assign]


class _Parser:
    def __init__(self, toks: list[_Tok]) -> None:
        self.toks = toks
        self.i = 0
        self.budget = _Budget()
        self.field: tuple[int, str] | None = None  # (line, name) of the statement being read
        self.ctx: list[str] = []  # "[" or "(" nesting
        self.depth = 0  # nesting of ( [ calls and unary signs, capped at MAX_DEPTH

    def enter(self, line: int) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise _Fail(
                f"the value is nested too deeply (more than {MAX_DEPTH} levels of "
                "parentheses, brackets, function calls or signs)",
                line,
            )

    def leave(self) -> None:
        self.depth -= 1

    # -- helpers
    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def is_op(self, *values: str) -> bool:
        t = self.tok
        return t.kind == "op" and t.value in values

    def take(self) -> _Tok:
        t = self.toks[self.i]
        self.i += 1
        return t

    def expect(self, value: str) -> _Tok:
        if not self.is_op(value):
            raise _Fail(f"expected {value!r}", self.tok.line)
        return self.take()

    def in_matrix(self) -> bool:
        return bool(self.ctx) and self.ctx[-1] == "["

    def element_ends(self) -> bool:
        """Inside ``[...]``: does a blank before the next token start a new element?"""
        if not self.in_matrix():
            return False
        t = self.tok
        if not t.ws:
            return False
        if t.kind == "op" and t.value in ("+", "-"):
            nxt = self.toks[self.i + 1]
            return not nxt.ws
        return t.kind in ("num", "str", "id") or (t.kind == "op" and t.value in ("(", "["))

    def skip_newlines_in_parens(self) -> None:
        while self.ctx and self.ctx[-1] == "(" and self.tok.kind == "nl":
            self.take()

    # -- grammar
    def statements(self) -> list[tuple[list[str], object, int]]:
        out = []
        while self.tok.kind != "eof":
            if self.tok.kind == "nl" or self.is_op(";", ","):
                self.take()
                continue
            out.append(self.assignment())
            if not (self.tok.kind in ("nl", "eof") or self.is_op(";", ",")):
                raise _Fail("expected the end of the statement", self.tok.line)
        return out

    def assignment(self) -> tuple[list[str], object, int]:
        t = self.tok
        if t.kind != "id" or t.value != "params":
            raise _Fail("only assignments 'params.<field> = <value>' are allowed", t.line)
        self.take()
        path: list[str] = []
        while self.is_op("."):
            self.take()
            if self.tok.kind != "id":
                raise _Fail("expected a field name after '.'", self.tok.line)
            path.append(self.take().value)
            if len(path) > MAX_PATH:
                raise _Fail(f"the field path has more than {MAX_PATH} names", t.line)
        if not path:
            raise _Fail("assign fields of params, e.g. 'params.alpha = 0.99;'", t.line)
        self.field = (t.line, "params." + ".".join(path))
        if not self.is_op("="):
            raise _Fail("expected '=' after the field name", self.tok.line)
        self.take()
        value = self.expr()
        self.budget.store(value, t.line)
        return path, value, t.line

    def expr(self) -> object:
        """Range level: ``a``, ``a:b`` or ``a:s:b``."""
        first = self.additive()
        if not self.is_op(":") or self.element_ends():
            return first
        parts = [first]
        while self.is_op(":") and len(parts) < 3:
            self.take()
            parts.append(self.additive())
        line = self.tok.line
        vals = []
        for p in parts:
            m = _as_mat(p, line)
            if not _is_scalar(m):
                raise _Fail("range bounds must be scalars", line)
            vals.append(float(m[0, 0]))
        a, s, b = (vals[0], 1.0, vals[1]) if len(vals) == 2 else vals
        if s == 0 or (s > 0 and a > b) or (s < 0 and a < b) or not all(map(math.isfinite, vals)):
            return np.empty((1, 0))
        q = (b - a) / s * (1 + 1e-15) + 1e-10
        if not q < _MAX_ELEMENTS:  # also inf, e.g. 0:1e-300:1e300
            raise _Cost(f"the range {_num(a)}:{_num(s)}:{_num(b)} is too long (at most "
                        f"{_MAX_ELEMENTS:,} elements per value)", line)
        count = math.floor(q) + 1
        _check_size((1, count), line)
        self.budget.charge(count, line, "the range")
        return (a + s * np.arange(count, dtype=float))[None, :]

    def additive(self) -> object:
        node = self.multiplicative()
        while self.is_op("+", "-") and not self.element_ends():
            op = self.take()
            self.skip_newlines_in_parens()
            node = _elementwise(op.value, node, self.multiplicative(), op.line, self.budget)
        return node

    def multiplicative(self) -> object:
        node = self.unary()
        while self.is_op("*", "/", ".*", "./") and not self.element_ends():
            op = self.take()
            rhs = self.unary()
            x, y = _as_mat(node, op.line), _as_mat(rhs, op.line)
            if op.value == "*" and not (_is_scalar(x) or _is_scalar(y)):
                if x.shape[1] != y.shape[0]:
                    raise _Fail(f"matrix product of shapes {x.shape} and {y.shape}", op.line)
                _check_size((x.shape[0], y.shape[1]), op.line)
                self.budget.charge(x.shape[0] * y.shape[1] * max(x.shape[1], 1), op.line,
                                   "the matrix product")
                node = x @ y
            elif op.value == "/" and not _is_scalar(y):
                raise _Fail("'/' needs a scalar divisor", op.line)
            else:
                node = _elementwise(op.value, x, y, op.line, self.budget)
        return node

    def unary(self) -> object:
        if self.is_op("-", "+"):
            op = self.take()
            self.enter(op.line)
            val = _as_mat(self.unary(), op.line)
            self.leave()
            self.budget.charge(val.size, op.line, "the sign")
            return -val if op.value == "-" else val
        return self.power()

    def power(self) -> object:
        node = self.postfix()
        while self.is_op("^", ".^"):
            op = self.take()
            if self.is_op("-", "+"):
                sign = self.take().value
                rhs = self.postfix()
                if sign == "-":
                    rhs = _as_mat(rhs, op.line)
                    self.budget.charge(rhs.size, op.line, "the sign")
                    rhs = -rhs
            else:
                rhs = self.postfix()
            x, y = _as_mat(node, op.line), _as_mat(rhs, op.line)
            if op.value == "^" and not (_is_scalar(x) and _is_scalar(y)):
                raise _Fail("'^' is supported for scalars only (use '.^')", op.line)
            node = _elementwise(op.value, x, y, op.line, self.budget)
        return node

    def postfix(self) -> object:
        node = self.primary()
        while self.is_op("'", ".'") and not self.tok.ws:
            op = self.take()
            m = _as_mat(node, op.line)
            self.budget.charge(m.size, op.line, "the transpose")
            node = m.T.copy()
        return node

    def primary(self) -> object:
        t = self.take()
        if t.kind == "num":
            return t.value
        if t.kind == "str":
            return t.value
        if t.kind == "id":
            name = t.value
            if name in _CONSTANTS and not self.is_op("("):
                return _CONSTANTS[name]
            if name in _FUNCTIONS and self.is_op("(") and not (self.in_matrix() and self.tok.ws):
                self.take()
                self.enter(t.line)
                self.ctx.append("(")
                args = []
                self.skip_newlines_in_parens()
                if not self.is_op(")"):
                    args.append(self.expr())
                    while self.is_op(","):
                        self.take()
                        args.append(self.expr())
                self.skip_newlines_in_parens()
                self.expect(")")
                self.ctx.pop()
                self.leave()
                return _FUNCTIONS[name](args, t.line, self.budget)
            if name in _FUNCTIONS:
                raise _Fail(f"{name} needs its arguments in parentheses", t.line)
            raise _Fail(f"unknown name {name!r}", t.line)
        if t.kind == "op" and t.value == "(":
            self.enter(t.line)
            self.ctx.append("(")
            self.skip_newlines_in_parens()
            val = self.expr()
            self.skip_newlines_in_parens()
            self.expect(")")
            self.ctx.pop()
            self.leave()
            return val
        if t.kind == "op" and t.value == "[":
            return self.matrix(t.line)
        if t.kind in ("nl", "eof"):
            raise _Fail("missing value", t.line)
        raise _Fail(f"unexpected {t.value!r}", t.line)

    def matrix(self, line: int) -> object:
        self.enter(line)
        self.ctx.append("[")
        rows: list[list[object]] = [[]]
        while True:
            t = self.tok
            if t.kind == "eof":
                raise _Fail("unterminated '['", line)
            if self.is_op("]"):
                self.take()
                break
            if t.kind == "nl" or self.is_op(";"):
                self.take()
                if rows[-1]:
                    rows.append([])
                continue
            if self.is_op(","):
                self.take()
                continue
            rows[-1].append(self.expr())
            if not (self.tok.kind == "nl" or self.is_op(";", ",", "]") or self.element_ends()):
                raise _Fail(f"unexpected {self.tok.value!r} in a matrix", self.tok.line)
        self.ctx.pop()
        self.leave()
        rows = [r for r in rows if r]
        if not rows:
            return np.empty((0, 0))
        if all(isinstance(v, str) for r in rows for v in r) and len(rows) == 1:
            return "".join(rows[0])  # ['abc' 'def'] concatenates strings
        total = sum(_as_mat(v, line).size for r in rows for v in r)
        _check_size((total,), line)
        self.budget.charge(total, line, "the matrix")
        try:
            blocks = [np.hstack([_as_mat(v, line) for v in r]) for r in rows]
            out = np.vstack(blocks)
        except ValueError as e:
            if isinstance(e, _Fail):
                raise
            raise _Fail(
                "the rows of the matrix do not have the same number of columns", line
            ) from None
        _check_size(out.shape, line)
        return out


def _size_args(name: str, args: list[object], line: int) -> tuple[int, int]:
    dims = []
    for a in args:
        m = _as_mat(a, line).ravel()
        if len(dims) + m.size > 2:
            raise _Fail(f"{name} needs one or two non-negative integer sizes", line)
        dims.extend(float(v) for v in m)
    if len(dims) == 0:
        dims = [1.0, 1.0]
    if len(dims) == 1:
        dims = dims * 2
    if len(dims) != 2 or any(not math.isfinite(d) or d != math.floor(d) or d < 0
                             for d in dims):
        raise _Fail(f"{name} needs one or two non-negative integer sizes", line)
    if any(d > _MAX_ELEMENTS for d in dims):
        raise _Cost(f"{name}({_num(dims[0])}, {_num(dims[1])}) is too large (at most "
                    f"{_MAX_ELEMENTS:,} elements per value)", line)
    shape = (int(dims[0]), int(dims[1]))
    _check_size(shape, line)
    return shape


def _sized(name: str, make):
    def call(args: list[object], line: int, budget: _Budget) -> np.ndarray:
        shape = _size_args(name, args, line)
        budget.charge(shape[0] * shape[1], line, f"{name}(...)")
        return make(shape)

    return call


def _unary_fn(fn):
    def call(args: list[object], line: int, budget: _Budget) -> np.ndarray:
        if len(args) != 1:
            raise _Fail("expected one argument", line)
        m = _as_mat(args[0], line)
        budget.charge(m.size, line)
        with np.errstate(all="ignore"):
            return fn(m)

    return call


def _diag(args: list[object], line: int, budget: _Budget) -> np.ndarray:
    if len(args) != 1:
        raise _Fail("diag expects one argument", line)
    m = _as_mat(args[0], line)
    if 1 in m.shape:
        _check_size((m.size, m.size), line)
        budget.charge(m.size * m.size, line, "diag(...)")
        return np.diag(m.ravel())
    budget.charge(min(m.shape), line, "diag(...)")
    return np.diag(m)[:, None]


def _num(v: float) -> str:
    return f"{v:g}"


_FUNCTIONS = {
    "eye": _sized("eye", lambda shape: np.eye(*shape)),
    "zeros": _sized("zeros", np.zeros),
    "ones": _sized("ones", np.ones),
    "diag": _diag,
    "sqrt": _unary_fn(np.sqrt),
    "abs": _unary_fn(np.abs),
    "sin": _unary_fn(np.sin),
    "cos": _unary_fn(np.cos),
    "tan": _unary_fn(np.tan),
    "exp": _unary_fn(np.exp),
    "log": _unary_fn(np.log),
    "deg2rad": _unary_fn(np.deg2rad),
}


def _simplify(v: object) -> object:
    if isinstance(v, np.ndarray):
        if v.shape == (1, 1):
            return float(v[0, 0])
        return v
    if isinstance(v, (int, float)):
        return float(v)
    return v


@dataclass
class MatlabSetup:
    """The fields of a MATLAB setup file.

    Attributes
    ----------
    fields : dict
        Nested dictionaries, e.g. ``fields["sensor2"]["indexstr"]``; leaves are ``float``,
        ``str`` or 2-D ``numpy.ndarray``.
    lines : dict[str, int]
        Line of the last assignment of each dotted field path, e.g. ``"sensor2.xs"``.
    """

    fields: dict
    lines: dict


def _source_line(text: str, line: int) -> str:
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    return lines[line - 1].strip() if 0 < line <= len(lines) else ""


def _quoted_line(text: str, line: int, limit: int = 80) -> str:
    """``'<the source line>'``, shortened and made printable (:func:`excerpt`)."""
    src = _source_line(text, line)
    if len(src) > limit:
        return f"'{excerpt(src, limit)}' ({len(src)} characters)"
    return f"'{excerpt(src, limit)}'"


def _tokenize_or_fail(text: str, filename: str) -> list[_Tok]:
    try:
        return _tokenize(text)
    except _Fail as e:
        raise SetupFileError(
            f"cannot read {_quoted_line(text, e.line)} ({e})", file=filename, line=e.line
        ) from None


def parse_matlab_setup(text: str, filename: str = "<string>") -> MatlabSetup:
    """Parse a MATLAB-syntax setup file without executing it.

    Parameters
    ----------
    text : str
        The file's content.
    filename : str
        Used in error messages.

    Returns
    -------
    MatlabSetup

    Raises
    ------
    SetupFileError
        ``setup file X, line N: cannot read '<text>' (<reason>)`` for anything outside
        the accepted subset (see the module docstring).
    """
    parser = _Parser(_tokenize_or_fail(text, filename))
    try:
        statements = parser.statements()
    except _Fail as e:
        field = (parser.field[1] if isinstance(e, _Cost) and parser.field
                 and parser.field[0] == e.line else None)
        reason = f"{field}: {e}" if field else str(e)
        raise SetupFileError(
            f"cannot read {_quoted_line(text, e.line)} ({reason})", file=filename, line=e.line
        ) from None
    except RecursionError:  # pragma: no cover - MAX_DEPTH keeps well below the limit
        line = parser.tok.line if parser.i < len(parser.toks) else None
        raise SetupFileError(
            f"cannot read {_quoted_line(text, line or 0)} (the value is nested too deeply)",
            file=filename, line=line,
        ) from None
    fields: dict = {}
    lines: dict[str, int] = {}
    for path, value, line in statements:
        node = fields
        for j, key in enumerate(path[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            elif not isinstance(child, dict):
                raise SetupFileError(
                    f"cannot read {_quoted_line(text, line)} (params.{'.'.join(path[:j + 1])} "
                    "is a value, not a structure)",
                    file=filename,
                    line=line,
                )
            node = child
        if isinstance(node.get(path[-1]), dict):
            raise SetupFileError(
                f"cannot read {_quoted_line(text, line)} (params.{'.'.join(path)} is a "
                "structure; assign its fields instead)",
                file=filename,
                line=line,
            )
        node[path[-1]] = _simplify(value)
        lines[".".join(path)] = line
    return MatlabSetup(fields, lines)
