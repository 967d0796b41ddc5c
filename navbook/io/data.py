"""Sensor data files and master-sensor stepping (toolbox ``readoneline``/``readonestep``).

Each data file is read and split into lines once; the lines of each sensor's label are
converted to numbers in one numpy call. Stepping then only moves integer cursors, and the
:class:`Reading` objects of a step are built when they are first looked at, so skipping
steps (``start``) or using the array fast path (:meth:`Step.array`) costs almost nothing.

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
  extras are refused: digit separators (``1_3``), and in the data fields of sensor 1 (the
  wheel encoders by the toolbox's convention) the non-finite values ``inf``, ``nan``,
  ``infinity`` -- a wheel angle of ``inf`` makes the whole pose ``nan``. Timestamps must be
  finite for every sensor. Other sensors' data fields may hold ``inf``/``nan`` (the
  extraction functions reject what they cannot use, naming the reading).
- **unreadable files** (permissions, a folder, an operating-system error) are a
  :class:`~navbook.io.DataFileError` naming the file and the reason.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navbook.io.errors import DataFileError, IndexStringError
from navbook.io.indexstr import IndexPlan, _IndexFit, _short
from navbook.io.setup import Experiment, SensorSettings, _file_problem, _os_reason

__all__ = [
    "Reading", "Step", "SensorData", "StepIterator", "iter_steps", "read_steps", "count_steps",
    "load_sensor_data",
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


def _is_number(tok: bytes) -> bool:
    if tok[0] not in _NUMERIC_START and tok[:1].lower() not in (b"n", b"i"):
        return False
    try:
        float(tok)
    except ValueError:
        return False
    return True


class SensorData:
    """The lines of one sensor in its data file, parsed once.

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
        Their timestamps.
    scalar : ndarray, shape (n, n_data), or None
        All data fields of all lines when every field is a scalar (the fast path of
        :meth:`Step.array`), else ``None``.

    Raises
    ------
    DataFileError
        A non-numeric token, a line with a label but no timestamp.
    IndexStringError
        An index beyond the end of a line (message names data file and line).
    """

    def __init__(
        self, sensor: SensorSettings, lines: list[bytes] | None = None, source: str | None = None
    ) -> None:
        self.sensor = sensor
        self.path = sensor.datafile
        self.source = source if source is not None else str(sensor.datafile)
        if lines is None:
            lines = _split_lines(_read_bytes(sensor))
        self.n_lines = len(lines)
        ix = sensor.index
        labelled = bool(sensor.label)
        label_b = sensor.label.encode("utf-8")
        rows: list[int] = []
        ntoks: list[int] = []
        tokens: list[bytes] = []
        for n, line in enumerate(lines):
            if labelled and label_b not in line[: len(label_b) + 64] and line[:64].strip():
                continue  # cheap pre-filter: the label cannot be the first token
            toks = line.split()
            if not toks:
                continue
            if labelled:
                if toks[0] != label_b:
                    continue
                if len(toks) == 1:
                    raise DataFileError(
                        f"the line has the label {sensor.label!r} but no timestamp",
                        file=self.source, line=n + 1,
                    )
                tokens.extend(toks[1:])
            else:
                if not _is_number(toks[0]):
                    continue
                tokens.extend(toks)
            rows.append(n)
            ntoks.append(len(toks))
        self.phys = np.asarray(rows, dtype=np.intp)
        self.ntok = np.asarray(ntoks, dtype=np.intp)
        nnum = self.ntok - (1 if labelled else 0)
        self.offsets = np.zeros(len(rows), dtype=np.intp)
        if len(rows) > 1:
            np.cumsum(nnum[:-1], out=self.offsets[1:])
        self.values = self._convert(tokens, lines, labelled)
        # resolve the index string once per distinct token count
        self._plans: dict[int, IndexPlan] = {}
        time_pos = np.empty(len(rows), dtype=np.intp)
        scalar_ok = all(ix.scalar_fields)
        n_data = ix.n_data
        pos_mat = np.empty((len(rows), n_data), dtype=np.intp) if scalar_ok else None
        if len(rows):
            uniq, first_at, inverse = np.unique(
                self.ntok, return_index=True, return_inverse=True
            )
            for u in np.argsort(first_at).tolist():  # in file order: report the first line
                nt = int(uniq[u])
                members = inverse == u
                try:
                    plan = ix.plan(nt, sensor.sdownsample)
                except _IndexFit as err:
                    first = int(self.phys[np.argmax(members)])
                    raise IndexStringError(
                        f"index string {_short(ix.text)} (params.sensor{sensor.id}.indexstr) does "
                        f"not fit the line: {err}",
                        file=self.source, line=first + 1, kind="data file",
                    ) from None
                self._plans[nt] = plan
                time_pos[members] = plan.time
                if pos_mat is not None:
                    pos_mat[members] = plan.data
        self.times = self.values[self.offsets + time_pos] if len(rows) else np.empty(0)
        bad = ~np.isfinite(self.times)
        if bad.any():
            j = int(np.argmax(bad))
            raise DataFileError(
                f"the timestamp is {self.times[j]}, not a finite number",
                file=self.source, line=int(self.phys[j]) + 1,
            )
        if pos_mat is not None and len(rows):
            self.scalar = self.values[self.offsets[:, None] + pos_mat]
        elif pos_mat is not None:
            self.scalar = np.empty((0, n_data))
        else:
            self.scalar = None
        if sensor.id == 1 and len(rows):
            self._check_finite_fields(lines, labelled)
        self._phys_list = self.phys.tolist()
        self._times_list = self.times.tolist()
        self._readings: dict[int, Reading] = {}
        self._scalar_rows: list[tuple] | None = None

    def _convert(self, tokens: list[bytes], lines: list[bytes], labelled: bool) -> NDArray:
        if not tokens:
            return np.empty(0)
        if b"_" not in b"".join(tokens):  # float() would read 1_3 as 13 (PEP 515)
            try:  # float() on bytes is the fastest converter here (faster than astype/loadtxt)
                return np.fromiter(map(float, tokens), dtype=float, count=len(tokens))
            except ValueError:
                pass
        # find the culprit for the message
        for n in self.phys.tolist():
            toks = lines[n].split()
            for t, tok in enumerate(toks[1:] if labelled else toks, start=2 if labelled else 1):
                try:
                    if b"_" in tok:
                        raise ValueError
                    float(tok)
                except ValueError:
                    raise DataFileError(
                        f"token {t} {tok.decode('utf-8', 'replace')!r} is not a number",
                        file=self.source, line=n + 1,
                    ) from None
        raise DataFileError("cannot read the numbers", file=self.source)  # pragma: no cover

    def _check_finite_fields(self, lines: list[bytes], labelled: bool) -> None:
        """Sensor 1 (the wheel encoders): its data fields must be finite numbers."""
        if np.isfinite(self.values).all():
            return
        shift = 2 if labelled else 1  # numeric position p -> 1-based token p + shift
        if self.scalar is not None:
            bad = ~np.isfinite(self.scalar)
            if not bad.any():
                return
            i, j = (int(v) for v in np.argwhere(bad)[0])
            pos = self._plans[int(self.ntok[i])].data[j]
            row, field_no = i, j + 1
        else:
            row = field_no = pos = None
            for i in range(len(self.phys)):
                off = int(self.offsets[i])
                for j, p in enumerate(self._plans[int(self.ntok[i])].data):
                    ps = np.atleast_1d(p)
                    vals = self.values[off + ps]
                    if not np.isfinite(vals).all():
                        row, field_no = i, j + 1
                        pos = int(ps[int(np.argmax(~np.isfinite(vals)))])
                        break
                if row is not None:
                    break
            if row is None:
                return
        n = int(self.phys[row])
        tok = lines[n].split()[pos + shift - 1].decode("utf-8", "replace")
        raise DataFileError(
            f"token {pos + shift} {tok!r} (field data{field_no} of sensor 1, the wheel "
            "encoders) is not a finite number",
            file=self.source, line=n + 1,
        )

    def __len__(self) -> int:
        return len(self._phys_list)

    def reading(self, i: int) -> Reading:
        """The :class:`Reading` of the sensor's ``i``-th line (0-based, cached)."""
        r = self._readings.get(i)
        if r is not None:
            return r
        plan = self._plans[int(self.ntok[i])]
        if self.scalar is not None:  # all fields scalar: rows converted once, in bulk
            rows = self._scalar_rows
            if rows is None:
                rows = self._scalar_rows = [tuple(r) for r in self.scalar.tolist()]
            data = rows[i]
        else:
            off = int(self.offsets[i])
            vals = self.values
            data = tuple(
                vals[off + p] if isinstance(p, np.ndarray) else float(vals[off + p])
                for p in plan.data
            )
        r = Reading(self.sensor.label if plan.label else None, self._times_list[i], data,
                    self._phys_list[i] + 1)
        self._readings[i] = r
        return r

    def check_monotonic(self) -> None:
        """Raise :class:`DataFileError` where a timestamp is earlier than the one before."""
        if len(self.times) < 2:
            return
        dec = np.diff(self.times) < 0
        if dec.any():
            j = int(np.argmax(dec)) + 1
            raise DataFileError(
                f"timestamp {_py(self.times[j])} is earlier than {_py(self.times[j - 1])} on "
                f"line {int(self.phys[j - 1]) + 1}: the master sensor's (sensor "
                f"{self.sensor.id}) timestamps must not decrease",
                file=self.source, line=int(self.phys[j]) + 1,
            )


