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

Limits, so that no file can crash the reader: at most ``MAX_DEPTH`` (100) nested
parentheses, brackets, function calls and unary signs in one value, at most
``MAX_PATH`` (32) names in a field path ``params.a.b...``, at most a million elements in a
matrix. Beyond them the error is the usual ``cannot read`` one, naming file and line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navbook.io.errors import SetupFileError

__all__ = ["parse_matlab_setup", "MatlabSetup", "MAX_DEPTH", "MAX_PATH"]

_MAX_ELEMENTS = 1_000_000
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


@dataclass
class _Tok:
    kind: str  # num str id op nl eof
    value: object
    line: int
    ws: bool  # whitespace (or start of line) before the token


def _tokenize(text: str) -> list[_Tok]:
    toks: list[_Tok] = []
    i, n, line = 0, len(text), 1
    ws = True
    while i < n:
        c = text[i]
        if c in " \t\f\v":
            i += 1
            ws = True
            continue
        if c in "\r\n":
            i += 2 if text.startswith("\r\n", i) else 1
            toks.append(_Tok("nl", None, line, ws))
            line += 1
            ws = True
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
            continue
        start = i
        if c.isdigit() or (c == "." and i + 1 < n and text[i + 1].isdigit()):
            while i < n and text[i].isdigit():
                i += 1
            if i < n and text[i] == "." and not text.startswith((".*", "./", ".^", ".'"), i):
                i += 1
                while i < n and text[i].isdigit():
                    i += 1
            if i < n and text[i] in "eE":
                j = i + 1
                if j < n and text[j] in "+-":
                    j += 1
                if j < n and text[j].isdigit():
                    i = j
                    while i < n and text[i].isdigit():
                        i += 1
            if i < n and (text[i].isalpha() or text[i] == "_"):
                raise _Fail(f"cannot read the number {text[start:i + 1]!r}", line)
            toks.append(_Tok("num", float(text[start:i]), line, ws))
        elif c.isalpha() or c == "_":
            while i < n and (text[i].isalnum() or text[i] == "_"):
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
        else:
            raise _Fail(f"unexpected character {c!r}", line)
        ws = False
    toks.append(_Tok("eof", None, line, True))
    return toks


def _as_mat(v: object, line: int) -> np.ndarray:
    if isinstance(v, str):
        raise _Fail("a string cannot be used in arithmetic", line)
    return np.atleast_2d(np.asarray(v, dtype=float))


def _is_scalar(a: np.ndarray) -> bool:
    return a.shape == (1, 1)


def _elementwise(op: str, a: object, b: object, line: int) -> np.ndarray:
    x, y = _as_mat(a, line), _as_mat(b, line)
    if not (_is_scalar(x) or _is_scalar(y) or x.shape == y.shape):
        raise _Fail(f"sizes {x.shape} and {y.shape} do not agree for {op!r}", line)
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
    if int(np.prod(shape)) > _MAX_ELEMENTS:
        raise _Fail(f"matrix of shape {shape} is too large", line)


class _Parser:
    def __init__(self, toks: list[_Tok]) -> None:
        self.toks = toks
        self.i = 0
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
        if not self.is_op("="):
            raise _Fail("expected '=' after the field name", self.tok.line)
        self.take()
        value = self.expr()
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
        count = math.floor((b - a) / s * (1 + 1e-15) + 1e-10) + 1
        _check_size((1, count), line)
        return (a + s * np.arange(count, dtype=float))[None, :]

    def additive(self) -> object:
        node = self.multiplicative()
        while self.is_op("+", "-") and not self.element_ends():
            op = self.take()
            self.skip_newlines_in_parens()
            node = _elementwise(op.value, node, self.multiplicative(), op.line)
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
                node = x @ y
            elif op.value == "/" and not _is_scalar(y):
                raise _Fail("'/' needs a scalar divisor", op.line)
            else:
                node = _elementwise(op.value, x, y, op.line)
        return node

    def unary(self) -> object:
        if self.is_op("-", "+"):
            op = self.take()
            self.enter(op.line)
            val = self.unary()
            self.leave()
            return -_as_mat(val, op.line) if op.value == "-" else _as_mat(val, op.line)
        return self.power()

    def power(self) -> object:
        node = self.postfix()
        while self.is_op("^", ".^"):
            op = self.take()
            if self.is_op("-", "+"):
                sign = self.take().value
                rhs = self.postfix()
                rhs = -_as_mat(rhs, op.line) if sign == "-" else rhs
            else:
                rhs = self.postfix()
            x, y = _as_mat(node, op.line), _as_mat(rhs, op.line)
            if op.value == "^" and not (_is_scalar(x) and _is_scalar(y)):
                raise _Fail("'^' is supported for scalars only (use '.^')", op.line)
            node = _elementwise(op.value, x, y, op.line)
        return node

    def postfix(self) -> object:
        node = self.primary()
        while self.is_op("'", ".'") and not self.tok.ws:
            op = self.take()
            node = _as_mat(node, op.line).T.copy()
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
                return _FUNCTIONS[name](args, t.line)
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
        dims.extend(float(v) for v in m)
    if len(dims) == 0:
        dims = [1.0, 1.0]
    if len(dims) == 1:
        dims = dims * 2
    if len(dims) != 2 or any(d != math.floor(d) or d < 0 for d in dims):
        raise _Fail(f"{name} needs one or two non-negative integer sizes", line)
    shape = (int(dims[0]), int(dims[1]))
    _check_size(shape, line)
    return shape


def _unary_fn(fn):
    def call(args: list[object], line: int) -> np.ndarray:
        if len(args) != 1:
            raise _Fail("expected one argument", line)
        with np.errstate(all="ignore"):
            return fn(_as_mat(args[0], line))

    return call


def _diag(args: list[object], line: int) -> np.ndarray:
    if len(args) != 1:
        raise _Fail("diag expects one argument", line)
    m = _as_mat(args[0], line)
    if 1 in m.shape:
        _check_size((m.size, m.size), line)
        return np.diag(m.ravel())
    return np.diag(m)[:, None]


_FUNCTIONS = {
    "eye": lambda a, ln: np.eye(*_size_args("eye", a, ln)),
    "zeros": lambda a, ln: np.zeros(_size_args("zeros", a, ln)),
    "ones": lambda a, ln: np.ones(_size_args("ones", a, ln)),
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


def _quoted_line(text: str, line: int, limit: int = 120) -> str:
    """``'<the source line>'``, shortened in the middle when longer than ``limit``."""
    src = _source_line(text, line)
    if len(src) > limit:
        return f"'{src[: limit // 2]} ... {src[-limit // 4:]}' ({len(src)} characters)"
    return f"'{src}'"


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
        raise SetupFileError(
            f"cannot read {_quoted_line(text, e.line)} ({e})", file=filename, line=e.line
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
