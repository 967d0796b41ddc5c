"""Sensor data files and master-sensor stepping (toolbox ``readoneline``/``readonestep``).

Each data file is read once and parsed in chunks of about a megabyte; the lines of each
sensor's label are converted to numbers chunk by chunk and only the numbers are kept
(compact numpy arrays, no Python object per line), so reading a file takes about twice
its size in memory. Stepping then only moves integer cursors, and the :class:`Reading`
objects of a step are built when they are first looked at, so skipping steps (``start``)
or using the array fast path (:meth:`Step.array`) costs almost nothing.

The exact rules (spec ``ALGORITHMS.md`` section 3):

- a line belongs to sensor i when its first token equals the sensor's ``label`` (a
  non-numeric token), or -- when ``label`` is ``''`` -- when its first token is a number;
- the master sensor skips ``tdownsample - 1`` physical lines before reading each of its
  lines (also before the first); the other sensors skip ``tdownsample - 1`` physical lines
  after each line they read;
- each step reads the next master line (time ``t_k``); every other sensor reads lines
  while their time is ``< t_k`` and keeps the first line with time ``>= t_k``. With
  ``isrelative`` the read position is then reset to the start of that boundary line (it is
  read again first at the next step); otherwise, if its time is ``> t_k``, it is dropped
  and the position reset likewise;
- a read that finds no further line of the sensor sets end of file; a step in which any
  sensor hits end of file is not returned and the run ends there.

Where navbook is stricter than the original (each an error naming file, line and token,
where the original would silently read something else):

- **missing labels**: when *every* sensor reading a file has a label, a line of that file
  whose first token is a number is an error ("the line has no label"), although the
  original skips it (spec section 3: "other lines are skipped"). Such a line is almost
  always a reading whose label was lost (a truncated or hand-edited file), and skipping it
  would silently shift the step boundaries. A file that really carries an unlabelled
  stream nobody reads must be given a sensor for it, or have those lines removed. Files
  read by an unlabelled sensor are not affected (their numeric lines are its readings).
- **numbers**: tokens are read as decimal numbers in MATLAB's form. Python's ``float``
  extras are refused: digit separators (``1_3``). *Every* token of every line a sensor
  reads -- mapped by the index string or not, kept by spatial downsampling or not --
  must be a finite number (no ``inf``, ``nan``, ``1e999``) of magnitude at most
  :data:`MAX_DATA_VALUE` (``1e12``; timestamps :data:`MAX_TIME`, ``1e19``): a wheel angle
  of ``1e300`` would make the whole run overflow.
- **order**: the timestamps of every sensor, not only the master's, must not decrease.
- **text**: a file containing NUL bytes is not a data file; a UTF-8 byte order mark at
  its start is skipped.
- **unreadable files** (permissions, a folder, an operating-system error) are a
  :class:`~navbook.io.DataFileError` naming the file and the reason.
"""

from __future__ import annotations

import array
import math
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navbook.io.errors import DataFileError, IndexStringError, excerpt
from navbook.io.indexstr import IndexPlan, _IndexFit, _short
from navbook.io.setup import Experiment, SensorSettings, _file_problem, _os_reason

__all__ = [
    "Reading", "Step", "SensorData", "StepIterator", "iter_steps", "read_steps", "count_steps",
    "load_sensor_data", "MAX_DATA_VALUE", "MAX_TIME",
]

_NUMERIC_START = frozenset(b"0123456789+-.")


class Reading:
    """One reading (one line of a data file) of one sensor.

    Attributes
    ----------
    label : str or None
        The line's label, when the index string maps it (element ``1`` on labelled lines).
    time : float
        The timestamp.
    data : tuple of (float or ndarray)
        ``data1, data2, ...``: a float for a scalar index element, a 1-D float array for a
        range element (possibly empty).
    line : int
        1-based line number in the data file.

    ``r["time"]``, ``r["label"]`` and ``r["data1"]`` (1-based, as in the toolbox's
    ``sensors(i).steps(j).data1``) also work; :meth:`as_dict` gives all fields.
    """

    __slots__ = ("label", "time", "data", "line")

    def __init__(self, label: str | None, time: float, data: tuple, line: int = 0) -> None:
        self.label = label
        self.time = time
        self.data = data
        self.line = line

    def __getitem__(self, key: str) -> Any:
        if key == "time":
            return self.time
        if key == "label":
            if self.label is None:
                raise KeyError("label (the index string does not map the label, element '1')")
            return self.label
        if key.startswith("data"):
            try:
                j = int(key[4:])
            except ValueError:
                j = 0
            if 1 <= j <= len(self.data):
                return self.data[j - 1]
        raise KeyError(f"{key!r} (fields: {', '.join(self.keys())})")

    def keys(self) -> list[str]:
        """Field names: ``label`` (when mapped), ``time``, ``data1`` ... ``dataN``."""
        head = ["label"] if self.label is not None else []
        return head + ["time"] + [f"data{j}" for j in range(1, len(self.data) + 1)]

    def as_dict(self) -> dict[str, Any]:
        """The fields as plain Python values (lists for vector fields), for JSON."""
        out: dict[str, Any] = {}
        if self.label is not None:
            out["label"] = self.label
        out["time"] = _py(self.time)
        for j, d in enumerate(self.data, start=1):
            if isinstance(d, np.ndarray):
                out[f"data{j}"] = [_py(v) for v in d.tolist()]
            else:
                out[f"data{j}"] = _py(d)
        return out

    def __repr__(self) -> str:
        parts = [f"label={self.label!r}"] if self.label is not None else []
        parts.append(f"time={_py(self.time)!r}")
        for j, d in enumerate(self.data, start=1):
            if isinstance(d, np.ndarray):
                shown = f"<{d.size} values>" if d.size > 6 else str(d.tolist())
                parts.append(f"data{j}={shown}")
            else:
                parts.append(f"data{j}={d!r}")
        return f"Reading({', '.join(parts)})"


