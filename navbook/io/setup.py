"""Experiment settings: typed sensor, robot and algorithm settings read from a setup file.

See :mod:`navbook.io` for the two accepted file formats (the toolbox's MATLAB setup files,
parsed without executing them, and a TOML form of the same fields).
"""

from __future__ import annotations

import copy
import datetime
import difflib
import math
import os
import re
import tomllib
from dataclasses import dataclass, field, replace
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from navbook.io.errors import IndexStringError, NavbookInputError, SetupFileError, excerpt
from navbook.io.files import file_problem
from navbook.io.indexstr import IndexString
from navbook.io.matlab import parse_matlab_setup

__all__ = [
    "SensorSettings",
    "RobotSettings",
    "AlgorithmParams",
    "Experiment",
    "read_setup",
    "KNOWN_EXTRACTORS",
]

#: Extraction-function names of the toolbox; ``navbook.extraction`` may register more
#: (a setup may name any: whether it is registered is checked before SLAM, not here).
KNOWN_EXTRACTORS = ("extractlines", "extractbeacons")

#: Deepest nesting of structures/lists accepted in settings (dicts, TOML tables, lists).
_MAX_NESTING = 32

#: Physically sensible ranges checked on load, ``field: (low, high, unit, low_open)``: the
#: value must be ``> low`` (``low_open``) or ``>= low``, and ``<= high``. The floors keep
#: the arithmetic away from underflow (a wheelbase of ``1e-320`` m), the ceilings from
#: overflow (``1e300``); both are far outside any real robot or sensor.
LIMITS: dict[str, tuple[float, float, str, bool]] = {
    "robot.b": (1e-3, 100.0, "m", False),
    "robot.rl": (1e-4, 100.0, "m", False),
    "robot.rr": (1e-4, 100.0, "m", False),
    "robot.x": (-1e6, 1e6, "m, m, rad", False),
    "robot.C": (-1e8, 1e8, "m^2, rad^2", False),
    "sensor.xs": (-1e3, 1e3, "m, m, rad", False),
    "sensor.kl": (0.0, 10.0, "m", False),
    "sensor.kr": (0.0, 10.0, "m", False),
    "sensor.rs": (1e-3, 1e6, "m", False),
    "sensor.anglereso": (1e-9, 2 * math.pi, "rad", False),
    "sensor.stdrho": (1e-9, 1e3, "m", False),
    "sensor.tdownsample": (1, 1e9, "", False),
    "sensor.sdownsample": (1, 1e9, "", False),
    "windowsize": (3, 1e6, "points", False),
    "threshfidel": (0.0, 1e12, "", True),
    "minlength": (0.0, 1e6, "m", True),
    "compensa": (0.0, 2 * math.pi, "rad", False),
    "compensr": (0.0, 1e3, "m", False),
    "beaconthreshdist": (0.0, 1e6, "m", True),
    "ignoredist": (0.0, 1e6, "m", False),
    "minnpoints": (1, 1e9, "", False),
    "Cb": (-1e8, 1e8, "m^2", False),
    "axisvec": (-1e9, 1e9, "m", False),
}
#: Smallest eigenvalue of ``params.Cb`` (m^2): the beacon extraction inverts it.
CB_MIN_EIGENVALUE = 1e-14
#: Drawing shapes of ``params.robot.formtype`` (toolbox ``drawrobot``).
FORMTYPES = (0, 1, 2, 3, 4, 5)

_SENSOR_KEY = re.compile(r"^sensor([1-9]\d*)$")
_SENSOR_FIELDS = (
    "name", "datafile", "label", "isrelative", "tdownsample", "sdownsample", "indexstr",
    "extractionfnc", "xs", "kl", "kr", "rs", "anglereso", "stdrho",
)
_ROBOT_FIELDS = ("name", "class", "formtype", "b", "rl", "rr", "x", "C")
_PARAM_FIELDS = (
    "alpha", "windowsize", "threshfidel", "fusealpha", "minlength", "compensa", "compensr",
    "cyclic", "beaconthreshdist", "ignoredist", "minnpoints", "Cb", "axisvec", "mapfile",
)


@dataclass(eq=False)
class SensorSettings:
    """One sensor of an experiment (``params.sensorN.*``; toolbox ``openfiles``).

    Attributes
    ----------
    id : int
        The sensor number ``N`` (1 = the wheel encoders by convention).
    name : str
        Free text (default ``''``).
    datafile : pathlib.Path
        Data file, resolved relative to the setup file's folder.
    label : str
        Label that starts this sensor's lines; ``''`` for unlabelled lines.
    isrelative : bool
        The setup files' flag (``isabsolute`` in the manual): ``True`` for absolute,
        monotonically increasing readings such as wheel angles; consecutive steps then
        share their boundary reading (spec section 3).
    tdownsample, sdownsample : int
        Temporal and spatial downsampling factors (default 1).
    indexstr : str
        The index string, e.g. ``'1,2,3,4:2:end,5:2:end'``.
    index : IndexString
        ``indexstr`` parsed.
    extractionfnc : str
        Feature extraction function (``''``: the sensor gives no observations).
    xs : ndarray, shape (3,)
        Robot-to-sensor transform ``(x, y, theta)`` in m, m, rad (default zeros).
    kl, kr : float or None
        Odometry error growth factors of the left/right wheel in m (``k |s|`` is a
        variance in m²; the manual's "[1/m]" is an erratum).
    rs : float or None
        Maximal perception radius in m.
    anglereso : float or None
        Angular resolution in rad.
    stdrho : float or None
        Constant range standard deviation in m.
    extra : dict
        Any other fields of ``params.sensorN``, as read.
    """

    id: int
    datafile: Path
    label: str
    indexstr: str
    index: IndexString
    name: str = ""
    isrelative: bool = False
    tdownsample: int = 1
    sdownsample: int = 1
    extractionfnc: str = ""
    xs: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    kl: float | None = None
    kr: float | None = None
    rs: float | None = None
    anglereso: float | None = None
    stdrho: float | None = None
    extra: dict = field(default_factory=dict)


