"""A simulated robot with ground truth: worlds, odometry, laser scans and beacons.

The toolbox's manual lists simulation as future work; navbook needs it to check that its
filters are *consistent* (:mod:`navbook.consistency`) and to run without the GPL data.

A **world** is a JSON file ``{"walls": [[x1, y1, x2, y2], ...], "beacons": [[x, y], ...],
"path": [[x, y], ...], "start": [x, y, θ]}`` (m, m, rad, world frame; ``start`` optional,
default: the first waypoint, heading to the second). :func:`simulate` drives a
differential-drive robot through the waypoints and writes a complete experiment in the
toolbox's own format (:func:`write_experiment`):

- ``<name>.enc`` — absolute wheel angles ``E t φ_l φ_r`` [s, rad, rad]. The encoders count
  the *commanded* wheel displacements ``s_l, s_r``; the wheels really roll
  ``s + N(0, k·|s|)`` — exactly the Chong–Kleeman model (``U = diag(k_l|s_l|, k_r|s_r|)``,
  variance in m², ``k`` in m) that :meth:`navbook.robots.DiffDriveRobot.predict` assumes;
- ``<name>.scn`` — one laser scan per step ``S t n x₁ y₁ … x_n y_n`` in the sensor frame:
  rays every ``anglereso`` over ``fov``, cast against the walls, range noise
  ``N(0, stdrho²)``, rays beyond ``rs`` dropped; the sensor sits at ``xs`` in the robot
  frame;
- ``<name>.bcn`` — the reflector hits ``B t n x₁ y₁ …``: every visible beacon gives
  ``beacon_hits`` points, each the beacon plus ``N(0, Cb)``, so that
  :func:`navbook.extraction.extract_beacons` finds it with exactly the covariance
  ``Cb / n`` it assumes;
- ``<name>setup.m`` — the setup, with the noise parameters that were simulated and line
  compensation terms ``compensa = compensr = 0`` (the simulator has no systematic error);
- ``truth.csv`` — ``step,time,x,y,theta``: the true pose at every master-sensor step
  (the steps of ``navbook slam --history``);
- ``world.json`` — the true features as a :class:`navbook.map.StochasticMap` (the format
  of ``--save-map``, zero covariance): the robot at its true start, then one line per wall
  (ids ``1 … W``), one point per beacon (ids ``W+1 …``);
- ``labels.csv`` — ``step,sensor,features``: for each scan line, the world feature id that
  produced each point (``0``: none), space-separated in the order of the points. This is
  the known data association (:func:`known_association`).

All randomness comes from one :class:`numpy.random.Generator` (``seed``).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

import navbook.association  # noqa: F401 - registers associate="jcbb"
import navbook.fej  # noqa: F401 - registers jacobians="first-estimates"
import navbook.management  # noqa: F401 - registers manage=...
from navbook.datasets import register_simulated
from navbook.features import ArLineFeature, PointFeature
from navbook.geometry import fold_once, wrap_angle
from navbook.io.errors import NavbookInputError, excerpt
from navbook.io.files import parse_json, read_csv_rows, read_numeric_csv, read_text
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot, _increment
from navbook.slam import register_association

if TYPE_CHECKING:
    from navbook.io import Experiment, Step
    from navbook.slam import Matching, MeasurementPrediction

__all__ = [
    "World",
    "WorldFileError",
    "SimConfig",
    "Simulation",
    "read_world",
    "world_from_dict",
    "corridor_world",
    "beacon_world",
    "SHIPPED_WORLDS",
    "shipped_world",
    "simulate",
    "write_experiment",
    "read_truth",
    "read_labels",
    "known_association",
    "sim_dataset",
    "SIM_DATASETS",
    "TRUTH_HEADER",
]

#: The most steps (laser scans) one simulation may have (bounded time and memory).
MAX_STEPS = 20000

#: Header of ``truth.csv``.
TRUTH_HEADER = ("step", "time", "x", "y", "theta")

_WORLD_DIR = Path(__file__).resolve().parent / "worlds"


class WorldFileError(NavbookInputError):
    """A world file (JSON) is malformed; the message names the file and the field."""

    kind = "world file"


# ---------------------------------------------------------------------------- worlds
@dataclass(frozen=True)
class World:
    """Walls, beacons and the path a simulated robot drives.

    Attributes
    ----------
    walls : ndarray, shape (W, 4)
        Segments ``(x1, y1, x2, y2)`` [m].
    beacons : ndarray, shape (B, 2)
        Point beacons ``(x, y)`` [m].
    path : ndarray, shape (P, 2)
        Waypoints, ``P >= 2``; a closed path (last point = first) can be driven again.
    start : ndarray, shape (3,)
        True start pose ``(x, y, θ)``.
    name : str
    """

    walls: NDArray[np.float64]
    beacons: NDArray[np.float64]
    path: NDArray[np.float64]
    start: NDArray[np.float64]
    name: str = "world"

    def to_dict(self) -> dict[str, Any]:
        """The world as the JSON object :func:`world_from_dict` reads."""
        return {"name": self.name, "walls": self.walls.tolist(),
                "beacons": self.beacons.tolist(), "path": self.path.tolist(),
                "start": self.start.tolist()}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the world as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")

    @property
    def closed(self) -> bool:
        """Whether the path ends where it starts (it can be driven repeatedly)."""
        return bool(np.hypot(*(self.path[-1] - self.path[0])) < 1e-9)

    def wall_lines(self) -> NDArray[np.float64]:
        """Each wall as an infinite line ``(α, r)``, (W, 2), α in ``[0, 2π)``.

        The sign is chosen as SLAM would see the wall: the normal ``(cos α, sin α)``
        points from the path point nearest to the wall's midpoint towards the wall, so
        the line predicted from the robot has ``r > 0`` (``r`` itself may be negative,
        :class:`~navbook.features.ArLineFeature`'s convention).
        """
        out = np.zeros((len(self.walls), 2))
        for k, (x1, y1, x2, y2) in enumerate(self.walls):
            a = math.atan2(x2 - x1, -(y2 - y1))           # a normal of the segment
            r = x1 * math.cos(a) + y1 * math.sin(a)
            mid = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
            near = self.path[np.argmin(np.hypot(*(self.path - mid).T))]
            if near[0] * math.cos(a) + near[1] * math.sin(a) > r:
                a, r = a + math.pi, -r
            out[k] = (a % (2 * math.pi), r)
        return out

    def feature_map(self) -> StochasticMap:
        """The true features as a map (robot at the start, zero covariance).

        Ids: robot 0, walls ``1 … W`` (lines with their segment as ``endpoints``),
        beacons ``W + 1 … W + B`` (points).
        """
        m = StochasticMap(f"{self.name} (true features)", 0.0)
        m.add(DiffDriveRobot("truth", self.start, np.zeros((3, 3))))
        for (a, r), w in zip(self.wall_lines(), self.walls, strict=True):
            m.add(ArLineFeature(None, [a, r], np.zeros((2, 2)),
                                endpoints=np.asarray(w).reshape(1, 2, 2)), id=m.next_id())
        for b in self.beacons:
            m.add(PointFeature(None, b, np.zeros((2, 2))), id=m.next_id())
        return m


def _matrix(d: Mapping[str, Any], key: str, cols: int, source: str, *,
            required: bool, min_rows: int = 0) -> NDArray[np.float64]:
    if key not in d:
        if required:
            raise WorldFileError("missing", file=source, field=key)
        return np.zeros((0, cols))
    v = d[key]
    if not isinstance(v, list):
        raise WorldFileError(f"must be a list of [{cols} numbers] rows", file=source, field=key)
    rows = []
    for i, row in enumerate(v):
        ok = (isinstance(row, list) and len(row) == cols
              and all(isinstance(c, (int, float)) and not isinstance(c, bool)
                      and abs(c) <= 1e6 for c in row))      # also inf, NaN, 1e400 as int
        if not ok or not all(math.isfinite(c) for c in row):
            shown = excerpt(json.dumps(row), 60)
            raise WorldFileError(f"must be {cols} finite numbers of at most 1e6 (m), got "
                                 f"{shown}",
                                 file=source, field=f"{key}[{i}]")
        rows.append([float(c) for c in row])
    if len(rows) < min_rows:
        raise WorldFileError(f"needs at least {min_rows} points, got {len(rows)}",
                             file=source, field=key)
    return np.array(rows, dtype=float).reshape(-1, cols)


def world_from_dict(d: Any, source: str = "<dict>", name: str | None = None) -> World:
    """Build a :class:`World` from its JSON object; errors name ``source`` and the field.

    Raises
    ------
    WorldFileError
        Not an object, a missing ``path``, a wall that is not four finite numbers, a
        zero-length wall, a path of fewer than two points, a bad ``start``.
    """
    if not isinstance(d, dict):
        raise WorldFileError("expected a JSON object", file=source, field="<top>")
    unknown = sorted(set(d) - {"name", "walls", "beacons", "path", "start", "comment"})
    if unknown:
        raise WorldFileError(f"unknown field(s) {', '.join(unknown)[:60]}; known: walls, "
                             "beacons, path, start, name", file=source, field=unknown[0][:40])
    walls = _matrix(d, "walls", 4, source, required=False)
    for i, (x1, y1, x2, y2) in enumerate(walls):
        if math.hypot(x2 - x1, y2 - y1) < 1e-6:
            raise WorldFileError("has zero length", file=source, field=f"walls[{i}]")
    beacons = _matrix(d, "beacons", 2, source, required=False)
    path = _matrix(d, "path", 2, source, required=True, min_rows=2)
    steps = np.hypot(*np.diff(path, axis=0).T)
    if (steps < 1e-6).any():
        i = int(np.flatnonzero(steps < 1e-6)[0]) + 1
        raise WorldFileError("repeats the previous waypoint", file=source, field=f"path[{i}]")
    if "start" in d:
        s = _matrix({"start": [d["start"]]}, "start", 3, source, required=True)[0]
    else:
        d0 = path[1] - path[0]
        s = np.array([path[0, 0], path[0, 1], math.atan2(d0[1], d0[0]) % (2 * math.pi)])
    nm = name or d.get("name") or Path(source).stem or "world"
    return World(walls, beacons, path, s, _world_name(nm, source))


#: Longest world name (characters).
MAX_NAME = 80


def _world_name(nm: Any, source: str) -> str:
    """A world name: a string of at most :data:`MAX_NAME` printable characters (it goes
    into the setup file written, quoted, and into file names, made safe by
    :func:`file_stem`)."""
    if not isinstance(nm, str):
        raise WorldFileError(f"must be a string, got {excerpt(repr(nm))}", file=source,
                             field="name")
    if len(nm) > MAX_NAME or not nm.isprintable() or not nm.strip():
        raise WorldFileError(f"must be 1 to {MAX_NAME} printable characters, got "
                             f"{excerpt(repr(nm))}", file=source, field="name")
    return nm


def file_stem(name: str) -> str:
    """``name`` made safe as a file name stem: letters, digits, ``_``, ``-`` and ``.``
    kept (others become ``_``), at most 60 characters."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", name)[:60].lstrip(".")
    return stem or "world"