def _py(v: float) -> float | int | None:
    """A float as the plain number JSON shows best (integral values as ints)."""
    v = float(v)
    if not math.isfinite(v):
        return None
    if v == math.floor(v) and abs(v) < 2**53:
        return int(v)
    return v


def _split_lines(data: bytes) -> list[bytes]:
    """Physical lines of a file (LF, CRLF or lone CR endings; no trailing empty line)."""
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    lines = data.split(b"\n")
    if lines and lines[-1] == b"":
        lines.pop()
    return lines


#: Bytes of a data file parsed at a time: the Python objects of one chunk (lines,
#: tokens: about 20 bytes per byte of a file of one-digit tokens) are all that exists at
#: once, whatever the file's size.
_CHUNK = 1 << 18
#: Largest magnitude of a data value (every token but the timestamp): no sensor reading
#: in the toolbox's units comes near it, and the arithmetic stays far from overflow.
MAX_DATA_VALUE = 1e12
#: Largest magnitude of a timestamp (room for nanoseconds since 1970).
MAX_TIME = 1e19


def _chunks(f: Any) -> Iterator[tuple[int, bytes, list[bytes]]]:
    """``(index of the first line, chunk bytes, lines)`` over whole lines of the binary
    file ``f``, read about ``_CHUNK`` bytes at a time (LF, CRLF or lone CR endings; no
    trailing empty line; a UTF-8 byte order mark at the start is dropped).

    Only about one chunk of the file is in memory at a time: a chunk ends after the last
    LF of what was read, or after a CR whose next byte was read too (so that a CRLF is
    never cut in two).
    """
    line0 = 0
    pending: list[bytes] = []  # read, not yet yielded
    first = True
    while True:
        block = f.read(_CHUNK)
        if first:
            first = False
            if block.startswith(b"\xef\xbb\xbf"):
                block = block[3:]
        if block:
            cut = max(block.rfind(b"\n"), block.rfind(b"\r", 0, len(block) - 1))
            if cut < 0:
                pending.append(block)
                continue
            pending.append(block[:cut + 1])
            chunk = b"".join(pending)
            pending = [block[cut + 1:]] if cut + 1 < len(block) else []
        else:
            chunk = b"".join(pending)
            pending = []
            if not chunk:
                return
        del block
        if b"\r" in chunk:
            chunk = chunk.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        lines = chunk.split(b"\n")
        if lines[-1] == b"":
            lines.pop()
        yield line0, chunk, lines
        line0 += len(lines)


def _open(sensor: SensorSettings) -> Any:
    """The sensor's data file opened for reading in binary (errors as DataFileError)."""
    try:
        return Path(sensor.datafile).open("rb")  # closed by the caller
    except OSError as e:
        _raise_read_error(sensor, e)


def _read_blocks(sensor: SensorSettings, f: Any) -> Iterator[tuple[int, bytes, list[bytes]]]:
    """:func:`_chunks` of ``f``, read errors as DataFileError."""
    try:
        yield from _chunks(f)
    except OSError as e:
        _raise_read_error(sensor, e)


def _is_number(tok: bytes) -> bool:
    if tok[0] not in _NUMERIC_START and tok[:1].lower() not in (b"n", b"i"):
        return False
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _tok_text(tok: bytes) -> str:
    return excerpt(tok, 24)


_LABEL_LIKE = re.compile(rb"[A-Za-z_][A-Za-z0-9_]{0,15}")
_LINE_STARTS = frozenset(bytes([c]) for c in b"0123456789+-.nNiI \t\f\v")


def _may_start_numeric(lines: list[bytes]) -> bool:
    """Whether a line may start with a number (or a blank): a fast test on the lines'
    first bytes before the line-by-line check."""
    return not _LINE_STARTS.isdisjoint({ln[:1] for ln in lines})