@dataclass(eq=False)
class RobotSettings:
    """The robot (``params.robot.*``).

    Attributes
    ----------
    name : str
    cls : str
        Robot class name (``params.robot.class``), ``'robotdd'``.
    formtype : int
        Drawing shape for ``drawrobot`` (0..5).
    b : float
        Wheelbase in m (default 0.4).
    rl, rr : float
        Left and right wheel radii in m (default 0.08).
    x : ndarray, shape (3,)
        Initial pose (m, m, rad), default zeros.
    C : ndarray, shape (3, 3)
        Initial pose covariance, default zeros (bakery3 relies on this).
    extra : dict
        Any other fields of ``params.robot``.
    """

    name: str = ""
    cls: str = "robotdd"
    formtype: int = 0
    b: float = 0.4
    rl: float = 0.08
    rr: float = 0.08
    x: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    C: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 3)))
    extra: dict = field(default_factory=dict)


@dataclass(eq=False)
class AlgorithmParams:
    """Algorithm parameters (top-level ``params.*``); ``None`` when absent.

    Attributes
    ----------
    alpha : float or None
        Significance level of NNSF matching, in (0, 1).
    windowsize : int or None
        Sliding-window size of line extraction, odd and >= 3.
    threshfidel : float or None
        Model-fidelity threshold of line extraction.
    fusealpha : float or None
        Significance level for line fusion, in (0, 1).
    minlength : float or None
        Minimal segment length in m.
    compensa, compensr : float or None
        Heuristic raw-data correlation compensation (rad, m).
    cyclic : bool or None
        Whether scans are cyclic (360 degrees).
    beaconthreshdist : float or None
        Jump distance for beacon segmentation in m.
    ignoredist : float or None
        Beacons farther than ``rs - ignoredist`` are ignored (m).
    minnpoints : int or None
        Minimal number of raw points on a reflector.
    Cb : ndarray, shape (2, 2), or None
        Constant beacon position covariance.
    axisvec : ndarray, shape (4,), or None
        Axis limits ``[xmin xmax ymin ymax]`` of map figures.
    mapfile : pathlib.Path or None
        A-priori map file (``None`` when absent or ``''``, i.e. SLAM).
    extra : dict
        User parameters (any other top-level field), as read.
    """

    alpha: float | None = None
    windowsize: int | None = None
    threshfidel: float | None = None
    fusealpha: float | None = None
    minlength: float | None = None
    compensa: float | None = None
    compensr: float | None = None
    cyclic: bool | None = None
    beaconthreshdist: float | None = None
    ignoredist: float | None = None
    minnpoints: int | None = None
    Cb: NDArray[np.float64] | None = None
    axisvec: NDArray[np.float64] | None = None
    mapfile: Path | None = None
    extra: dict = field(default_factory=dict)


