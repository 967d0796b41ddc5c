"""Reading the small text files navbook's commands take besides setup and data files.

Map and world JSON files, history and truth CSV files: each is checked *before* it is
opened (a regular file, at most :data:`MAX_TEXT_BYTES`), so that a FIFO cannot block a
command and ``/dev/zero`` cannot fill the memory, and every problem is an input error of
the caller's kind (``MapFileError``, ``HistoryFileError``, ...) naming the file, the line
and the field.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import stat
from collections.abc import Sequence
from os import PathLike

import numpy as np
from numpy.typing import NDArray

from navbook.io.errors import NavbookInputError, excerpt

__all__ = ["MAX_TEXT_BYTES", "MAX_JSON_DEPTH", "file_problem", "read_text", "parse_json",
           "read_csv_rows", "read_numeric_csv"]

#: Largest map, world, history or truth file read (bytes); a 10 000-step history is ~2 MB.
MAX_TEXT_BYTES = 64 << 20


def file_problem(path: str | PathLike) -> str | None:
    """Why ``path`` cannot be read as an input file, or ``None`` when it can.

    Returns ``"not found"`` for a missing file, ``"is a folder, not a file"``, ``"is not a
    regular file"`` (a FIFO or device), ``"cannot be read (<OS reason>)"`` for permissions
    and other operating-system errors (``stat`` or ``open`` failing).
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "not found"
    except OSError as e:
        return f"cannot be read ({e.strerror or e})"
    if stat.S_ISDIR(st.st_mode):
        return "is a folder, not a file"
    if not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if not os.access(path, os.R_OK):
        return "cannot be read (Permission denied)"
    return None


def read_text(path: str | PathLike, error: type[NavbookInputError], *,
              max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark dropped), checked first.

    Raises
    ------
    error
        When the file is missing, not a regular file (FIFO, device, folder), larger than
        ``max_bytes``, unreadable, or not UTF-8 text.
    """
    name = os.fspath(path)
    problem = file_problem(path)
    if problem is not None:
        raise error(problem, file=name)
    try:
        if os.stat(path).st_size > max_bytes:
            raise error(f"is too large (more than {max_bytes:,} bytes)", file=name)
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise error(f"cannot be read ({e.strerror or type(e).__name__})", file=name) from None
    if len(data) > max_bytes:
        raise error(f"is too large (more than {max_bytes:,} bytes)", file=name)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise error("is not UTF-8 text", file=name) from None
    nul = text.find("\0")
    if nul >= 0:
        raise error("is not a text file (holds a NUL byte)", file=name,
                    line=text.count("\n", 0, nul) + 1)
    return text


def read_csv_rows(path: str | PathLike, header: Sequence[str],
                  error: type[NavbookInputError]) -> list[list[str]]:
    """The rows of a CSV file after its header line, which must be exactly ``header``."""
    name = os.fspath(path)
    try:
        rows = list(csv.reader(io.StringIO(read_text(path, error), newline="")))
    except csv.Error as e:
        raise error(f"is not a CSV text file ({excerpt(e)})", file=name) from None
    if not rows or [c.strip() for c in rows[0]] != list(header):
        got = excerpt(",".join(rows[0]), 60) if rows else "an empty file"
        raise error(f"expected the header {excerpt(','.join(header), 60)}, got {got!r}",
                    file=name, line=1, field="header")
    return rows[1:]


def read_numeric_csv(path: str | PathLike, header: Sequence[str],
                     error: type[NavbookInputError]) -> NDArray[np.float64]:
    """A CSV table of finite numbers whose first column (the step) strictly increases.

    Returns
    -------
    ndarray, shape (rows, len(header))
    """
    name = os.fspath(path)
    rows = read_csv_rows(path, header, error)
    n = len(header)
    out = np.zeros((len(rows), n))
    for i, r in enumerate(rows):
        try:
            vals = [float(c) for c in r]
            if len(vals) != n or not all(map(math.isfinite, vals)):
                raise ValueError
        except ValueError:
            raise error(f"expected {n} finite numbers, got {excerpt(','.join(r), 60)!r}",
                        file=name, line=i + 2, field="row") from None
        out[i] = vals
    odd = np.flatnonzero((out[:, 0] != np.round(out[:, 0])) | (out[:, 0] < 0)
                         | (out[:, 0] > 1e12))
    if odd.size:
        raise error("the step must be a whole number in 0..1e12", file=name,
                    line=int(odd[0]) + 2, field="step")
    if len(out) > 1 and (np.diff(out[:, 0]) <= 0).any():
        i = int(np.flatnonzero(np.diff(out[:, 0]) <= 0)[0]) + 3
        raise error("steps must increase", file=name, line=i, field="step")
    return out


#: Deepest JSON nesting a map (or world) file may have; a map needs 4.
MAX_JSON_DEPTH = 64


_JSON_STRING = re.compile(r'"(?:[^"\\\n]|\\.)*"')
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


def _json_too_deep(text: str, limit: int = MAX_JSON_DEPTH) -> bool:
    """Whether ``text`` nests JSON arrays and objects deeper than ``limit``.

    Strings removed, the brackets' running depth in chunks with numpy (linear time,
    bounded memory), so that ``json.loads`` never meets a 100 000-deep nesting (a
    RecursionError, or a stack overflow).
    """
    if text.count("[") + text.count("{") <= limit:
        return False
    br = _NOT_BRACKET.sub("", _JSON_STRING.sub("", text)).encode("ascii")
    depth = 0
    for i in range(0, len(br), 1 << 20):
        a = np.frombuffer(br, dtype=np.uint8, count=min(1 << 20, len(br) - i), offset=i)
        d = np.cumsum(np.where((a == 91) | (a == 123), 1, -1).astype(np.int32)) + depth
        if d.size and int(d.max()) > limit:
            return True
        depth = int(d[-1]) if d.size else depth
    return False


def parse_json(text: str, name: str, error: type[NavbookInputError]) -> object:
    """``json.loads`` for input files: nesting at most :data:`MAX_JSON_DEPTH` deep (no
    RecursionError), every failure an ``error`` naming the file and line. ``NaN`` and
    ``Infinity`` parse to floats, so that the caller's check of the field names it.
    """
    if _json_too_deep(text):
        raise error(f"not valid here: JSON nested more than {MAX_JSON_DEPTH} levels deep",
                    file=name)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"not valid JSON (column {exc.colno}): {exc.msg}",
                    file=name, line=exc.lineno) from None
    except ValueError as exc:        # an integer of more than 4300 digits
        raise error(f"not valid JSON: {excerpt(exc)}", file=name) from None
    except RecursionError:
        raise error("not valid here: JSON nested too deeply", file=name) from None