class _Buffer:
    """Numbers appended chunk by chunk into one buffer that grows in place.

    An ``array.array`` grows by reallocation (``mremap`` for large blocks: no copy), so
    the numbers of a whole file exist once, never as chunks plus their concatenation.
    """

    __slots__ = ("buf", "dtype")

    def __init__(self, dtype: type) -> None:
        self.dtype = np.dtype(dtype)
        self.buf = array.array({"f": "d", "i": "q" if self.dtype.itemsize == 8 else "i"}[
            self.dtype.kind])

    def append(self, a: NDArray) -> None:
        self.buf.frombytes(np.ascontiguousarray(a, dtype=self.dtype).data.cast("B"))

    def __len__(self) -> int:
        return len(self.buf)

    def finish(self) -> NDArray:
        """The numbers as one array, shape ``(n,)`` (a view of the buffer, no copy)."""
        buf, self.buf = self.buf, array.array(self.buf.typecode)
        return np.frombuffer(buf, dtype=self.dtype) if len(buf) else np.empty(0, self.dtype)


class _Parser:
    """Parses the lines of one sensor chunk by chunk into compact arrays."""

    def __init__(self, sensor: SensorSettings, source: str) -> None:
        self.sensor = sensor
        self.source = source
        self.ix = sensor.index
        self.labelled = bool(sensor.label)
        self.label_b = sensor.label.encode("utf-8")
        self.plans: dict[int, IndexPlan] = {}
        self.scalar_ok = all(self.ix.scalar_fields)
        self.n_data = self.ix.n_data
        self.phys = _Buffer(np.int64)
        self.times = _Buffer(float)
        self.ntok = _Buffer(np.int32)
        self.scalar = _Buffer(float)
        self.values = _Buffer(float)
        self.n_values = 0
        self.last: tuple[float, int] | None = None  # (time, line) of the previous line

    def fail(self, message: str, line: int, cls: type = DataFileError) -> None:
        raise cls(message, file=self.source, line=line + 1)

    def feed(self, line0: int, chunk: bytes, lines: list[bytes]) -> None:
        labelled, label_b = self.labelled, self.label_b
        lab_n = len(label_b) + 64
        rows: list[int] = []
        ntoks: list[int] = []
        tokens: list[bytes] = []
        extend, add_row, add_n = tokens.extend, rows.append, ntoks.append
        if labelled and label_b not in chunk:
            return
        for n, line in enumerate(lines):
            if labelled and label_b not in line[:lab_n] and line[:64].strip():
                continue  # cheap pre-filter: the label cannot be the first token
            toks = line.split()
            if not toks:
                continue
            if labelled:
                if toks[0] != label_b:
                    continue
                if len(toks) == 1:
                    self.fail(f"the line has the label {excerpt(self.sensor.label, 24)!r} but "
                              "no timestamp", line0 + n)
                extend(toks[1:])
            else:
                if not _is_number(toks[0]):
                    continue
                extend(toks)
            add_row(n)
            add_n(len(toks))
        if not rows:
            return
        vals = self._convert(tokens, chunk, lines, line0, rows)
        del tokens
        phys = np.asarray(rows, dtype=np.int64)
        ntok = np.asarray(ntoks, dtype=np.int32)
        nnum = ntok - (1 if labelled else 0)
        offs = np.zeros(len(rows), dtype=np.int64)
        np.cumsum(nnum[:-1], out=offs[1:])
        time_pos = np.empty(len(rows), dtype=np.int64)
        pos_mat = np.empty((len(rows), self.n_data), dtype=np.int64) if self.scalar_ok else None
        uniq, first_at, inverse = np.unique(ntok, return_index=True, return_inverse=True)
        for u in np.argsort(first_at).tolist():  # in file order: report the first line
            nt = int(uniq[u])
            members = inverse == u
            plan = self.plans.get(nt)
            if plan is None:
                try:
                    plan = self.ix.plan(nt, self.sensor.sdownsample)
                except _IndexFit as err:
                    self.fail(
                        f"index string {_short(self.ix.text)} (params.sensor{self.sensor.id}"
                        f".indexstr) does not fit the line: {err}",
                        line0 + rows[int(first_at[u])], IndexStringError)
                self.plans[nt] = plan
            time_pos[members] = plan.time
            if pos_mat is not None:
                pos_mat[members] = plan.data
        tidx = offs + time_pos
        times = vals[tidx]
        self._check_values(vals, times, tidx, offs, ntok, phys, lines, line0, rows)
        self._check_order(times, phys + line0)
        self.phys.append(phys + line0)
        self.times.append(times)
        if pos_mat is not None:
            self.scalar.append(vals[offs[:, None] + pos_mat])
        else:
            self.ntok.append(ntok)
            self.values.append(vals)
        self.n_values += len(vals)

    def _convert(self, tokens: list[bytes], chunk: bytes, lines: list[bytes], line0: int,
                 rows: list[int]) -> NDArray:
        if b"_" not in chunk:  # float() would read 1_3 as 13 (PEP 515)
            try:  # float() on bytes is the fastest converter here (faster than astype/loadtxt)
                return np.fromiter(map(float, tokens), dtype=float, count=len(tokens))
            except ValueError:
                pass
        first = 2 if self.labelled else 1
        for n in rows:  # find the culprit for the message
            toks = lines[n].split()
            for t, tok in enumerate(toks[first - 1:], start=first):
                try:
                    if b"_" in tok:
                        raise ValueError
                    float(tok)
                except ValueError:
                    self.fail(f"token {t} {_tok_text(tok)!r} is not a number", line0 + n)
        return np.fromiter(map(float, tokens), dtype=float, count=len(tokens))

    def _check_values(self, vals, times, tidx, offs, ntok, phys, lines, line0, rows) -> None:
        """Every token finite and within bounds (timestamps: ``MAX_TIME``, others:
        ``MAX_DATA_VALUE``), used by the index string or not."""
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(vals) <= MAX_DATA_VALUE)
            bad[tidx] = ~(np.abs(times) <= MAX_TIME)
        if not bad.any():
            return
        k = int(np.argmax(bad))
        i = int(np.searchsorted(offs, k, side="right")) - 1
        n = rows[i]
        shift = 2 if self.labelled else 1
        p = k - int(offs[i])  # numeric position on the line
        tok = lines[n].split()[p + shift - 1]
        v = float(vals[k])
        if k == int(tidx[i]):
            if not math.isfinite(v):
                self.fail(f"the timestamp is {v}, not a finite number", line0 + n)
            self.fail(f"the timestamp {_tok_text(tok)} is out of range (|t| > {MAX_TIME:g})",
                      line0 + n)
        what = ""
        plan = self.plans[int(ntok[i])]
        for j, dp in enumerate(plan.data):
            if np.any(np.atleast_1d(dp) == p):
                what = f"field data{j + 1} of sensor {self.sensor.id}"
                if self.sensor.id == 1:
                    what += ", the wheel encoders"
                break
        where = f" ({what})" if what else ""
        if not math.isfinite(v):
            self.fail(f"token {p + shift} {_tok_text(tok)!r}{where} is not a finite number",
                      line0 + n)
        self.fail(f"token {p + shift} {_tok_text(tok)!r}{where} is out of range (|value| > "
                  f"{MAX_DATA_VALUE:g})", line0 + n)

    def _check_order(self, times: NDArray, lines: NDArray) -> None:
        """Timestamps must not decrease (every sensor, master or not)."""
        if self.last is not None and len(times) and times[0] < self.last[0]:
            self._decreasing(float(times[0]), int(lines[0]), *self.last)
        if len(times) > 1:
            dec = times[1:] < times[:-1]
            if dec.any():
                j = int(np.argmax(dec)) + 1
                self._decreasing(float(times[j]), int(lines[j]), float(times[j - 1]),
                                 int(lines[j - 1]))
        if len(times):
            self.last = (float(times[-1]), int(lines[-1]))

    def _decreasing(self, t: float, line: int, t0: float, line0: int) -> None:
        s = self.sensor
        self.fail(
            f"timestamp {_py(t)} is earlier than {_py(t0)} on line {line0 + 1}: the "
            f"timestamps of sensor {s.id} ({excerpt(s.name or s.label or 'unlabelled', 30)}) "
            "must not decrease", line)

    def finish(self, n_lines: int) -> SensorData:
        d = SensorData.__new__(SensorData)
        d.sensor = self.sensor
        d.path = self.sensor.datafile
        d.source = self.source
        d.n_lines = n_lines
        d._plans = self.plans
        d.phys = self.phys.finish()
        d.times = self.times.finish()
        if self.scalar_ok:
            d.scalar = (self.scalar.finish().reshape(-1, self.n_data) if self.n_data
                        else np.empty((len(d.phys), 0)))
            d.values = d.offsets = d.ntok = None
        else:
            d.scalar = None
            d.ntok = self.ntok.finish()
            d.values = self.values.finish()
            nnum = d.ntok.astype(np.int64) - (1 if self.labelled else 0)
            d.offsets = np.zeros(len(nnum), dtype=np.int64)
            if len(nnum) > 1:
                np.cumsum(nnum[:-1], out=d.offsets[1:])
        d._has_label = self.ix.has_label
        d._block = -1
        d._brows = d._btimes = d._bphys = None
        return d