class _Reader:
    """Typed access to the raw fields with errors naming the file, line and field."""

    def __init__(self, raw: dict, lines: dict, source: str | None, base_dir: Path) -> None:
        self.raw = raw
        self.lines = lines
        self.source = source
        self.base_dir = base_dir

    def fail(self, path: str, message: str, cls: type[NavbookInputError] = SetupFileError):
        raise cls(
            message,
            file=self.source if self.source is not None else "<in code>",
            line=self.lines.get(path),
            field=f"params.{path}",
        )

    def value(self, node: dict, path: str, key: str) -> Any:
        return node.get(key, None)

    def string(self, node: dict, path: str, key: str, default: str | None = None) -> str:
        v = node.get(key)
        if v is None:
            if default is None:
                self.fail(f"{path}{key}", "is missing (a string in single quotes is required)")
            return default
        if not isinstance(v, str):
            self.fail(f"{path}{key}", f"must be a string, got {_show(v)}")
        return v

    def number(self, node: dict, path: str, key: str, default: float | None = None) -> float | None:
        v = node.get(key)
        if v is None:
            return default
        if isinstance(v, bool):
            v = float(v)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            f = float(v)
        elif isinstance(v, np.ndarray) and v.size == 1:
            f = float(v.ravel()[0])
        else:
            self.fail(f"{path}{key}", f"must be a number, got {_show(v)}")
        if not math.isfinite(f):
            self.fail(f"{path}{key}", f"must be finite, got {f}")
        return f

    def integer(self, node: dict, path: str, key: str, default: int | None = None) -> int | None:
        f = self.number(node, path, key, None)
        if f is None:
            return default
        if f != math.floor(f):
            self.fail(f"{path}{key}", f"must be an integer, got {f}")
        return int(f)

    def flag(self, node: dict, path: str, key: str, default: bool | None = None) -> bool | None:
        i = self.integer(node, path, key, None)
        if i is None:
            return default
        if i not in (0, 1):
            self.fail(f"{path}{key}", f"must be 0 or 1, got {i}")
        return bool(i)

    def vector(self, node: dict, path: str, key: str, n: int, default=None):
        v = node.get(key)
        if v is None:
            return None if default is None else np.array(default, dtype=float)
        if isinstance(v, str):
            self.fail(f"{path}{key}", f"must be a vector of length {n}, got a string")
        a = np.asarray(v, dtype=float)
        if a.ndim > 2 or a.size != n or (a.ndim == 2 and 1 not in a.shape):
            self.fail(f"{path}{key}", f"must be a vector of length {n}, got shape {a.shape}")
        a = a.reshape(n).copy()
        if not np.isfinite(a).all():
            self.fail(f"{path}{key}", f"must be finite, got {_q(a.tolist())}")
        return a

    def covariance(
        self, node: dict, path: str, key: str, n: int, default=None, *, definite: str = ""
    ):
        """A symmetric PSD ``n x n`` matrix; positive definite when ``definite`` (the
        reason, for the message) is given."""
        v = node.get(key)
        if v is None:
            return None if default is None else np.array(default, dtype=float)
        if isinstance(v, str):
            self.fail(f"{path}{key}", f"must be a {n}x{n} matrix, got a string")
        a = np.array(v, dtype=float)
        if a.ndim == 0 or a.size == 1:
            self.fail(
                f"{path}{key}", f"must be a {n}x{n} matrix, got the scalar {float(a.ravel()[0])}"
            )
        if a.shape != (n, n):
            self.fail(f"{path}{key}", f"must be a {n}x{n} matrix, got shape {a.shape}")
        if not np.isfinite(a).all():
            self.fail(f"{path}{key}", "contains NaN or Inf")
        scale = max(float(np.abs(a).max(initial=0.0)), 1e-300)
        if not np.allclose(a, a.T, rtol=0.0, atol=1e-9 * scale):
            self.fail(f"{path}{key}", f"must be symmetric, got {_q(a.tolist())}")
        if definite:
            try:
                np.linalg.cholesky(a)
            except np.linalg.LinAlgError:
                self.fail(f"{path}{key}",
                          f"must be positive definite ({definite}), got {_q(a.tolist())}")
        elif np.linalg.eigvalsh(a).min() < -1e-9 * scale:
            self.fail(f"{path}{key}", f"must be positive semi-definite, got {_q(a.tolist())}")
        return a

    def check(self, ok: bool, path: str, message: str) -> None:
        if not ok:
            self.fail(path, message)


def _show(v: Any) -> str:
    if isinstance(v, np.ndarray):
        return f"a matrix of shape {v.shape}"
    if isinstance(v, dict):
        return "a structure"
    if isinstance(v, str):
        return repr(_q(v))
    return _q(repr(v))


def _q(v: Any, limit: int = 40) -> str:
    """A user value shortened for a message (:func:`navbook.io.errors.excerpt`)."""
    return excerpt(v if isinstance(v, str) else str(v), limit)


_file_problem = file_problem  # the one check of files.py, under its old name here


def _os_reason(e: OSError) -> str:
    """The operating system's reason of an error, e.g. ``"Permission denied"``."""
    return e.strerror or type(e).__name__