def _mstr(text: str) -> str:
    """``text`` as a MATLAB string literal of a setup file (``'`` doubled, control
    characters as ``?``): a name can never become code."""
    clean = "".join(c if c.isprintable() else "?" for c in text)
    return "'" + clean.replace("'", "''") + "'"


def read_world(path: str | os.PathLike[str]) -> World:
    """Read a world JSON file (see the module docstring).

    Raises
    ------
    WorldFileError
        Unreadable file, invalid JSON (with line), or an invalid field.
    """
    src = os.fspath(path)
    text = read_text(path, WorldFileError)
    d = parse_json(text, src, WorldFileError)
    return world_from_dict(d, src, name=None if isinstance(d, dict) and d.get("name")
                           else Path(src).stem)


def corridor_world() -> World:
    """A rectangular corridor loop: an outer 12 m × 8 m wall, an inner 8 m × 4 m block,
    a 2 m wide corridor between them, the robot driving its centre line once around."""
    outer = [(-2, -2), (10, -2), (10, 6), (-2, 6)]
    inner = [(0, 0), (8, 0), (8, 4), (0, 4)]
    walls = []
    for poly in (outer, inner):
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
            walls.append([*a, *b])
    path = [(-1, -1), (9, -1), (9, 5), (-1, 5), (-1, -1)]
    return World(np.array(walls, float), np.zeros((0, 2)), np.array(path, float),
                 np.array([-1.0, -1.0, 0.0]), "corridor")


def beacon_world() -> World:
    """A 10 m × 8 m room with eight beacons on posts, the robot driving a 6 m × 4 m loop."""
    walls = [[-1, -1, 9, -1], [9, -1, 9, 7], [9, 7, -1, 7], [-1, 7, -1, -1]]
    beacons = [(0, 0), (4, -0.3), (8, 0), (8.3, 3), (8, 6), (4, 6.3), (0, 6), (-0.3, 3)]
    path = [(1, 1), (7, 1), (7, 5), (1, 5), (1, 1)]
    return World(np.array(walls, float), np.array(beacons, float), np.array(path, float),
                 np.array([1.0, 1.0, 0.0]), "beacons")


#: The worlds that ship with navbook (package data ``navbook/worlds/*.json``, written by
#: these functions), by name.
SHIPPED_WORLDS = {"corridor": corridor_world, "beacons": beacon_world}


def shipped_world(name: str) -> World:
    """A shipped world by name (``"corridor"``, ``"beacons"``), read from package data."""
    if name not in SHIPPED_WORLDS:
        raise WorldFileError(f"unknown world {name[:40]!r}; shipped: "
                             f"{', '.join(SHIPPED_WORLDS)} (or give a .json file)",
                             file=None, field="--world")
    p = _WORLD_DIR / f"{name}.json"
    return read_world(p) if p.is_file() else SHIPPED_WORLDS[name]()