_BLOCK = 4096


class SensorData:
    """The lines of one sensor in its data file, parsed once into compact arrays.

    Parameters
    ----------
    sensor : SensorSettings
    lines : list of bytes, optional
        The file's physical lines (read from ``sensor.datafile`` when omitted).
    source : str, optional
        How to name the file in error messages (default: its path).

    Attributes
    ----------
    phys : ndarray of int, shape (n,)
        0-based physical line index of each of the sensor's lines.
    times : ndarray, shape (n,)
        Their timestamps (non-decreasing).
    scalar : ndarray, shape (n, n_data), or None
        All data fields of all lines when every field is a scalar (the fast path of
        :meth:`Step.array`), else ``None``.

    Notes
    -----
    Memory: the file is parsed in chunks of about a megabyte, and only numbers are kept
    (8 bytes per data field and timestamp, 8 per line for its position; for vector fields
    every numeric token and the line's token count and offset) -- no Python object per
    line. :class:`Reading` objects are built on demand and not kept.

    Raises
    ------
    DataFileError
        A non-numeric, non-finite or out-of-range token, a line with a label but no
        timestamp, timestamps that decrease.
    IndexStringError
        An index beyond the end of a line (message names data file and line).
    """

    sensor: SensorSettings
    phys: NDArray
    times: NDArray
    scalar: NDArray | None

    def __init__(
        self, sensor: SensorSettings, lines: list[bytes] | None = None, source: str | None = None
    ) -> None:
        src = source if source is not None else str(sensor.datafile)
        p = _Parser(sensor, src)
        if lines is None:
            n = 0
            with _open(sensor) as f:
                for line0, chunk, part in _read_blocks(sensor, f):
                    p.feed(line0, chunk, part)
                    n = line0 + len(part)
        else:
            p.feed(0, b"\n".join(lines), list(lines))
            n = len(lines)
        self.__dict__.update(p.finish(n).__dict__)

    def __len__(self) -> int:
        return len(self.phys)

    def _load_block(self, b: int) -> None:
        s = b * _BLOCK
        e = s + _BLOCK
        self._block = b
        self._bread: dict[int, Reading] = {}
        self._btimes = self.times[s:e].tolist()
        self._bphys = self.phys[s:e].tolist()
        self._brows = ([tuple(r) for r in self.scalar[s:e].tolist()]
                       if self.scalar is not None else None)

    def reading(self, i: int) -> Reading:
        """The :class:`Reading` of the sensor's ``i``-th line (0-based)."""
        b, k = divmod(i, _BLOCK)
        if b != self._block:
            self._load_block(b)
        got = self._bread.get(k)
        if got is not None:  # the same object for a boundary line read by two steps
            return got
        if self._brows is not None:  # all fields scalar: rows converted in bulk
            data = self._brows[k]
        else:
            plan = self._plans[int(self.ntok[i])]
            off = int(self.offsets[i])
            vals = self.values
            data = tuple(
                vals[off + p] if isinstance(p, np.ndarray) else float(vals[off + p])
                for p in plan.data
            )
        r = Reading(self.sensor.label if self._has_label else None, self._btimes[k], data,
                    self._bphys[k] + 1)
        self._bread[k] = r
        return r

    def check_monotonic(self) -> None:
        """Raise :class:`DataFileError` where a timestamp is earlier than the one before
        (checked while parsing; kept for callers)."""
        if len(self.times) < 2:
            return
        dec = self.times[1:] < self.times[:-1]
        if dec.any():
            j = int(np.argmax(dec)) + 1
            p = _Parser(self.sensor, self.source)
            p._decreasing(float(self.times[j]), int(self.phys[j]), float(self.times[j - 1]),
                          int(self.phys[j - 1]))