def _build(
    raw: dict, lines: dict, source: str | None, base_dir: Path, check_files: bool
) -> tuple[dict[int, SensorSettings], RobotSettings, int, AlgorithmParams]:
    rd = _Reader(raw, lines, source, base_dir)
    sensors: dict[int, SensorSettings] = {}
    sensor_keys = {}
    for key in raw:
        m = _SENSOR_KEY.match(key)
        if m:
            sensor_keys[int(m.group(1))] = key
    if not sensor_keys:
        rd.fail("sensor1", "no sensor is defined (params.sensor1.datafile = ...)")
    for i in range(1, max(sensor_keys) + 1):
        if i not in sensor_keys:
            rd.fail(
                f"sensor{i}",
                f"is missing: sensors must be numbered 1..n without gaps "
                f"(found {', '.join(sensor_keys[k] for k in sorted(sensor_keys))})",
            )
    for i in sorted(sensor_keys):
        sensors[i] = _build_sensor(rd, i, raw[sensor_keys[i]], check_files)

    # master sensor
    if "mastersensid" not in raw:
        rd.fail("mastersensid", "is missing (the sensor whose readings trigger a step)")
    master = rd.integer(raw, "", "mastersensid")
    rd.check(
        master in sensors,
        "mastersensid",
        f"names sensor {master}, which is not defined (sensors: "
        f"{', '.join(str(k) for k in sensors)})",
    )

    # robot
    rnode = raw.get("robot", {})
    if not isinstance(rnode, dict):
        rd.fail("robot", "must be a structure (params.robot.name = ...)")
    p = "robot."
    robot = RobotSettings(
        name=rd.string(rnode, p, "name", ""),
        cls=rd.string(rnode, p, "class", "robotdd"),
        formtype=rd.integer(rnode, p, "formtype", 0),
        b=rd.number(rnode, p, "b", 0.4),
        rl=rd.number(rnode, p, "rl", 0.08),
        rr=rd.number(rnode, p, "rr", 0.08),
        x=rd.vector(rnode, p, "x", 3, np.zeros(3)),
        C=rd.covariance(rnode, p, "C", 3, np.zeros((3, 3))),
        extra={k: v for k, v in rnode.items() if k not in _ROBOT_FIELDS},
    )
    for key in ("b", "rl", "rr"):
        val = getattr(robot, key)
        rd.check(val > 0, p + key, f"must be positive (m), got {val}")
    rd.check(robot.formtype in FORMTYPES, p + "formtype",
             f"must be one of the drawing shapes {', '.join(map(str, FORMTYPES))} (toolbox "
             f"drawrobot), got {robot.formtype}")
    for key in ("b", "rl", "rr", "x", "C"):
        _check_range(rd, p + key, "robot." + key, getattr(robot, key))

    # algorithm parameters
    prm = AlgorithmParams(
        alpha=rd.number(raw, "", "alpha"),
        windowsize=rd.integer(raw, "", "windowsize"),
        threshfidel=rd.number(raw, "", "threshfidel"),
        fusealpha=rd.number(raw, "", "fusealpha"),
        minlength=rd.number(raw, "", "minlength"),
        compensa=rd.number(raw, "", "compensa"),
        compensr=rd.number(raw, "", "compensr"),
        cyclic=rd.flag(raw, "", "cyclic"),
        beaconthreshdist=rd.number(raw, "", "beaconthreshdist"),
        ignoredist=rd.number(raw, "", "ignoredist"),
        minnpoints=rd.integer(raw, "", "minnpoints"),
        Cb=rd.covariance(raw, "", "Cb", 2, definite="the beacon extraction inverts it"),
        axisvec=rd.vector(raw, "", "axisvec", 4),
        mapfile=None,
        extra={
            k: v
            for k, v in raw.items()
            if k not in _PARAM_FIELDS and k not in ("robot", "mastersensid")
            and not _SENSOR_KEY.match(k)
        },
    )
    mapfile = rd.string(raw, "", "mapfile", "")
    if mapfile:
        prm.mapfile = base_dir / mapfile
    for key in ("alpha", "fusealpha"):
        val = getattr(prm, key)
        if val is not None:
            rd.check(0 < val < 1, key, f"must be a probability in (0, 1), got {val}")
    if prm.windowsize is not None:
        rd.check(
            prm.windowsize >= 3 and prm.windowsize % 2 == 1,
            "windowsize",
            f"must be odd and >= 3 (points), got {prm.windowsize}",
        )
    for key, unit in (("minlength", "m"), ("beaconthreshdist", "m"), ("threshfidel", "")):
        val = getattr(prm, key)
        if val is not None:
            u = f" ({unit})" if unit else ""
            rd.check(val > 0, key, f"must be positive{u}, got {val}")
    for key in ("ignoredist", "compensa", "compensr"):
        val = getattr(prm, key)
        if val is not None:
            rd.check(val >= 0, key, f"must be >= 0, got {val}")
    if prm.minnpoints is not None:
        rd.check(prm.minnpoints > 0, "minnpoints", f"must be positive, got {prm.minnpoints}")
    for key in ("windowsize", "threshfidel", "minlength", "compensa", "compensr",
                "beaconthreshdist", "ignoredist", "minnpoints", "Cb", "axisvec"):
        _check_range(rd, key, key, getattr(prm, key))
    if prm.Cb is not None:
        low = float(np.linalg.eigvalsh(prm.Cb).min())
        rd.check(low >= CB_MIN_EIGENVALUE, "Cb",
                 f"is nearly singular (smallest eigenvalue {low:.3g} < {CB_MIN_EIGENVALUE:g} "
                 "m^2; the beacon extraction inverts it)")
    if prm.axisvec is not None:
        a = prm.axisvec
        rd.check(a[0] < a[1] and a[2] < a[3], "axisvec",
                 f"must be [xmin xmax ymin ymax] with min < max, got {_q(a.tolist())}")
    return sensors, robot, master, prm


def _check_range(rd: _Reader, path: str, limit: str, value: Any) -> None:
    """Check a number, vector or matrix against :data:`LIMITS` (``None`` is absent)."""
    if value is None:
        return
    low, high, unit, open_low = LIMITS[limit]
    a = np.asarray(value, dtype=float)
    lo, hi = float(a.min(initial=np.inf)), float(a.max(initial=-np.inf))
    too_low = lo <= low if open_low else lo < low
    if not (too_low or hi > high):
        return
    u = f" {unit}" if unit else ""
    bad = lo if too_low else hi
    what = "element" if a.ndim else "value"
    shown = f"{bad:g}" if a.ndim else f"{bad:.6g}"
    rng = f"({low:g}, {high:g}]" if open_low else f"[{low:g}, {high:g}]"
    rd.fail(path, f"is outside the sensible range {rng}{u}: {what} {shown}")