def _read_bytes(sensor: SensorSettings) -> bytes:
    try:
        return Path(sensor.datafile).read_bytes()
    except FileNotFoundError:
        raise DataFileError(
            f"not found (params.sensor{sensor.id}.datafile)", file=sensor.datafile
        ) from None
    except IsADirectoryError:
        raise DataFileError("is a folder, not a data file", file=sensor.datafile) from None
    except OSError as e:  # permissions, a file name used as a folder, I/O errors, ...
        raise DataFileError(
            f"cannot be read ({_os_reason(e)}; params.sensor{sensor.id}.datafile)",
            file=sensor.datafile,
        ) from None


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

    def __init__(self, k: int, time: float, master: int, rows: dict[int, list[int]],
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
        return self._data[sensor_id].times[self._rows[sensor_id]]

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
        return d.scalar[self._rows[sensor_id]]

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
        self._pos = {sid: 0 for sid in exp.sensors}
        self._order = [exp.master] + [s for s in sorted(exp.sensors) if s != exp.master]
        self._done = False

    def __iter__(self) -> StepIterator:
        return self

    def _read_step(self) -> Step | None:
        exp = self.exp
        pos = self._pos
        k = self.k + 1
        rows: dict[int, list[int]] = {}
        # master sensor
        m = exp.master
        md = self.data[m]
        p = pos[m] + exp.sensors[m].tdownsample - 1
        i = bisect_left(md._phys_list, p)
        if i >= len(md._phys_list):
            self.eof = (k, m)
            return None
        tk = md._times_list[i]
        pos[m] = md._phys_list[i] + 1
        rows[m] = [i]
        for sid in self._order[1:]:
            s = exp.sensors[sid]
            d = self.data[sid]
            phys, times = d._phys_list, d._times_list
            n = s.tdownsample
            nl = len(phys)
            i = bisect_left(phys, pos[sid])
            got: list[int] = []
            while True:
                if i >= nl:
                    self.eof = (k, sid)
                    return None
                got.append(i)
                t = times[i]
                if t >= tk:
                    break
                i = i + 1 if n == 1 else bisect_left(phys, phys[i] + n, i + 1)
            if s.isrelative:
                pos[sid] = phys[i]
            elif t > tk:
                got.pop()
                pos[sid] = phys[i]
            else:
                pos[sid] = phys[i] + n
            rows[sid] = got
        self.k = k
        return Step(k, tk, m, {sid: rows[sid] for sid in sorted(rows)}, self.data)

    def __next__(self) -> Step:
        while not self._done:
            if self.steps is not None and self.returned >= self.steps:
                break
            step = self._read_step()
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

    Returns
    -------
    dict[int, SensorData]

    Raises
    ------
    DataFileError
        A missing, unreadable or empty file, a sensor without lines, a line missing its
        label (see the module docstring), decreasing master timestamps, a non-numeric
        token, a non-finite encoder value.
    IndexStringError
        An index string that does not fit a line.
    """
    files: dict[Path, list[bytes]] = {}
    readers: dict[Path, list[SensorSettings]] = {}
    for sid in sorted(exp.sensors):
        s = exp.sensors[sid]
        key = Path(s.datafile)
        if key not in files:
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
            files[key] = _split_lines(_read_bytes(s))
        readers.setdefault(key, []).append(s)
    for key, lines in files.items():
        if not lines or not any(line.strip() for line in lines):
            raise DataFileError(
                "the file is empty (no line to read; sensors "
                + ", ".join(str(s.id) for s in readers[key]) + " read it)",
                file=key,
            )
        if all(s.label for s in readers[key]):  # a numeric first token: a missing label
            for n, line in enumerate(lines):
                toks = line.split(None, 1)
                if toks and _is_number(toks[0]):
                    labels = ", ".join(repr(s.label) for s in readers[key])
                    raise DataFileError(
                        f"the line has no label (it starts with the number "
                        f"{toks[0].decode('utf-8', 'replace')!r}); expected a label: {labels}",
                        file=key, line=n + 1,
                    )
    data: dict[int, SensorData] = {}
    for sid in sorted(exp.sensors):
        s = exp.sensors[sid]
        d = SensorData(s, files[Path(s.datafile)])
        if len(d) == 0:
            what = f"with the label {s.label!r}" if s.label else "starting with a number"
            firsts = sorted({ln.split(None, 1)[0].decode("utf-8", "replace")
                             for ln in files[Path(s.datafile)][:2000] if ln.strip()})[:8]
            raise DataFileError(
                f"has no line {what} for sensor {sid} (labels found: {', '.join(firsts)})",
                file=s.datafile,
            )
        data[sid] = d
    data[exp.master].check_monotonic()
    return data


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
    own sensor (``label = ''``) or remove it. Sensor 1's data fields (the wheel encoders)
    must be finite; no token may contain ``_``. See :mod:`navbook.io.data`.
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