def _raise_read_error(sensor: SensorSettings, e: OSError) -> Any:
    if isinstance(e, FileNotFoundError):
        raise DataFileError(
            f"not found (params.sensor{sensor.id}.datafile)", file=sensor.datafile
        ) from None
    if isinstance(e, IsADirectoryError):
        raise DataFileError("is a folder, not a data file", file=sensor.datafile) from None
    # permissions, a file name used as a folder, I/O errors, ...
    raise DataFileError(
        f"cannot be read ({_os_reason(e)}; params.sensor{sensor.id}.datafile)",
        file=sensor.datafile,
    ) from None


class _StepPlan:
    """Every step's lines, computed at once: step ``k`` reads master line ``k - 1`` and
    lines ``rows[sid][0][k-1] .. rows[sid][1][k-1] - 1`` of each other sensor."""

    def __init__(self, master: int, times: NDArray, rows: dict[int, tuple[NDArray, NDArray]],
                 eof_step: int, eof_sensor: int) -> None:
        self.master = master
        self.times = times
        self.rows = rows
        self.eof_step = eof_step
        self.eof_sensor = eof_sensor
        cols = {sid: 1 + 2 * n for n, sid in enumerate(rows)}
        self.layout = [(sid, cols.get(sid, -1)) for sid in sorted([master, *rows])]


def _plan_steps(exp: Experiment, data: dict[int, SensorData], order: list[int]
                ) -> _StepPlan | None:
    """The stepping rules of :class:`StepIterator` vectorised, for the common case: no
    temporal downsampling. Returns ``None`` (step one at a time) otherwise, or when two
    master readings share a timestamp (where the rules need the sequential form).

    Each sensor's timestamps are sorted, so the line that ends step ``k`` is the first at
    or after ``t_k``, ``J_k = searchsorted(times, t_k)``; the next step starts there
    (``isrelative``, or a line later than ``t_k``) or just after it (a line at ``t_k``).
    """
    if any(s.tdownsample != 1 for s in exp.sensors.values()):
        return None
    m = order[0]
    T = data[m].times
    if len(T) > 1 and not bool(np.all(T[1:] > T[:-1])):
        return None
    eof_step, eof_sensor = len(T) + 1, m
    rows: dict[int, tuple[NDArray, NDArray]] = {}
    for sid in order[1:]:
        ts = data[sid].times
        nl = len(ts)
        J = np.searchsorted(ts, T, side="left")
        inside = J < nl
        if exp.sensors[sid].isrelative:
            d = np.zeros(len(T), dtype=np.int64)
            stop = J + 1
        else:
            d = np.zeros(len(T), dtype=np.int64)
            d[inside] = ts[J[inside]] == T[inside]
            stop = J + d
        start = np.empty_like(J)
        if len(J):
            start[0] = 0
            start[1:] = J[:-1] + d[:-1]
        if not inside.all():
            k = int(np.argmin(inside)) + 1
            if k < eof_step:
                eof_step, eof_sensor = k, sid
        rows[sid] = (start, stop)
    return _StepPlan(m, T, rows, eof_step, eof_sensor)