def _build_sensor(rd: _Reader, i: int, node: Any, check_files: bool) -> SensorSettings:
    p = f"sensor{i}."
    if not isinstance(node, dict):
        rd.fail(f"sensor{i}", "must be a structure (params.sensorN.datafile = ...)")
    datafile = rd.string(node, p, "datafile")
    rd.check(bool(datafile.strip()), p + "datafile", "is empty")
    label = rd.string(node, p, "label")
    rd.check(label == label.strip() and " " not in label and "\t" not in label,
             p + "label", f"must not contain blanks, got {_q(label)!r}")
    if label:
        try:
            float(label)
        except ValueError:
            pass
        else:
            rd.fail(
                p + "label",
                f"must not be a number (it would read as a timestamp), got {_q(label)!r}",
            )
    indexstr = rd.string(node, p, "indexstr")
    try:
        index = IndexString(
            indexstr,
            labelled=bool(label),
            source=rd.source if rd.source is not None else "<in code>",
            line=rd.lines.get(p + "indexstr"),
            field=f"params.{p}indexstr",
        )
    except IndexStringError:
        raise
    isrel = rd.flag(node, p, "isrelative", None)
    isabs = rd.flag(node, p, "isabsolute", None)  # the manual's name for the same flag
    if isrel is not None and isabs is not None and isrel != isabs:
        rd.fail(p + "isabsolute", "contradicts isrelative (they are the same flag)")
    isrelative = isrel if isrel is not None else (isabs if isabs is not None else False)
    path = Path(datafile)
    if not path.is_absolute():
        path = rd.base_dir / path
    s = SensorSettings(
        id=i,
        name=rd.string(node, p, "name", ""),
        datafile=path,
        label=label,
        isrelative=isrelative,
        tdownsample=rd.integer(node, p, "tdownsample", 1),
        sdownsample=rd.integer(node, p, "sdownsample", 1),
        indexstr=indexstr,
        index=index,
        extractionfnc=rd.string(node, p, "extractionfnc", ""),
        xs=rd.vector(node, p, "xs", 3, np.zeros(3)),
        kl=rd.number(node, p, "kl"),
        kr=rd.number(node, p, "kr"),
        rs=rd.number(node, p, "rs"),
        anglereso=rd.number(node, p, "anglereso"),
        stdrho=rd.number(node, p, "stdrho"),
        extra={k: v for k, v in node.items() if k not in _SENSOR_FIELDS and k != "isabsolute"},
    )
    for key in ("tdownsample", "sdownsample"):
        val = getattr(s, key)
        rd.check(val >= 1, p + key, f"must be a positive integer, got {val}")
    for key, unit in (("rs", "m"), ("stdrho", "m"), ("anglereso", "rad")):
        val = getattr(s, key)
        if val is not None:
            rd.check(val > 0, p + key, f"must be positive ({unit}), got {val}")
    for key in ("kl", "kr"):
        val = getattr(s, key)
        if val is not None:
            rd.check(val >= 0, p + key, f"must be >= 0 (m), got {val}")
    for key in ("xs", "kl", "kr", "rs", "anglereso", "stdrho", "tdownsample", "sdownsample"):
        _check_range(rd, p + key, "sensor." + key, getattr(s, key))
    problem = _file_problem(path) if check_files else None
    if problem is not None:
        from navbook.io.errors import DataFileError

        raise DataFileError(
            f"{problem} (named by params.{p}datafile in "
            f"{rd.source if rd.source is not None else 'the settings'}"
            f"{', line ' + str(rd.lines[p + 'datafile']) if p + 'datafile' in rd.lines else ''}; "
            f"data files are looked for relative to the setup file's folder {rd.base_dir})",
            file=path,
        )
    return s