# ---------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class SimConfig:
    """What is simulated (and written into the setup file). Units: m, s, rad.

    ``--set FIELD=VALUE`` of ``navbook simulate`` replaces a field.
    """

    dt: float = 0.05            # encoder period [s]
    scan_every: int = 10        # encoder periods per laser scan (one step)
    v: float = 0.4              # cruise speed [m/s]
    w_max: float = 0.8          # largest turn rate [rad/s]
    k_heading: float = 2.0      # heading gain of the waypoint follower [1/s]
    reach: float = 0.1          # a waypoint is reached within this distance [m]
    b: float = 0.4              # wheelbase [m]
    rl: float = 0.05            # wheel radii [m]
    rr: float = 0.05
    kl: float = 1e-5            # Chong-Kleeman error growth: var(s_l) = kl |s_l| [m]
    kr: float = 1e-5
    C0: float = 1e-6            # initial pose variance (each of x, y, θ)
    stdrho: float = 0.01        # laser range noise [m]
    anglereso: float = math.pi / 180   # angle between rays [rad]
    fov: float = math.pi        # field of view, centred on the sensor's x axis [rad]
    rs: float = 8.0             # maximum range [m]
    xs: tuple[float, float, float] = (0.2, 0.0, 0.0)   # robot-to-sensor transform
    beacon_hits: int = 4        # reflector hits per visible beacon
    Cb: float = 1e-4            # variance of one hit in x and in y [m²]
    beaconthreshdist: float = 0.15
    minnpoints: int = 2
    alpha: float = 0.999
    windowsize: int = 7
    threshfidel: float = 0.3
    fusealpha: float = 0.999
    minlength: float = 0.4
    rbsensor: int = 0           # 1: also a range-bearing sensor of the beacons (sensor 4)
    rbstdrho: float = 0.05      # its range noise [m]
    rbstdphi: float = 0.02      # its bearing noise [rad]

    def with_fields(self, values: Mapping[str, Any], source: str = "--set") -> SimConfig:
        """A copy with ``values`` replaced; an unknown field or a bad value is an error."""
        known = {f.name: f for f in fields(self)}
        out: dict[str, Any] = {}
        for k, v in values.items():
            if k not in known:
                raise NavbookInputError(f"unknown simulation field {k[:40]!r}; known: "
                                        + ", ".join(known), file=None, field=f"{source} {k}")
            cur = getattr(self, k)
            try:
                if isinstance(cur, tuple):
                    a = np.asarray(v, dtype=float).reshape(-1)
                    if a.size != len(cur):
                        raise ValueError
                    out[k] = tuple(float(c) for c in a)
                elif isinstance(cur, int):
                    if float(v) != int(float(v)):
                        raise ValueError
                    out[k] = int(float(v))
                else:
                    out[k] = float(v)
            except (TypeError, ValueError, OverflowError):
                raise NavbookInputError(f"must be like {cur!r}, got {str(v)[:40]!r}",
                                        file=None, field=f"{source} {k}") from None
        cfg = replace(self, **out)
        cfg.check(source)
        return cfg

    def check(self, source: str = "settings") -> None:
        """Raise :class:`NavbookInputError` on a value outside its range.

        The simulator's own fields against :data:`SIM_LIMITS`; every field that becomes a
        setting of the experiment written (``b`` → ``params.robot.b``, ``C0`` →
        ``params.robot.C``, ``windowsize``, ...) against the very checks that reading that
        setup and :func:`navbook.slam.check_slam` make, so that ``simulate`` never writes
        an experiment ``slam`` rejects. Also the rays per scan (:data:`MAX_RAYS`).
        """
        for k, (lo, hi) in SIM_LIMITS.items():
            v = getattr(self, k)
            if not (math.isfinite(v) and lo < v <= hi) and not (k == "reach" and v == lo):
                raise NavbookInputError(f"must lie in ({lo:g}, {hi:g}], got {v!r}",
                                        file=None, field=f"{source} {k}")
        for k in ("kl", "kr"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise NavbookInputError(f"must be >= 0, got {v!r}", file=None,
                                        field=f"{source} {k}")
        if not (math.isfinite(self.anglereso) and self.anglereso > 0):
            raise NavbookInputError(f"must be a positive number, got {self.anglereso!r}",
                                    file=None, field=f"{source} anglereso")
        n = self.fov / self.anglereso
        if n > MAX_RAYS:
            raise NavbookInputError(
                f"gives {n:.3g} rays per scan over the field of view {self.fov:.3g} rad; "
                f"at most {MAX_RAYS} (anglereso >= {self.fov / MAX_RAYS:.3g})", file=None,
                field=f"{source} anglereso")
        _check_as_setup(self, source)

    @property
    def cyclic(self) -> bool:
        """A full-circle scanner (its first and last rays are neighbours)."""
        return self.fov >= 2 * math.pi - 1.5 * self.anglereso

    def ray_angles(self) -> NDArray[np.float64]:
        """Ray directions in the sensor frame [rad], ``(n_rays,)``, in scan order."""
        if self.cyclic:
            n = int(round(2 * math.pi / self.anglereso))
            return -math.pi + self.anglereso * np.arange(n)
        n = int(math.floor(self.fov / self.anglereso + 1e-9)) + 1
        return -0.5 * self.fov + self.anglereso * np.arange(n)


#: Ranges ``(low, high]`` of the simulator's own fields (units as in :class:`SimConfig`);
#: ``reach`` may equal its low end. The fields written into the setup are checked as
#: that setup is (:func:`_check_as_setup`).
SIM_LIMITS: dict[str, tuple[float, float]] = {
    "dt": (1e-4, 10.0), "scan_every": (0, 1000), "v": (0.0, 10.0), "w_max": (0.0, 20.0),
    "k_heading": (0.0, 100.0), "reach": (1e-3, 100.0), "fov": (0.0, 2 * math.pi + 1e-12),
    "beacon_hits": (0, 1000), "C0": (0.0, 1e8), "Cb": (0.0, 1e8),
    "rbsensor": (-1, 1), "rbstdrho": (0.0, 10.0), "rbstdphi": (0.0, 3.2),
}
#: Most rays per laser scan.
MAX_RAYS = 36000
#: Largest simulation: ray-wall intersections over the run, encoder readings, points
#: (scan points and beacon hits) written.
MAX_WORK = 1e9
MAX_ENCODER_READINGS = 2_000_000
MAX_POINTS = 20_000_000

#: Setup fields the simulator writes -> its own field (for the messages).
_SETUP_TO_SIM = {"robot.b": "b", "robot.rl": "rl", "robot.rr": "rr", "robot.C": "C0",
                 "robot.x": "start", "sensor1.kl": "kl", "sensor1.kr": "kr",
                 "sensor2.rs": "rs", "sensor2.anglereso": "anglereso",
                 "sensor2.stdrho": "stdrho", "sensor2.xs": "xs", "sensor3.xs": "xs"}


def _check_as_setup(cfg: SimConfig, source: str) -> None:
    """:func:`_check_setup_text`, remembered for the last 64 (hashable) configurations
    (a Monte-Carlo run checks the same one for every seed)."""
    try:
        hash(cfg)
    except TypeError:                       # a list given for xs
        return _check_setup_text(cfg, source)
    return _check_setup_cached(cfg, source)


def _check_setup_text(cfg: SimConfig, source: str) -> None:
    """Write the setup of a probe simulation with ``cfg`` (one wall, one beacon), read it
    back as ``slam`` would, and turn a complaint into one about the simulation field."""
    from navbook.io import Experiment
    from navbook.io.errors import SetupFileError
    from navbook.io.matlab import parse_matlab_setup
    from navbook.slam import check_slam

    w = World(np.array([[0.0, -1.0, 0.0, 1.0]]), np.array([[1.0, 0.0]]),
              np.array([[2.0, 0.0], [3.0, 0.0]]), np.array([2.0, 0.0, 0.0]), "probe")
    probe = Simulation(w, cfg, 0, np.zeros((0, 3)), np.zeros((0, 5)))
    try:
        parsed = parse_matlab_setup(_setup_text("probe", probe), "<probe>")
        check_slam(Experiment.from_dict(parsed.fields, check_files=False))
    except SetupFileError as e:
        f = (e.field or "").removeprefix("params.")
        sim_field = _SETUP_TO_SIM.get(f, f)
        raise NavbookInputError(f"{e.reason} (it becomes params.{f} of the setup written)",
                                file=None, field=f"{source} {sim_field}") from None


_check_setup_cached = functools.lru_cache(maxsize=64)(_check_setup_text)


def _run_limits(world: World, cfg: SimConfig) -> tuple[float, int]:
    """``(cost of one step in ray-wall intersections and points, most steps within
    :data:`MAX_WORK`, :data:`MAX_ENCODER_READINGS` and :data:`MAX_POINTS`)``."""
    rays = cfg.fov / cfg.anglereso + 1
    nw, nb = len(world.walls), len(world.beacons)
    work = rays * max(nw, 1) + nb * (nw + cfg.beacon_hits)
    points = rays + nb * cfg.beacon_hits
    most = min(MAX_WORK / work, MAX_ENCODER_READINGS / cfg.scan_every, MAX_POINTS / points)
    return work, int(min(most, MAX_STEPS))


def _estimated_steps(world: World, cfg: SimConfig) -> int:
    """Steps to drive the path once: its length at ``v``, its turns at ``w_max``."""
    d = np.diff(world.path, axis=0)
    length = float(np.hypot(d[:, 0], d[:, 1]).sum())
    heading = np.arctan2(d[:, 1], d[:, 0])
    turns = float(np.abs(wrap_angle(np.diff(heading))).sum()) if len(heading) > 1 else 0.0
    per_step = cfg.dt * cfg.scan_every
    return int(math.ceil((length / cfg.v + turns / cfg.w_max) / per_step)) + 2


# ---------------------------------------------------------------------------- the run
@dataclass
class Simulation:
    """Everything :func:`simulate` produced (in memory).

    Attributes
    ----------
    world : World
    config : SimConfig
    seed : int or None
    enc : ndarray, shape (n_enc, 3)
        ``(t, φ_l, φ_r)`` as written.
    truth : ndarray, shape (steps, 5)
        ``(step, t, x, y, θ)`` at each scan.
    scans, beacon_hits : list of ndarray, shape (k, 2)
        Sensor-frame points of each step.
    scan_labels, beacon_labels : list of ndarray of int, shape (k,)
        World feature id that produced each point (0: none).
    """

    world: World
    config: SimConfig
    seed: int | None
    enc: NDArray[np.float64]
    truth: NDArray[np.float64]
    scans: list[NDArray[np.float64]] = field(default_factory=list)
    scan_labels: list[NDArray[np.int64]] = field(default_factory=list)
    beacon_hits: list[NDArray[np.float64]] = field(default_factory=list)
    beacon_labels: list[NDArray[np.int64]] = field(default_factory=list)
    rb_measurements: list[NDArray[np.float64]] = field(default_factory=list)
    rb_labels: list[NDArray[np.int64]] = field(default_factory=list)
    #: Why the run has fewer steps than asked for (an open path ended), else "".
    note: str = ""

    @property
    def n_steps(self) -> int:
        return len(self.truth)


class _Follower:
    """Differential-drive waypoint follower: turn towards the next waypoint (turning on
    the spot when it lies more than 90° off), drive at ``v`` otherwise."""

    def __init__(self, world: World, cfg: SimConfig) -> None:
        self.path = world.path
        self._pts = world.path.tolist()         # floats: the same differences, faster
        self.cfg = cfg
        self.i = 1
        self.done = False

    def command(self, pose: NDArray[np.float64]) -> tuple[float, float]:
        """``(s_l, s_r)`` commanded for the next period [m]."""
        cfg = self.cfg
        if self.done:                          # the end of an open path: stand still
            return 0.0, 0.0
        for _ in range(len(self.path) + 1):
            tgt = self._pts[self.i]
            dx, dy = tgt[0] - pose[0], tgt[1] - pose[1]
            if math.hypot(dx, dy) > cfg.reach:
                break
            self.i += 1
            if self.i >= len(self.path):
                if np.hypot(*(self.path[-1] - self.path[0])) < 1e-9:
                    self.i = 1
                else:
                    self.done = True
                    return 0.0, 0.0
        else:                                   # every waypoint within reach: nothing to do
            self.done = True
            return 0.0, 0.0
        e = float(wrap_angle(math.atan2(dy, dx) - pose[2]))
        w = max(-cfg.w_max, min(cfg.w_max, cfg.k_heading * e))
        v = cfg.v * max(0.0, math.cos(e)) ** 2 if abs(e) < math.pi / 2 else 0.0
        dist = math.hypot(dx, dy)
        v = min(v, dist / cfg.dt, 0.5 * cfg.w_max * dist)   # turn radius <= dist/2: no orbit
        return ((v - 0.5 * w * cfg.b) * cfg.dt, (v + 0.5 * w * cfg.b) * cfg.dt)


def _ray_cast(origin: NDArray[np.float64], angles: NDArray[np.float64],
              walls: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distance to the nearest wall along each ray and the wall's 1-based index (0: none);
    ``inf`` where nothing is hit. ``O(rays × walls)``."""
    n = angles.size
    if len(walls) == 0 or n == 0:
        return np.full(n, np.inf), np.zeros(n, np.int64)
    chunk = max(1, (1 << 18) // n)              # walls per pass: (n, chunk) temporaries
    if len(walls) > chunk:                      # of at most 2 MB each
        dist, lab = np.full(n, np.inf), np.zeros(n, np.int64)
        for j0 in range(0, len(walls), chunk):
            dj, lj = _ray_cast(origin, angles, walls[j0:j0 + chunk])
            closer = dj < dist
            dist[closer] = dj[closer]
            lab[closer] = lj[closer] + j0
        return dist, lab
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]      # (n, 1)
    p1 = walls[:, 0:2]
    e = walls[:, 2:4] - p1                                         # (W, 2)
    w0 = p1 - origin                                               # (W, 2)
    ex, ey, wx, wy = e[:, 0], e[:, 1], w0[:, 0], w0[:, 1]
    den = dx * ey - dy * ex                                        # d × e, (n, W)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / den                              # (W,) / (n, W)
        u = (wx * dy - wy * dx) / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    t[~ok] = np.inf
    j = np.argmin(t, axis=1)
    dist = t[np.arange(n), j]
    lab = np.where(np.isfinite(dist), j + 1, 0).astype(np.int64)
    return dist, lab


def _walls_within(origin: NDArray[np.float64], walls: NDArray[np.float64],
                  rs: float) -> NDArray[np.intp]:
    """Indices of the walls that come within ``rs`` of ``origin`` (the others cannot be
    hit by a ray of the laser's range); ``O(walls)``."""
    if len(walls) == 0:
        return np.zeros(0, np.intp)
    p1, e = walls[:, 0:2], walls[:, 2:4] - walls[:, 0:2]
    t = np.clip(((origin - p1) * e).sum(axis=1) / (e * e).sum(axis=1), 0.0, 1.0)
    d = np.hypot(*(p1 + t[:, None] * e - origin).T)
    return np.flatnonzero(d <= rs * (1 + 1e-9) + 1e-9)


def _sensor_pose(pose: NDArray[np.float64], xs: Sequence[float]) -> NDArray[np.float64]:
    """``compound(pose, xs)`` of a ``(3,)`` pose, written out (the same operations as
    :func:`navbook.geometry.compound`, without its checks and broadcasting)."""
    a = np.asarray(pose, dtype=float).reshape(3)
    b = np.asarray(xs, dtype=float).reshape(3)
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([b[0] * c - b[1] * s + a[0], b[0] * s + b[1] * c + a[1],
                     fold_once(a[2] + b[2])], dtype=float)


def _laser(pose: NDArray[np.float64], world: World, cfg: SimConfig,
           rng: np.random.Generator, sp: NDArray[np.float64] | None = None,
           angles: NDArray[np.float64] | None = None
           ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """One scan; ``sp`` (the sensor pose) and ``angles`` (``cfg.ray_angles()``) when the
    caller has them already. Only the walls within range are cast against."""
    sp = _sensor_pose(pose, cfg.xs) if sp is None else sp
    a = cfg.ray_angles() if angles is None else angles
    near = _walls_within(sp[:2], world.walls, cfg.rs)
    dist, lab = _ray_cast(sp[:2], sp[2] + a, world.walls[near])
    if near.size:
        lab = np.where(lab > 0, near[np.maximum(lab - 1, 0)] + 1, 0)
    rho = dist + cfg.stdrho * rng.standard_normal(a.size)
    keep = np.isfinite(dist) & (dist <= cfg.rs) & (rho > 0)
    rho, a = rho[keep], a[keep]
    return np.column_stack([rho * np.cos(a), rho * np.sin(a)]), lab[keep]


def _beacons_seen(sp: NDArray[np.float64], world: World, cfg: SimConfig
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                             NDArray[np.bool_]]:
    """The world's beacons seen from the sensor pose ``sp`` ``(3,)``: their positions in
    the sensor frame ``(B, 2)`` [m], distances and bearings ``(B,)`` [m, rad], and which
    are visible ``(B,)``: within range ``rs`` and the field of view ``fov``, not behind a
    wall. Shared by the beacon sensor and the range-bearing sensor."""
    c, s = math.cos(sp[2]), math.sin(sp[2])
    rel = world.beacons - sp[:2]
    local = np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
    dist = np.hypot(local[:, 0], local[:, 1])
    bearing = np.arctan2(local[:, 1], local[:, 0])
    seen = (dist <= cfg.rs) & (dist > 1e-6)
    if not cfg.cyclic:
        seen &= np.abs(bearing) <= 0.5 * cfg.fov
    if len(world.walls):
        wd, _ = _ray_cast(sp[:2], sp[2] + bearing, world.walls)
        seen &= ~(wd < dist - 1e-6)            # a wall in front of the beacon hides it
    return local, dist, bearing, seen


def _beacons(pose: NDArray[np.float64], world: World, cfg: SimConfig,
             rng: np.random.Generator, sp: NDArray[np.float64] | None = None
             ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    if len(world.beacons) == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    sp = _sensor_pose(pose, cfg.xs) if sp is None else sp
    local, dist, bearing, seen = _beacons_seen(sp, world, cfg)
    order = np.argsort(bearing, kind="stable")
    order = order[seen[order]]
    if not len(order):
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    hits = cfg.beacon_hits
    sd = math.sqrt(cfg.Cb)
    # one draw for all beacons: the generator's stream is the same as one draw per beacon
    noise = rng.standard_normal((len(order) * hits, 2)).reshape(len(order), hits, 2)
    pts = (local[order][:, None, :] + sd * noise).reshape(-1, 2)
    labs = np.repeat(len(world.walls) + 1 + order.astype(np.int64), hits)
    return pts, labs


#: Simulations kept in this process by :func:`_memoized` (a notebook's Monte Carlo
#: loops simulate the same seeds for every filter setting): runs of at most
#: ``_MEMO_RUN`` steps, at most ``_MEMO_STEPS`` steps in all.
_MEMO_RUN = 1_000
_MEMO_STEPS = 10_000
_memo: dict[str, Simulation] = {}


def _memoized(fn: Any) -> Any:
    """Keep the results of :func:`simulate` by their inputs (world, steps, seed, config)
    and hand out copies: a simulation is a function of them, so a repeated call gives the
    same bytes without simulating again. Not with a caller's ``rng`` (its state is an
    input too), nor for long runs (``_MEMO_RUN``), nor past ``_MEMO_STEPS`` steps in all
    (the oldest are dropped)."""
    import copy
    import functools

    @functools.wraps(fn)
    def wrapper(world: World, steps: int | None = None, *, seed: int | None = 0,
                config: SimConfig | None = None,
                rng: np.random.Generator | None = None) -> Simulation:
        if rng is not None or seed is None or not isinstance(world, World):
            return fn(world, steps, seed=seed, config=config, rng=rng)
        try:
            key = json.dumps([world.to_dict(), steps, int(seed),
                              asdict(config or SimConfig())], sort_keys=True, default=repr)
        except (TypeError, ValueError, OverflowError):
            return fn(world, steps, seed=seed, config=config, rng=rng)
        got = _memo.get(key)
        if got is not None:
            return copy.deepcopy(got)
        got = fn(world, steps, seed=seed, config=config, rng=rng)
        if got.n_steps <= _MEMO_RUN:
            _memo[key] = copy.deepcopy(got)
            while sum(v.n_steps for v in _memo.values()) > _MEMO_STEPS:
                del _memo[next(iter(_memo))]
        return got

    return wrapper


def _range_bearing(pose: NDArray[np.float64], world: World, cfg: SimConfig,
                   rng: np.random.Generator
                   ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The range-bearing sensor (at the robot's origin): ``(ρ, φ)`` of every visible
    beacon with noise ``N(0, diag(rbstdrho², rbstdphi²))``, in bearing order, ``(k, 2)``,
    and the beacons' world feature ids ``(k,)``. Visible as for the beacon sensor
    (range ``rs``, field of view ``fov``, not behind a wall)."""
    if len(world.beacons) == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    _, dist, bearing, seen = _beacons_seen(pose, world, cfg)
    order = [int(i) for i in np.argsort(bearing, kind="stable") if seen[i]]
    if not order:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    z = np.column_stack([dist[order], bearing[order]])
    z += rng.standard_normal(z.shape) * [cfg.rbstdrho, cfg.rbstdphi]
    return z, np.array([len(world.walls) + 1 + i for i in order], np.int64)


@_memoized
def simulate(world: World, steps: int | None = None, *, seed: int | None = 0,
             config: SimConfig | None = None,
             rng: np.random.Generator | None = None) -> Simulation:
    """Drive the robot through the world's waypoints and record what it senses.

    Parameters
    ----------
    world : World
    steps : int, optional
        Number of laser scans (SLAM steps). Default: until the path is driven once.
        A closed path is driven again as long as needed; an open one ends the run.
    seed : int or None
        Seed of the one :class:`numpy.random.Generator` (ignored when ``rng`` is given).
    config : SimConfig, optional
    rng : numpy.random.Generator, optional

    Returns
    -------
    Simulation
    """
    cfg = config or SimConfig()
    cfg.check()
    if steps is not None and (isinstance(steps, bool) or int(steps) != steps or steps < 1):
        raise NavbookInputError(f"must be an integer >= 1, got {steps!r}", file=None,
                                field="--steps")
    if steps is not None and steps > MAX_STEPS:
        raise NavbookInputError(f"must be at most {MAX_STEPS}, got {steps}", file=None,
                                field="--steps")
    work, most = _run_limits(world, cfg)
    want = steps if steps is not None else _estimated_steps(world, cfg)
    if want > most:
        what = f"{want} steps" if steps is not None else f"about {want} steps (the path)"
        raise NavbookInputError(
            f"{what} would cost too much: {work:.3g} ray-wall intersections and points "
            f"a step, {cfg.scan_every} encoder readings a step; at most {most} steps "
            "with these settings (fewer walls, a coarser anglereso, fewer beacon_hits "
            "or a smaller scan_every)", file=None,
            field="--steps" if steps is not None else "path")
    rng = rng if rng is not None else np.random.default_rng(seed)
    pose = world.start + math.sqrt(cfg.C0) * rng.standard_normal(3)
    pose[2] %= 2 * math.pi
    angles = cfg.ray_angles()
    pose = tuple(float(v) for v in pose)        # floats in the loop (odometry on floats)
    follow = _Follower(world, cfg)
    phl = phr = 0.0                              # wheel angles (floats: the same sums)
    t_i = 0
    sim = Simulation(world, cfg, seed, np.zeros((0, 3)), np.zeros((0, 5)))
    enc: list[tuple[float, float, float]] = []
    truth: list[tuple[float, ...]] = []
    limit = steps if steps is not None else most
    laps = 0
    while len(truth) < limit:
        t = round(t_i * cfg.dt, 9)
        enc.append((t, phl, phr))
        if t_i % cfg.scan_every == 0:
            truth.append((len(truth) + 1, t, *pose))
            pa = np.array(pose)
            sp = _sensor_pose(pa, cfg.xs)
            p, lab = _laser(pa, world, cfg, rng, sp, angles)
            sim.scans.append(p)
            sim.scan_labels.append(lab)
            p, lab = _beacons(pa, world, cfg, rng, sp)
            sim.beacon_hits.append(p)
            sim.beacon_labels.append(lab)
            if cfg.rbsensor:
                p, lab = _range_bearing(pose, world, cfg, rng)
                sim.rb_measurements.append(p)
                sim.rb_labels.append(lab)
            if follow.done or (steps is None and laps > 0):
                break
        i_before = follow.i
        s_l, s_r = follow.command(pose)
        if follow.i < i_before:                 # wrapped around a closed path
            laps += 1
        # the encoders count the commanded displacement; the wheels roll it with the
        # Chong-Kleeman error the filter assumes
        phl += s_l / cfg.rl
        phr += s_r / cfg.rr
        tl = s_l + math.sqrt(cfg.kl * abs(s_l)) * rng.standard_normal()
        tr = s_r + math.sqrt(cfg.kr * abs(s_r)) * rng.standard_normal()
        pose = _increment(*pose, float(tl), float(tr), float(cfg.b))  # odometry_step
        t_i += 1
    if steps is None and not (follow.done or laps > 0):
        raise NavbookInputError(f"the robot did not finish the path within {limit} steps "
                                "(is a waypoint unreachable?); give --steps", file=None,
                                field="path")
    if steps is not None and len(truth) < steps:
        sim.note = (f"the open path ends after {len(truth)} of the {steps} steps asked for "
                    "(a path whose last point is its first is driven again)")
    sim.enc = np.array(enc, dtype=float).reshape(-1, 3)
    sim.truth = np.array(truth, dtype=float).reshape(-1, 5)
    return sim


# ---------------------------------------------------------------------------- files
def _num(v: float) -> str:
    return repr(float(v))


def _scan_line(label: str, t: float, pts: NDArray[np.float64]) -> str:
    body = " ".join(f"{x:.6f} {y:.6f}" for x, y in pts)
    return f"{label} {_num(t)} {len(pts)}" + (f" {body}" if body else "") + "\n"


def _setup_text(name: str, sim: Simulation) -> str:
    cfg, w = sim.config, sim.world
    xs = "; ".join(_num(v) for v in cfg.xs)
    x0 = "; ".join(_num(v) for v in w.start)
    lo = np.vstack([w.walls[:, 0:2], w.walls[:, 2:4], w.beacons, w.path]).min(axis=0) - 1
    hi = np.vstack([w.walls[:, 0:2], w.walls[:, 2:4], w.beacons, w.path]).max(axis=0) + 1
    lines = [
        f"% navbook simulation of world {_mstr(w.name)}, seed {sim.seed}: "
        f"{sim.n_steps} steps.",
        "% Noise parameters are those simulated; no systematic errors, so compensa =",
        "% compensr = 0. Written by navbook.sim; the true poses are in truth.csv.",
        "params.sensor1.name = 'simulated wheel encoders';",
        f"params.sensor1.datafile = {_mstr(name + '.enc')};",
        "params.sensor1.label = 'E';",
        "params.sensor1.isrelative = 1;",
        "params.sensor1.indexstr = '1,2,3,4';",
        f"params.sensor1.kl = {_num(cfg.kl)};",
        f"params.sensor1.kr = {_num(cfg.kr)};",
        "params.sensor2.name = 'simulated laser';",
        f"params.sensor2.datafile = {_mstr(name + '.scn')};",
        "params.sensor2.label = 'S';",
        "params.sensor2.indexstr = '1,2,3,4:2:end,5:2:end';",
        f"params.sensor2.rs = {_num(cfg.rs)};",
        f"params.sensor2.anglereso = {_num(cfg.anglereso)};",
        f"params.sensor2.stdrho = {_num(cfg.stdrho)};",
        f"params.sensor2.xs = [{xs}];",
    ]
    if len(w.walls):
        lines.append("params.sensor2.extractionfnc = 'extractlines';")
    if len(w.beacons):
        lines += [
            "params.sensor3.name = 'simulated beacon reflections';",
            f"params.sensor3.datafile = {_mstr(name + '.bcn')};",
            "params.sensor3.label = 'B';",
            "params.sensor3.indexstr = '1,2,3,4:2:end,5:2:end';",
            "params.sensor3.extractionfnc = 'extractbeacons';",
            f"params.sensor3.xs = [{xs}];",
        ]
    if len(w.beacons) and cfg.rbsensor:
        lines += [
            "params.sensor4.name = 'simulated range-bearing sensor';",
            f"params.sensor4.datafile = '{name}.rbn';",
            "params.sensor4.label = 'R';",
            "params.sensor4.indexstr = '1,2,3,4:2:end,5:2:end';",
            "params.sensor4.extractionfnc = 'extractrangebearing';",
            f"params.sensor4.stdrho = {_num(cfg.rbstdrho)};",
            f"params.sensor4.stdphi = {_num(cfg.rbstdphi)};",
            "params.sensor4.xs = [0; 0; 0];",
        ]
    lines += [
        "params.mastersensid = 2;",
        f"params.robot.name = {_mstr(f'simulated ({w.name})')};",
        "params.robot.class = 'robotdd';",
        "params.robot.formtype = 0;",
        f"params.robot.b = {_num(cfg.b)};",
        f"params.robot.rl = {_num(cfg.rl)};",
        f"params.robot.rr = {_num(cfg.rr)};",
        f"params.robot.x = [{x0}];",
        f"params.robot.C = {_num(cfg.C0)}*eye(3);",
        f"params.windowsize = {cfg.windowsize};",
        f"params.threshfidel = {_num(cfg.threshfidel)};",
        f"params.fusealpha = {_num(cfg.fusealpha)};",
        f"params.minlength = {_num(cfg.minlength)};",
        "params.compensa = 0;",
        "params.compensr = 0;",
        f"params.cyclic = {int(cfg.cyclic)};",
        f"params.beaconthreshdist = {_num(cfg.beaconthreshdist)};",
        "params.ignoredist = 0.1;",
        f"params.minnpoints = {cfg.minnpoints};",
        f"params.Cb = {_num(cfg.Cb)}*eye(2);",
        f"params.alpha = {_num(cfg.alpha)};",
        f"params.axisvec = [{lo[0]:g} {hi[0]:g} {lo[1]:g} {hi[1]:g}];",
    ]
    return "\n".join(lines) + "\n"


def write_experiment(sim: Simulation, folder: str | os.PathLike[str],
                     name: str | None = None) -> Path:
    """Write a simulation as an experiment in the toolbox's format; returns the setup path.

    Files (see the module docstring): ``<name>setup.m``, ``<name>.enc``, ``<name>.scn``,
    ``<name>.bcn`` (when the world has beacons), ``truth.csv``, ``world.json``,
    ``labels.csv``, ``world_input.json`` (the world as simulated) and ``simconfig.json``.
    Everything is written into a temporary folder beside ``folder``
    (``.<folder>.navbook-tmp-<pid>-…``) and moved in at the end, so nothing is
    half-written; it is removed on any error or interruption, and one that a killed
    process left behind is removed by the next write beside it.
    """
    folder = Path(folder)
    name = file_stem(name or f"sim{sim.world.name}")
    folder.parent.mkdir(parents=True, exist_ok=True)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise NavbookInputError("exists and is not an empty folder", file=str(folder))
    _remove_stale(folder)
    tmp = Path(tempfile.mkdtemp(prefix=f"{_tmp_prefix(folder)}{os.getpid()}-",
                                dir=folder.parent))
    try:
        with open(tmp / f"{name}.enc", "w") as f:
            f.writelines(f"E {_num(t)} {_num(a)} {_num(b)}\n" for t, a, b in sim.enc)
        times = sim.truth[:, 1]
        with open(tmp / f"{name}.scn", "w") as f:
            f.writelines(_scan_line("S", t, p) for t, p in zip(times, sim.scans, strict=True))
        if len(sim.world.beacons):
            with open(tmp / f"{name}.bcn", "w") as f:
                f.writelines(_scan_line("B", t, p)
                             for t, p in zip(times, sim.beacon_hits, strict=True))
        if len(sim.world.beacons) and sim.config.rbsensor:
            with open(tmp / f"{name}.rbn", "w") as f:
                f.writelines(_scan_line("R", t, p)
                             for t, p in zip(times, sim.rb_measurements, strict=True))
        (tmp / f"{name}setup.m").write_text(_setup_text(name, sim))
        with open(tmp / "truth.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(TRUTH_HEADER)
            for k, t, x, y, th in sim.truth:
                w.writerow([int(k), _num(t), _num(x), _num(y), _num(th)])
        with open(tmp / "labels.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(("step", "sensor", "features"))
            for k in range(sim.n_steps):
                w.writerow([k + 1, 2, " ".join(map(str, sim.scan_labels[k].tolist()))])
                if len(sim.world.beacons):
                    w.writerow([k + 1, 3, " ".join(map(str, sim.beacon_labels[k].tolist()))])
                if len(sim.world.beacons) and sim.config.rbsensor:
                    w.writerow([k + 1, 4, " ".join(map(str, sim.rb_labels[k].tolist()))])
        _write_world_map(sim.world, tmp / "world.json")
        sim.world.save(tmp / "world_input.json")
        cfg = asdict(sim.config)
        cfg["seed"] = sim.seed
        (tmp / "simconfig.json").write_text(json.dumps(cfg, indent=1) + "\n")
        if folder.exists():
            folder.rmdir()
        os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder / f"{name}setup.m"


def _tmp_prefix(folder: Path) -> str:
    return f".{folder.name[:60]}.navbook-tmp-"


def _remove_stale(folder: Path) -> None:
    """Remove the temporary folders of :func:`write_experiment` beside ``folder`` whose
    process is gone (killed before it could clean up)."""
    prefix = _tmp_prefix(folder)
    try:
        entries = list(os.scandir(folder.parent))
    except OSError:
        return
    for e in entries:
        if not e.name.startswith(prefix) or not e.is_dir(follow_symlinks=False):
            continue
        pid = e.name[len(prefix):].split("-", 1)[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
            continue                             # its writer is still running
        except ProcessLookupError:
            pass
        except (PermissionError, OverflowError, OSError):
            continue
        shutil.rmtree(e.path, ignore_errors=True)


def _write_world_map(world: World, path: Path) -> None:
    """``world.feature_map().save(path)`` with ``"covariance": "zero"`` (the true map's
    covariance is zero) and one entity at a time: memory and file linear in the world's
    size (a dense zero covariance of 20 000 walls would be 12.8 GB)."""
    robot = DiffDriveRobot("truth", world.start, np.zeros((3, 3)))
    lines = world.wall_lines()
    state = [*world.start.tolist(), *lines.ravel().tolist(), *world.beacons.ravel().tolist()]
    dumps = json.dumps
    with open(path, "w", encoding="utf-8") as f:
        f.write("{\n")
        f.write(f' "format": "navbook-map",\n "version": 1,\n'
                f' "name": {dumps(f"{world.name} (true features)")},\n "time": 0.0,\n')
        f.write(f' "state": {dumps(state, allow_nan=False)},\n "covariance": "zero",\n')
        f.write(' "entities": [\n')
        f.write("  " + dumps({"type": robot.kind, "id": 0, "index": [0, 1, 2],
                              "extras": robot.params()}))
        pos, fid = 3, 1
        for w in world.walls:
            f.write(",\n  " + dumps({"type": ArLineFeature.kind, "id": fid,
                                     "index": [pos, pos + 1],
                                     "extras": {"endpoints": [[[float(w[0]), float(w[1])],
                                                               [float(w[2]), float(w[3])]]]}}))
            pos, fid = pos + 2, fid + 1
        for _ in world.beacons:
            f.write(",\n  " + dumps({"type": PointFeature.kind, "id": fid,
                                     "index": [pos, pos + 1], "extras": {}}))
            pos, fid = pos + 2, fid + 1
        f.write("\n ]\n}\n")


class TruthFileError(NavbookInputError):
    """A ``truth.csv`` (or ``labels.csv``) is malformed."""

    kind = "truth file"


def read_truth(path: str | os.PathLike[str]) -> NDArray[np.float64]:
    """Read ``truth.csv``: an array ``(steps, 5)`` of ``step, time, x, y, θ``.

    Raises
    ------
    TruthFileError
        Wrong header, a row that is not five finite numbers, steps not increasing, a
        time or pose beyond ±1e6 (s, m, rad; the NEES would overflow).
    """
    a = read_numeric_csv(path, TRUTH_HEADER, TruthFileError)
    bad = np.flatnonzero((np.abs(a[:, 1:5]) > 1e6).any(axis=1))
    if bad.size:
        raise TruthFileError("time and pose must be at most 1e6 (s, m, rad) in size",
                             file=os.fspath(path), line=int(bad[0]) + 2, field="row")
    return a


def read_labels(path: str | os.PathLike[str]) -> dict[tuple[int, int], NDArray[np.int64]]:
    """Read ``labels.csv``: ``{(step, sensor): feature ids of the points (k,)}``."""
    p = Path(path)
    rows = read_csv_rows(p, ("step", "sensor", "features"), TruthFileError)
    out: dict[tuple[int, int], NDArray[np.int64]] = {}
    for i, r in enumerate(rows):
        try:
            if len(r) != 3:
                raise ValueError
            out[(int(r[0]), int(r[1]))] = np.array([int(v) for v in r[2].split()], np.int64)
        except ValueError:
            raise TruthFileError(f"expected step,sensor,ids, got {','.join(r)[:60]!r}",
                                 file=str(p), line=i + 2, field="row") from None
    return out


# ---------------------------------------------------------------------------- known DA
class _WorldFeatures:
    """The features of a ``world.json`` by id, without its covariance (which may be
    ``"zero"`` or dense): ``entity(fid)`` gives ``.cls`` and ``.x``. Linear in the
    file's size, so a world of 20 000 walls needs no 12.8 GB covariance."""

    def __init__(self, path: Path) -> None:
        from navbook.features import get_feature_class
        from navbook.map import MapFileError

        src = os.fspath(path)
        d = parse_json(read_text(path, MapFileError), src, MapFileError)
        try:
            x = np.asarray(d["state"], dtype=float)
            self._by_id: dict[int, tuple[type, NDArray[np.float64]]] = {}
            for k, e in enumerate(d["entities"]):
                if k == 0:
                    continue                     # the robot
                cls = get_feature_class(e["type"])
                idx = [int(i) for i in e["index"]]
                self._by_id[int(e["id"])] = (cls, x[idx])
        except (KeyError, TypeError, ValueError, IndexError, OverflowError) as exc:
            raise MapFileError(f"not a world map ({excerpt(exc)})", file=src) from None

    def entity(self, fid: int) -> Any:
        from types import SimpleNamespace

        cls, x = self._by_id[fid]
        return SimpleNamespace(cls=cls, x=x)


class KnownAssociation:
    """Pair observations with map features by the simulator's labels (not NNSF).

    Use as ``run_slam(exp, associate=KnownAssociation(exp))`` (or ``associate="labels"``).
    In each step the world features that produced points (``labels.csv``) are the
    candidates; each extracted observation is given the candidate of its type whose
    measurement from the *true* pose (``truth.csv``, ``world.json``) is nearest in the
    observation's Mahalanobis distance (an observation no candidate explains within
    ``chi2inv(0.99999, dim)`` is dropped). The first observation of a world feature adds
    it to the map; later ones are paired with that map feature, whatever the gate says.
    """

    def __init__(self, experiment: Experiment | str | os.PathLike[str]) -> None:
        folder = (Path(experiment) if isinstance(experiment, (str, os.PathLike))
                  else Path(experiment.base_dir))
        if folder.is_file():
            folder = folder.parent
        self.truth = {int(r[0]): r[2:5] for r in read_truth(folder / "truth.csv")}
        self.labels = read_labels(folder / "labels.csv")
        self._seen: dict[int, set[int]] = {}
        for (kk, _sid), ids in self.labels.items():
            self._seen.setdefault(kk, set()).update(int(i) for i in ids if i > 0)
        self.world = _WorldFeatures(folder / "world.json")
        self.to_map: dict[int, int] = {}      # world feature id -> map feature id
        self._map: Any = None                 # weak reference to the map of this run

    def reset(self) -> None:
        """Forget the map ids of a previous run. Done by itself when it is called with
        another map than before (a new ``run_slam``), so one object can serve many runs
        and each gives what a fresh one would."""
        self.to_map = {}
        self._map = None

    def _follow(self, m: StochasticMap) -> None:
        import weakref

        if self._map is None or self._map() is not m:
            self.to_map = {}
            self._map = weakref.ref(m)

    def world_feature(self, k: int, obs: Any) -> int | None:
        """The world feature id observation ``obs`` of step ``k`` comes from, or None."""
        from navbook.stats import chi2inv

        cands = self._seen.get(k, set())
        pose = self.truth.get(k)
        if pose is None:
            return None
        best, best_d = None, chi2inv(0.99999, type(obs).dim)
        for fid in sorted(cands):
            e = self.world.entity(fid)
            if not issubclass(type(obs), e.cls):     # a range-bearing point is a point
                continue
            z, _, _ = type(obs).predict(e.x, pose)
            if issubclass(e.cls, ArLineFeature) and z[1] < 0:   # (α, −r) ≡ (α + π, r)
                z = np.array([z[0] + math.pi, -z[1]])
            nu = e.cls.innovation(obs.x, z)
            d = float(nu @ np.linalg.solve(obs.C, nu))
            if d < best_d:
                best, best_d = fid, d
        return best

    def __call__(self, m: StochasticMap, prediction: MeasurementPrediction,
                 observations: Sequence[Any], step: Step, alpha: float) -> Matching:
        from navbook.slam import Matching, Pairing, match_nnsf

        self._follow(m)
        nn = match_nnsf(prediction, observations, alpha)      # for the distance table
        pos = {fid: j for j, fid in enumerate(prediction.ids)}
        pairings, new, dropped = [], [], []
        used: set[int] = set()
        next_id = m.next_id()
        for i, obs in enumerate(observations):
            wf = self.world_feature(step.k, obs)
            if wf is None or wf in used:
                dropped.append(i)
                continue
            used.add(wf)
            mid = self.to_map.get(wf)
            if mid is not None and mid in pos:
                j = pos[mid]
                pairings.append(Pairing(i, j, mid, float(nn.distances[i, j])))
            else:
                new.append(i)
                self.to_map[wf] = next_id
                next_id += 1
        return Matching(pairings, new, dropped, nn.distances, nn.candidates, nn.gates)


def world_features_of(m: StochasticMap, world: StochasticMap) -> dict[int, int | None]:
    """Which world feature each map feature estimates: the nearest of its type.

    Nearest in the map feature's own Mahalanobis distance (its covariance block, angles
    unwrapped; a line in both its forms ``(α, r)`` and ``(α + π, −r)``), so an estimate
    is given to the world feature it is statistically closest to.

    Parameters
    ----------
    m : StochasticMap
        An estimated map.
    world : StochasticMap
        The world's features (``world.json``, :meth:`World.feature_map`).

    Returns
    -------
    dict of int to int or None
        ``{map feature id: world feature id}`` (``None`` when the world has no feature of
        that type). Two map features with one world feature are duplicates.
    """
    out: dict[int, int | None] = {}
    wf = [(e.id, e.cls, e.x) for e in world]
    for e in m:
        best, best_d = None, math.inf
        Ci = np.linalg.pinv(e.C)
        forms = [e.x]
        if issubclass(e.cls, ArLineFeature):   # (α, r) ≡ (α + π, −r): a line through 0
            forms.append(np.array([e.x[0] + math.pi, -e.x[1]]))
        for wid, cls, wx in wf:
            if not issubclass(e.cls, cls) and not issubclass(cls, e.cls):
                continue
            for x in forms:
                nu = e.cls.innovation(x, wx)
                d = float(nu @ Ci @ nu)
                if d < best_d:
                    best, best_d = wid, d
        out[e.id] = best
    return out


def known_association(experiment: Experiment | str | os.PathLike[str]) -> KnownAssociation:
    """A :class:`KnownAssociation` for a simulated experiment (its folder or setup)."""
    return KnownAssociation(experiment)


# run_slam(..., associate="labels") works once navbook.sim is imported
register_association("labels", known_association)


# ---------------------------------------------------------------------------- datasets
#: The simulated experiments that :func:`navbook.datasets.load` knows by name (registered
#: with :func:`navbook.datasets.register_simulated` when this module is imported):
#: ``{name: (world, seed)}``. Generated on first use into :func:`cache_dir`.
SIM_DATASETS = {"sim-corridor": ("corridor", 1), "sim-beacons": ("beacons", 1)}
_SIM_VERSION = 2


def cache_dir() -> Path:
    """Where generated simulated experiments live: ``$NAVBOOK_CACHE``, else
    ``$XDG_CACHE_HOME/navbook`` (default ``~/.cache/navbook``), else a temporary folder."""
    env = os.environ.get("NAVBOOK_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(xdg) / "navbook"


def sim_dataset(name: str) -> Path:
    """The setup file of the simulated experiment ``name`` (``"sim-corridor"``, …),
    generating it deterministically on first use.

    Raises
    ------
    navbook.io.DatasetNotFoundError
        Unknown name.
    """
    from navbook.io.errors import DatasetNotFoundError

    key = name.strip().lower()
    if key not in SIM_DATASETS:
        raise DatasetNotFoundError(f"unknown simulated experiment {name[:40]!r}; known: "
                                   + ", ".join(SIM_DATASETS), file=None)
    world_name, seed = SIM_DATASETS[key]
    world = shipped_world(world_name)
    stem = f"sim{world_name}"
    # the folder name changes with the generator's inputs, so a stale cache is never used
    digest = hashlib.sha256(json.dumps([_SIM_VERSION, world.to_dict(), asdict(SimConfig()),
                                        seed], sort_keys=True).encode()).hexdigest()[:12]
    for base in (cache_dir(), Path(tempfile.gettempdir()) / f"navbook-{os.getuid()}"):
        folder = base / "sim" / f"{key}-{digest}"
        setup = folder / f"{stem}setup.m"
        if setup.is_file():
            return setup
        try:
            return write_experiment(simulate(world, seed=seed), folder, stem)
        except (OSError, NavbookInputError):
            if setup.is_file():                  # another process was quicker
                return setup
            continue
    raise DatasetNotFoundError(f"cannot write the simulated experiment {key} into "
                               f"{cache_dir()} (set NAVBOOK_CACHE to a writable folder)",
                               file=None)


# navbook.datasets.load("sim-beacons") works once navbook.sim is imported
for _name in SIM_DATASETS:
    register_simulated(_name, sim_dataset)
del _name


def write_shipped_worlds(folder: str | os.PathLike[str] = _WORLD_DIR) -> list[Path]:
    """(Re)write ``navbook/worlds/*.json`` from :data:`SHIPPED_WORLDS` (maintainers)."""
    out = []
    for name, fn in SHIPPED_WORLDS.items():
        p = Path(folder) / f"{name}.json"
        fn().save(p)
        out.append(p)
    return out