def _take(a: NDArray, rows: range | list[int]) -> NDArray:
    """The rows of ``a`` a step read (a copy)."""
    if isinstance(rows, range):
        return a[rows.start:rows.stop].copy()
    return a[np.asarray(rows, dtype=np.intp)]


class _SensorMap(Mapping):
    """``step.sensors``: sensor id -> list of readings, built on first access."""

    __slots__ = ("_step",)

    def __init__(self, step: Step) -> None:
        self._step = step

    def __getitem__(self, sid: int) -> list[Reading]:
        return self._step.readings(sid)

    def __iter__(self):
        return iter(self._step._rows)

    def __len__(self) -> int:
        return len(self._step._rows)

    def __repr__(self) -> str:
        items = self._step._rows.items()
        return "{" + ", ".join(f"{k}: <{len(v)} readings>" for k, v in items) + "}"


class Step:
    """The readings of all sensors in one step (toolbox ``readonestep``).

    Attributes
    ----------
    k : int
        1-based step number.
    time : float
        Timestamp ``t_k`` of the master sensor's reading.
    sensors : Mapping[int, list[Reading]]
        Readings of each sensor in this step, in file order (built on first access).

    Notes
    -----
    Fast path: :meth:`array` returns the data fields of a sensor's readings as one
    ``(n_readings, n_fields)`` array (all fields scalar, e.g. encoders), :meth:`times` their
    timestamps, :meth:`count` their number -- without creating :class:`Reading` objects.
    """

    __slots__ = ("k", "time", "_rows", "_data", "_cache", "master")

    def __init__(self, k: int, time: float, master: int, rows: dict[int, range | list[int]],
                 data: dict[int, SensorData]) -> None:
        self.k = k
        self.time = time
        self.master = master
        self._rows = rows
        self._data = data
        self._cache: dict[int, list[Reading]] = {}

    @property
    def sensors(self) -> Mapping[int, list[Reading]]:
        return _SensorMap(self)

    def readings(self, sensor_id: int) -> list[Reading]:
        """The readings of one sensor in this step (empty list when it has none)."""
        got = self._cache.get(sensor_id)
        if got is None:
            rows = self._rows[sensor_id]
            make = self._data[sensor_id].reading
            got = self._cache[sensor_id] = [make(i) for i in rows]
        return got

    def count(self, sensor_id: int) -> int:
        """Number of readings of a sensor in this step."""
        return len(self._rows[sensor_id])

    def times(self, sensor_id: int) -> NDArray[np.float64]:
        """Timestamps of a sensor's readings, shape ``(n_readings,)``."""
        return _take(self._data[sensor_id].times, self._rows[sensor_id])

    def array(self, sensor_id: int) -> NDArray[np.float64]:
        """Data fields of a sensor's readings as one array (fast path).

        Returns
        -------
        ndarray, shape (n_readings, n_fields)
            Column ``j`` is field ``data{j+1}``; e.g. for encoders read with ``'1,2,4,3'``
            the columns are the left and right wheel angles.

        Raises
        ------
        ValueError
            When a field of the sensor is a vector (use :meth:`readings` then).
        """
        d = self._data[sensor_id]
        if d.scalar is None:
            raise ValueError(
                f"sensor {sensor_id} has vector fields (index string {d.sensor.indexstr!r}); "
                "use step.sensors[...] for its readings"
            )
        return _take(d.scalar, self._rows[sensor_id])

    def as_dict(self) -> dict[str, Any]:
        """``{"step": k, "sensors": {"1": [reading, ...], ...}}`` with plain values (JSON)."""
        return {
            "step": self.k,
            "sensors": {str(s): [r.as_dict() for r in self.readings(s)] for s in self._rows},
        }

    def __repr__(self) -> str:
        counts = ", ".join(f"{s}: {len(r)}" for s, r in self._rows.items())
        return f"Step(k={self.k}, time={_py(self.time)!r}, readings={{{counts}}})"