@dataclass(eq=False)
class Experiment:
    """An experiment: its sensors, robot, master sensor and algorithm parameters.

    Build one with :func:`read_setup` (from a file), :meth:`from_dict` (in code) or
    :func:`navbook.datasets.load` (by name).

    Attributes
    ----------
    path : pathlib.Path or None
        The setup file (``None`` when built in code).
    sensors : dict[int, SensorSettings]
        The sensors by number, 1..n.
    robot : RobotSettings
    master : int
        The master sensor's number (``params.mastersensid``).
    params : AlgorithmParams
    name : str
        A short name (the setup file's stem, or the dataset name).
    fields : dict
        The raw fields as read (nested dicts), the basis of :meth:`with_overrides`.
    lines : dict[str, int]
        Setup-file line of each dotted field path (``"sensor2.indexstr"``).
    base_dir : pathlib.Path
        The folder data files are resolved against.
    notes : list of str
        Remarks made while loading, e.g. dataset files accepted without a checksum
        (:func:`navbook.datasets.load`).
    source : str or None
        How error messages name the settings (``"x.m"``, ``"x.m (with overrides)"``);
        ``None``: ``path``, or ``"<in code>"``.

    Notes
    -----
    Reading accepts partial setups that ``navbook import``/``rawdata`` can use (no
    ``alpha``, no ``kl``/``kr``, ...). What SLAM additionally needs is checked by
    :func:`navbook.slam.check_slam`; :func:`navbook.slam.slam_problems` lists it without
    raising (this layer does not know robots or extractors).
    """

    path: Path | None
    sensors: dict[int, SensorSettings]
    robot: RobotSettings
    master: int
    params: AlgorithmParams
    name: str = ""
    fields: dict = field(default_factory=dict, repr=False)
    lines: dict = field(default_factory=dict, repr=False)
    base_dir: Path = field(default_factory=Path.cwd, repr=False)
    notes: list = field(default_factory=list, repr=False)
    source: str | None = field(default=None, repr=False)

    @property
    def master_sensor(self) -> SensorSettings:
        """The settings of the master sensor."""
        return self.sensors[self.master]

    def _source(self) -> str:
        if self.source is not None:
            return self.source
        return str(self.path) if self.path is not None else "<in code>"

    def field_error(self, path: str, message: str) -> SetupFileError:
        """An error about the field ``params.<path>`` of these settings (not raised).

        Names the setup file (or how the settings were built), the field and, when the
        field is in the file, its line. The checks of higher layers use it
        (:meth:`navbook.robots.Robot.setup_problems`,
        :func:`navbook.extraction.extractor_problems`, :func:`navbook.slam.slam_problems`).

        Parameters
        ----------
        path : str
            Dotted field path without ``params.`` (``"sensor1.kl"``).
        message : str
            What is wrong.
        """
        return SetupFileError(message, file=self._source(), line=self.lines.get(path),
                              field=f"params.{path}")

    @classmethod
    def from_dict(
        cls,
        fields: dict,
        *,
        base_dir: str | PathLike = ".",
        name: str = "",
        source: str | PathLike | None = None,
        lines: dict | None = None,
        check_files: bool = True,
    ) -> Experiment:
        """Build and validate an experiment from setup fields given in code.

        Parameters
        ----------
        fields : dict
            Like a setup file: ``{"sensor1": {"datafile": ..., "label": ..., "indexstr":
            ...}, ..., "mastersensid": 2, "robot": {...}, "alpha": 0.99, ...}``. Lists are
            accepted for vectors and matrices.
        base_dir : path-like
            Folder that relative data file names are resolved against.
        name : str
            Short name of the experiment.
        source : path-like, optional
            Setup file the fields come from (for error messages and ``path``).
        lines : dict, optional
            Line number of each dotted field path, for error messages.
        check_files : bool
            Raise :class:`DataFileError` at once when a data file does not exist.

        Returns
        -------
        Experiment

        Raises
        ------
        SetupFileError, IndexStringError, DataFileError
        """
        src = None if source is None else str(source)
        raw = _normalise(fields, src if src is not None else "<in code>")
        base = Path(base_dir)
        sensors, robot, master, prm = _build(raw, lines or {}, src, base, check_files)
        exp = cls(
            path=None if source is None else Path(source),
            sensors=sensors,
            robot=robot,
            master=master,
            params=prm,
            name=name or (Path(source).stem if source is not None else ""),
            fields=raw,
            lines=dict(lines or {}),
            base_dir=base,
        )
        return exp

    def with_overrides(
        self,
        overrides: dict[str, Any],
        *,
        check_files: bool = False,
        allow_new: bool = False,
    ) -> Experiment:
        """Return a validated copy with some fields replaced.

        Parameters
        ----------
        overrides : dict
            Dotted field paths (``"params."`` prefix optional) to new values, e.g.
            ``{"alpha": 0.99, "windowsize": 9, "sensor2.stdrho": 0.05, "robot.b": 0.5}``.
        check_files : bool
            Check that the data files exist.
        allow_new : bool
            Accept field paths that are neither fields the toolbox knows nor present in
            the settings (new user fields, e.g. a parameter of your own extractor).
            Without it such a path is taken for a typo and rejected.

        Returns
        -------
        Experiment
            A new experiment; ``self`` is not changed.

        Raises
        ------
        SetupFileError
            When a path is unknown (``aplha``: the message suggests ``alpha``) or the
            result does not validate (the message names the field).
        """
        raw = copy.deepcopy(self.fields)
        lines = dict(self.lines)
        src = (f"{self.path} (with overrides)" if self.path is not None else "overrides")
        for key, value in overrides.items():
            key = str(key)
            path = key[len("params."):] if key.startswith("params.") else key
            parts = path.split(".")
            if not all(parts):
                raise SetupFileError(f"bad field name {_q(key)!r}", file=src, field=key)
            value = _normalise_value(value, path, src)
            if not allow_new:
                for leaf in _leaf_paths(parts, value):
                    if not (_is_known_path(leaf) or _has_path(self.fields, leaf)):
                        raise SetupFileError(
                            _unknown_field_message(".".join(leaf), self.fields),
                            file=src, field="params." + ".".join(leaf),
                        )
            node = raw
            for j, part in enumerate(parts[:-1]):
                child = node.setdefault(part, {})
                if not isinstance(child, dict):
                    raise SetupFileError(
                        f"params.{'.'.join(parts[:j + 1])} is a value, not a structure",
                        file=src, field="params." + path,
                    )
                node = child
            node[parts[-1]] = value
            for k in [k for k in lines if k == path or k.startswith(path + ".")]:
                lines.pop(k)
        sensors, robot, master, prm = _build(raw, lines, src, self.base_dir, check_files)
        exp = replace(
            self, sensors=sensors, robot=robot, master=master, params=prm, fields=raw,
            lines=lines, notes=list(self.notes), source=src,
        )
        return exp

    def summary(self) -> str:
        """A few lines describing the experiment (for the command line and notebooks)."""
        out = [f"experiment {self.name or '(unnamed)'}"
               + (f" from {self.path}" if self.path else "")]
        for i, s in self.sensors.items():
            role = "master" if i == self.master else ""
            ex = f" -> {s.extractionfnc}" if s.extractionfnc else ""
            out.append(
                f"  sensor {i}: {s.name or '(no name)'!s}, file {s.datafile.name}, label "
                f"{s.label!r}, indexstr {s.indexstr!r}{ex} {role}".rstrip()
            )
        r = self.robot
        out.append(f"  robot: {r.name} ({r.cls}), b={r.b} m, rl={r.rl} m, rr={r.rr} m")
        return "\n".join(out)


def _normalise_value(v: Any, path: str = "", source: str = "settings", depth: int = 0) -> Any:
    """Settings values as the MATLAB reader gives them (floats, strings, arrays, dicts)."""
    where = {"file": source, "field": f"params.{path}" if path else None}
    if depth > _MAX_NESTING:
        raise SetupFileError(f"structures nested more than {_MAX_NESTING} levels deep",
                             **where)
    if isinstance(v, dict):
        return {
            str(k): _normalise_value(x, f"{path}.{k}" if path else str(k), source, depth + 1)
            for k, x in v.items()
        }
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int):
        try:
            return float(v)
        except OverflowError:
            raise SetupFileError(f"the number {excerpt(str(v), 30)} is too large",
                                 **where) from None
    if isinstance(v, float):
        return v
    if isinstance(v, (str, np.ndarray)):
        return v
    if isinstance(v, (datetime.date, datetime.time)):  # TOML dates and times
        raise SetupFileError(f"a date or time ({excerpt(str(v), 40)}) is not a setup value",
                             **where)
    if isinstance(v, (list, tuple)):
        if _nesting(v) > 2:
            raise SetupFileError("must be a number, a vector or a matrix (a list of rows), "
                                 "not a deeper list", **where)
        if any(isinstance(y, (datetime.date, datetime.time))
               for x in v for y in (x if isinstance(x, (list, tuple)) else (x,))):
            raise SetupFileError("a date or time is not a setup value", **where)
        if any(isinstance(x, str) for x in v):
            raise SetupFileError(f"cannot use the list {_clip(repr(v))} as a value", **where)
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise SetupFileError(
                f"cannot use the list {_clip(repr(v))} as a vector or matrix (rows of "
                "different lengths, or values that are not numbers)", **where) from None
        return a if a.ndim >= 1 else float(a)
    if isinstance(v, PathLike):
        return str(v)
    if isinstance(v, np.generic):
        return float(v)
    return v


def _nesting(v: Any) -> int:
    """Depth of nested lists/tuples (``[[1]]`` is 2), without recursion."""
    depth, level = 0, [v]
    while level:
        depth += 1
        if depth > 3:
            return depth
        level = [x for item in level for x in item if isinstance(x, (list, tuple))]
    return depth


def _clip(text: str, limit: int = 80) -> str:
    return excerpt(text, limit)


def _normalise(fields: dict, source: str = "settings") -> dict:
    if not isinstance(fields, dict):
        raise SetupFileError("the settings must be a dictionary of fields", file=source)
    return _normalise_value(fields, "", source)


def _is_known_path(parts: list[str]) -> bool:
    """Whether a field path (without ``params.``) is one the toolbox defines."""
    head = parts[0]
    if len(parts) == 1:
        return head in _PARAM_FIELDS or head in ("mastersensid", "robot") or bool(
            _SENSOR_KEY.match(head))
    if len(parts) == 2:
        if head == "robot":
            return parts[1] in _ROBOT_FIELDS
        if _SENSOR_KEY.match(head):
            return parts[1] in _SENSOR_FIELDS or parts[1] == "isabsolute"
    return False


def _has_path(fields: dict, parts: list[str]) -> bool:
    node: Any = fields
    for part in parts:
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _leaf_paths(parts: list[str], value: Any) -> list[list[str]]:
    """The paths an override sets: ``parts`` itself, or each leaf of a structure value."""
    if not isinstance(value, dict) or not value:
        return [parts]
    out: list[list[str]] = []
    for k, v in value.items():
        out.extend(_leaf_paths(parts + [str(k)], v))
    return out