class StepIterator(Iterator[Step]):
    """Iterator over the steps of an experiment; see :func:`iter_steps`.

    Attributes
    ----------
    data : dict[int, SensorData]
        The parsed lines of each sensor.
    k : int
        Number of steps read so far (including skipped ones).
    eof : tuple of (int, int) or None
        ``(step, sensor id)`` of the end of file that ended the run, once it has.
    """

    def __init__(self, exp: Experiment, start: int = 1, steps: int | None = None) -> None:
        if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or start < 1:
            raise ValueError(f"start must be an integer >= 1, got {start!r}")
        if steps is not None and (
            isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0
        ):
            raise ValueError(f"steps must be None or an integer >= 0, got {steps!r}")
        self.exp = exp
        self.start = int(start)
        self.steps = None if steps is None else int(steps)
        self.k = 0
        self.returned = 0
        self.eof: tuple[int, int] | None = None
        self.data = load_sensor_data(exp)
        self._cur = {sid: 0 for sid in exp.sensors}  # index of each sensor's next line
        self._order = [exp.master] + [s for s in sorted(exp.sensors) if s != exp.master]
        self._done = False
        self._plan = _plan_steps(exp, self.data, self._order)
        self._pblock = -1
        self._prows: list[tuple] = []

    def __iter__(self) -> StepIterator:
        return self

    def _read_step(self) -> Step | None:
        exp = self.exp
        cur = self._cur
        k = self.k + 1
        rows: dict[int, range] = {}
        # master sensor: skip tdownsample - 1 physical lines, then read its next line
        m = exp.master
        md = self.data[m]
        n = exp.sensors[m].tdownsample
        i = cur[m]
        if n > 1 and i < len(md.phys):
            p = (int(md.phys[i - 1]) + 1 if i > 0 else 0) + n - 1
            i = int(np.searchsorted(md.phys, p, side="left"))
        if i >= len(md.phys):
            self.eof = (k, m)
            return None
        tk = float(md.times[i])
        cur[m] = i + 1
        rows[m] = range(i, i + 1)
        for sid in self._order[1:]:
            s = exp.sensors[sid]
            d = self.data[sid]
            phys, times = d.phys, d.times
            nl = len(phys)
            i = cur[sid]
            n = s.tdownsample
            got: range | list[int]
            if n == 1:  # times are sorted: the first line at or after t_k
                j = max(i, int(np.searchsorted(times, tk, side="left")))
                got = range(i, j + 1)
            else:  # the lines read: i, then the first line n physical lines further, ...
                j = i
                got = []
                while j < nl:
                    got.append(j)
                    if times[j] >= tk:
                        break
                    j = int(np.searchsorted(phys, phys[j] + n, side="left"))
            if j >= nl:
                self.eof = (k, sid)
                return None
            t = float(times[j])
            if s.isrelative:
                cur[sid] = j
            elif t > tk:
                got = got[:-1]
                cur[sid] = j
            else:
                cur[sid] = j + 1 if n == 1 else int(
                    np.searchsorted(phys, phys[j] + n, side="left"))
            rows[sid] = got
        self.k = k
        return Step(k, tk, m, {sid: rows[sid] for sid in sorted(rows)}, self.data)

    def _planned_step(self) -> Step | None:
        """The next step from the precomputed plan (see :func:`_plan_steps`)."""
        plan = self._plan
        k = self.k + 1
        if k >= plan.eof_step:
            self.eof = (plan.eof_step, plan.eof_sensor)
            return None
        b, j = divmod(k - 1, _BLOCK)
        if b != self._pblock:
            self._pblock = b
            lo, hi = b * _BLOCK, (b + 1) * _BLOCK
            cols = [plan.times[lo:hi].tolist()]
            for start, stop in plan.rows.values():
                cols.append(start[lo:hi].tolist())
                cols.append(stop[lo:hi].tolist())
            self._prows = list(zip(*cols, strict=True))
        got = self._prows[j]
        rows: dict[int, range] = {}
        for sid, n in plan.layout:  # sensors in id order; n: column of start, or -1
            rows[sid] = range(k - 1, k) if n < 0 else range(got[n], got[n + 1])
        self.k = k
        return Step(k, got[0], plan.master, rows, self.data)

    def __next__(self) -> Step:
        if self._plan is not None and self.k < self.start - 1:  # skip without building
            self.k = min(self.start - 1, self._plan.eof_step - 1)
        while not self._done:
            if self.steps is not None and self.returned >= self.steps:
                break
            step = self._read_step() if self._plan is None else self._planned_step()
            if step is None:
                break
            if step.k < self.start:
                continue
            self.returned += 1
            return step
        self._done = True
        raise StopIteration


def load_sensor_data(exp: Experiment) -> dict[int, SensorData]:
    """Read and parse every sensor's data file once (each file read only once).

    Each file is parsed in chunks by every sensor that reads it, then released: the
    memory it takes is its bytes while it is parsed plus the numbers kept (see
    :class:`SensorData`).

    Returns
    -------
    dict[int, SensorData]

    Raises
    ------
    DataFileError
        A missing, unreadable, empty or binary file, a sensor without lines, a line
        missing its label (see the module docstring), decreasing timestamps, a
        non-numeric, non-finite or out-of-range token.
    IndexStringError
        An index string that does not fit a line.
    """
    readers: dict[Path, list[SensorSettings]] = {}
    for sid in sorted(exp.sensors):
        s = exp.sensors[sid]
        key = Path(s.datafile)
        if key not in readers:
            problem = _file_problem(key)
            if problem is not None:
                line = exp.lines.get(f"sensor{sid}.datafile")
                where = f"{exp.path}, line {line}" if exp.path and line else (
                    str(exp.path) if exp.path else "the experiment's settings")
                raise DataFileError(
                    f"{problem} (named by params.sensor{sid}.datafile in {where}; data files "
                    f"are looked for relative to the setup file's folder {exp.base_dir})",
                    file=key,
                )
        readers.setdefault(key, []).append(s)
    data: dict[int, SensorData] = {}
    for key, sensors in readers.items():
        for s, d in zip(sensors, _parse_file(key, sensors), strict=True):
            data[s.id] = d
    order = [exp.master] + [s for s in sorted(exp.sensors) if s != exp.master]
    for sid in order:  # checked while parsing; the master's problems are reported first
        data[sid].check_monotonic()
    return {sid: data[sid] for sid in sorted(data)}


def _parse_file(key: Path, sensors: list[SensorSettings]) -> list[SensorData]:
    """Parse one data file for every sensor that reads it."""
    f = _open(sensors[0])
    with f:
        try:  # a first pass for NUL bytes: reported before anything else
            for block in iter(lambda: f.read(1 << 20), b""):
                if b"\x00" in block:
                    raise DataFileError("is not a text file (it contains NUL bytes)",
                                        file=key)
            f.seek(0)
        except OSError as e:
            _raise_read_error(sensors[0], e)
        return _parse_chunks(key, sensors, _read_blocks(sensors[0], f))


def _parse_chunks(key: Path, sensors: list[SensorSettings],
                  chunks: Iterator[tuple[int, bytes, list[bytes]]]) -> list[SensorData]:
    """:func:`_parse_file` on the file's chunks."""
    source = str(key)
    parsers = [_Parser(s, source) for s in sensors]
    all_labelled = all(s.label for s in sensors)
    labels = ", ".join(repr(excerpt(s.label, 24)) for s in sensors)
    firsts: list[bytes] = []
    n_lines = 0
    nonblank = False
    for line0, chunk, lines in chunks:
        if not nonblank:
            nonblank = bool(chunk.strip())
        if len(firsts) < 2000:
            firsts.extend(t for ln in lines[:2000] for t in ln.split(None, 1)[:1])
        if all_labelled and _may_start_numeric(lines):  # a numeric first token: no label
            for n, line in enumerate(lines):
                toks = line.split(None, 1)
                if toks and _is_number(toks[0]):
                    raise DataFileError(
                        f"the line has no label (it starts with the number "
                        f"{_tok_text(toks[0])!r}); expected a label: {labels}",
                        file=key, line=line0 + n + 1,
                    )
        for p in parsers:
            p.feed(line0, chunk, lines)
        n_lines = line0 + len(lines)
    if not nonblank:
        raise DataFileError(
            "the file is empty (no line to read; sensors "
            + ", ".join(str(s.id) for s in sensors) + " read it)",
            file=key,
        )
    out = []
    for s, p in zip(sensors, parsers, strict=True):
        d = p.finish(n_lines)
        if len(d) == 0:
            what = (f"with the label {excerpt(s.label, 24)!r}" if s.label
                    else "starting with a number")
            found = sorted({t.decode("ascii") for t in firsts if _LABEL_LIKE.fullmatch(t)})
            shown = ", ".join(found[:5]) + (", ..." if len(found) > 5 else "")
            raise DataFileError(
                f"has no line {what} for sensor {s.id} (labels found: {shown or 'none'})",
                file=s.datafile,
            )
        out.append(d)
    return out


def iter_steps(exp: Experiment, start: int = 1, steps: int | None = None) -> StepIterator:
    """Iterate over the steps of an experiment (toolbox ``readonestep`` in a loop).

    Parameters
    ----------
    exp : Experiment
        From :func:`navbook.io.read_setup` or :func:`navbook.datasets.load`.
    start : int
        First step returned, 1-based: ``start - 1`` steps are read and skipped.
        (The original ``openfiles`` skips ``start - 2`` steps, so its ``start`` 1 and 2
        both begin at step 1; pass ``max(start - 1, 1)`` to reproduce it.)
    steps : int or None
        At most this many steps are returned (``None``: until end of file).

    Returns
    -------
    StepIterator
        Yields :class:`Step` objects; after the run ``.eof`` tells which sensor's end of
        file ended it.

    Raises
    ------
    DataFileError, IndexStringError
        Malformed data files (raised when the iterator is created: every file is parsed
        up front, once).

    Notes
    -----
    Missing labels: when every sensor that reads a file has a label, a line of that file
    starting with a number is an error (``the line has no label``), where the original
    toolbox skips it. Such a line is almost always a reading that lost its label, and
    skipping it would silently move the step boundaries; give an unlabelled stream its
    own sensor (``label = ''``) or remove it. Every token a sensor reads must be a finite
    number of sane magnitude; no token may contain ``_``; no sensor's timestamps may
    decrease. See :mod:`navbook.io.data`.
    """
    return StepIterator(exp, start, steps)


def read_steps(exp: Experiment, start: int = 1, steps: int | None = None) -> list[Step]:
    """All steps of :func:`iter_steps` as a list."""
    return list(iter_steps(exp, start, steps))


def count_steps(exp: Experiment) -> int:
    """Number of steps the data files provide (until the first end of file)."""
    it = iter_steps(exp)
    n = 0
    for _ in it:
        n += 1
    return n