def _all_paths(fields: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in fields.items():
        p = f"{prefix}{k}"
        out.append(p)
        if isinstance(v, dict):
            out.extend(_all_paths(v, p + "."))
    return out


def _unknown_field_message(path: str, fields: dict) -> str:
    sensors = sorted({k for k in fields if _SENSOR_KEY.match(k)} | {"sensor1"})
    known = (list(_PARAM_FIELDS) + ["mastersensid"] + [f"robot.{f}" for f in _ROBOT_FIELDS]
             + [f"{s}.{f}" for s in sensors for f in _SENSOR_FIELDS])
    candidates = list(dict.fromkeys(known + _all_paths(fields)))
    same_case = [c for c in candidates if c.lower() == path.lower()]
    close = same_case[:1] or difflib.get_close_matches(path, candidates, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return (f"unknown field {_q(path)!r}{hint}: it is neither a field the toolbox defines nor "
            "in the setup; to add a new user field pass allow_new=True "
            "(on the command line: --allow-new)")


# ----------------------------------------------------------------------------- TOML form

_TOML_HEADER = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\"' ]+?)\s*\]\s*(#.*)?$")
_TOML_KEY = re.compile(r"^\s*([A-Za-z0-9_\-.\"']+)\s*=")


def _toml_lines(text: str) -> dict[str, int]:
    """Line of each dotted key of a TOML file (a light scan, for error messages)."""
    lines: dict[str, int] = {}
    table = ""
    for n, line in enumerate(text.splitlines(), start=1):
        m = _TOML_HEADER.match(line)
        if m:
            table = m.group(1).replace('"', "").replace("'", "").replace(" ", "")
            if table == "params":
                table = ""
            elif table.startswith("params."):
                table = table[len("params."):]
            continue
        m = _TOML_KEY.match(line)
        if m:
            key = m.group(1).replace('"', "").replace("'", "")
            if key.startswith("params."):
                key = key[len("params."):]
            lines[f"{table}.{key}" if table else key] = n
    return lines


def _read_toml(text: str, filename: str) -> tuple[dict, dict]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        raise SetupFileError(
            f"cannot read the TOML ({e})", file=filename, line=int(m.group(1)) if m else None
        ) from None
    except RecursionError:
        raise SetupFileError("cannot read the TOML (arrays or tables nested too deeply)",
                             file=filename) from None
    if set(data) == {"params"} and isinstance(data["params"], dict):
        data = data["params"]
    return data, _toml_lines(text)


# --------------------------------------------------------------------------- read_setup

#: Largest setup file read (bytes); the toolbox's are about 3 KB.
MAX_SETUP_BYTES = 1 << 20


def _read_setup_bytes(p: Path) -> bytes:
    """The bytes of a setup file, after checking -- before opening it -- that it is a
    regular file of at most :data:`MAX_SETUP_BYTES` (a FIFO would block, ``/dev/zero``
    never ends)."""
    problem = _file_problem(p)
    if problem == "not found":
        raise FileNotFoundError(f"setup file {p} not found")
    if problem == "is a folder, not a file":
        raise SetupFileError("is a folder, not a setup file", file=p)
    if problem is not None:
        if problem == "is not a regular file":
            problem += " (a FIFO, a device or a socket); a setup file must be a regular file"
        raise SetupFileError(problem, file=p)
    too_big = (f"is too large for a setup file (more than {MAX_SETUP_BYTES:,} bytes; the "
               "toolbox's are a few KB)")
    try:
        if os.stat(p).st_size > MAX_SETUP_BYTES:
            raise SetupFileError(too_big, file=p)
        data = p.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"setup file {p} not found") from None
    except IsADirectoryError:
        raise SetupFileError("is a folder, not a setup file", file=p) from None
    except OSError as e:  # permissions, a file name used as a folder, I/O errors, ...
        raise SetupFileError(f"cannot be read ({_os_reason(e)})", file=p) from None
    if len(data) > MAX_SETUP_BYTES:
        raise SetupFileError(too_big, file=p)
    return data



def read_setup(
    path: str | PathLike, *, check_files: bool = True
) -> Experiment:
    """Read a setup file without executing it (toolbox ``openfiles``, first half).

    Parameters
    ----------
    path : path-like
        A MATLAB setup file (``*.m``, the toolbox's format) or its TOML form (``*.toml``);
        see :mod:`navbook.io` for both formats.
    check_files : bool
        Raise at once when a data file named in the setup file does not exist
        (data files are resolved relative to the setup file's folder).

    Notes
    -----
    Partial setups (no ``alpha``, no ``kl``/``kr``, an ``extractionfnc`` nothing is
    registered under) are accepted: what SLAM needs beyond importing the data is checked
    by :func:`navbook.slam.check_slam`.

    Returns
    -------
    Experiment
        Validated settings.

    Raises
    ------
    FileNotFoundError
        When ``path`` does not exist.
    SetupFileError
        Syntax (``setup file X, line N: cannot read '<text>'``), validation failure
        (``setup file X, line N, field params.alpha: must be in (0, 1), got 2``), a file
        that cannot be read (``setup file X: cannot be read (Permission denied)``, also a
        folder or any other operating-system error).
    IndexStringError
        An index string that does not parse or has no timestamp element.
    DataFileError
        A data file that does not exist (with ``check_files``).
    """
    p = Path(path)
    data = _read_setup_bytes(p)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    text = text.removeprefix("\ufeff")  # a UTF-8 byte order mark
    if "\x00" in text:
        raise SetupFileError("is not a text file (it contains NUL bytes)", file=p)
    if p.suffix.lower() == ".toml":
        raw, lines = _read_toml(text, str(p))
    else:
        parsed = parse_matlab_setup(text, str(p))
        raw, lines = parsed.fields, parsed.lines
    return Experiment.from_dict(
        raw, base_dir=p.absolute().parent, name=p.stem, source=p, lines=lines,
        check_files=check_files,
    )
