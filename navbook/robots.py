"""Differential-drive robot and its odometry error model (Chong & Kleeman, 1997).

Toolbox counterparts: ``@robot``, ``@robotdd`` (manual 2.10–2.11; exact equations in
``spec/ALGORITHMS.md`` section 4).

The default model is the correct one: signed wheel displacements throughout, correct
signs, and a prediction from two readings on. The original toolbox has three quirks in
``robotdd/predict``; ``compat=True`` (or a :class:`Compat` with some of them switched on)
reproduces them, so that results match the original to rounding. Nothing else differs
between the modes.

A robot *type* is a subclass of :class:`Robot` (toolbox ``@robot``) with a ``kind`` — the
setup file's ``params.robot.class`` — and the few methods the map and the SLAM loop use
(:meth:`Robot.predict_step`, :meth:`Robot.params`, :meth:`Robot.from_settings`); defining
one with a ``kind`` registers it, so ``params.robot.class = 'mykind'`` selects it with no
change to :mod:`navbook.slam`. :class:`DiffDriveRobot` (``robotdd``) is the toolbox's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navbook.geometry import fold_once
from navbook.io.errors import excerpt
from navbook.registry import Registry

__all__ = [
    "Compat",
    "Robot",
    "DiffDriveRobot",
    "register_robot",
    "get_robot_class",
    "robot_types",
    "ROBOT_TYPES",
    "Trajectory",
    "odometry_sensor",
    "robot_problems",
    "odometry_readings",
    "dead_reckoning",
    "setup_robot",
    "odometry_step",
    "odometry_jacobians",
]



@dataclass(frozen=True)
class Compat:
    """Which quirks of the original ``robotdd/predict`` to reproduce (spec §4).

    Every flag is off by default (the corrected model); :meth:`original` switches all of
    them on. Pass an instance, or ``True``/``False``, as ``compat`` to
    :meth:`DiffDriveRobot.predict`.

    Attributes
    ----------
    abs_displacements : bool
        Quirk 1: the Jacobians ``F_x``, ``F_u`` and their angle ``φ`` are built from
        ``|s_l|``, ``|s_r|`` instead of the signed wheel displacements (the pose itself
        is still propagated with the signed ones). Wrong when turning on the spot or
        reversing.
    cross_sign : bool
        Quirk 2: the input-noise term ``Q = F_u U F_uᵀ`` is added with its entries
        (1,3), (3,1), (2,3), (3,2) (1-based) negated — as if the third row of ``F_u``
        were ``[+1/b, −1/b]`` in the cross terms; ``Q_33`` is unchanged.
    min_three_readings : bool
        Quirk 3: with fewer than three readings in a step the pose is not predicted at
        all (``F = I``); the original tests ``nSteps > 2``.
    """

    abs_displacements: bool = False
    cross_sign: bool = False
    min_three_readings: bool = False

    @classmethod
    def original(cls) -> Compat:
        """All quirks on: the behaviour of the original toolbox."""
        return cls(True, True, True)

    @classmethod
    def corrected(cls) -> Compat:
        """All quirks off: navbook's default model."""
        return cls()

    @classmethod
    def resolve(cls, compat: bool | Compat | None) -> Compat:
        """``True`` → :meth:`original`, ``False``/``None`` → :meth:`corrected`, else as is."""
        if isinstance(compat, Compat):
            return compat
        if compat is None or compat is False:
            return cls()
        if compat is True:
            return cls.original()
        raise TypeError(f"compat must be a bool or a navbook.robots.Compat, got {compat!r}")

    @property
    def any(self) -> bool:
        """Whether any quirk is switched on."""
        return self.abs_displacements or self.cross_sign or self.min_three_readings


@dataclass(frozen=True)
class Trajectory:
    """Poses and covariances after every encoder reading of a prediction.

    Attributes
    ----------
    x : ndarray, shape (n, 3)
        Pose ``(x, y, θ)`` after reading ``i`` (row 0 is the start pose).
    C : ndarray, shape (n, 3, 3)
        Pose covariance after reading ``i``.
    """

    x: NDArray[np.float64]
    C: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.x.shape[0])


def odometry_step(pose: ArrayLike, s_l: float, s_r: float, b: float) -> NDArray[np.float64]:
    """First moment of one odometry increment (``robotdd/predict``, spec §4).

    Parameters
    ----------
    pose : array_like, shape (3,)
        Pose ``(x, y, θ)`` before the increment [m, m, rad].
    s_l, s_r : float
        Signed left and right wheel displacements ``Δφ · r`` [m].
    b : float
        Wheelbase [m].

    Returns
    -------
    ndarray, shape (3,)
        ``x + Δs cos(θ + Δθ/2)``, ``y + Δs sin(θ + Δθ/2)``, ``θ + Δθ`` folded once into
        ``[0, 2π)``, with ``Δs = (s_r + s_l)/2``, ``Δθ = (s_r − s_l)/b``.

    Notes
    -----
    :meth:`DiffDriveRobot.predict` (what the SLAM loop runs) applies this same increment
    (:func:`_dead_reckon`) once per pair of consecutive readings.
    """
    x, y, th = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    poses, _, _, _ = _dead_reckon((x, y, th), _NO_COV, [float(s_l)], [float(s_r)], float(b))
    return np.array(poses[-1])


def _increment(x: float, y: float, th: float, s_l: float, s_r: float,
               b: float) -> tuple[float, float, float]:
    """The pose after one increment on floats: the first moment of :func:`_dead_reckon`
    (the same operations in the same order, so bit for bit :func:`odometry_step`),
    without its arrays; what the simulator runs for every encoder period."""
    ds = 0.5 * (s_r + s_l)
    dth = (s_r - s_l) / b
    ph = th + 0.5 * dth
    return (x + ds * math.cos(ph), y + ds * math.sin(ph),
            fold_once(th + dth, half_open=False))


def odometry_jacobians(pose: ArrayLike, s_l: float, s_r: float, b: float,
                       compat: bool | Compat = False
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Jacobians of :func:`odometry_step` as used for the covariance.

    Parameters
    ----------
    pose : array_like, shape (3,)
        Pose before the increment.
    s_l, s_r : float
        Signed wheel displacements [m].
    b : float
        Wheelbase [m].
    compat : bool or Compat
        With quirk 1 (:attr:`Compat.abs_displacements`) the Jacobians are built from
        ``|s_l|``, ``|s_r|``; quirk 2 is *not* applied here (it acts on ``Q``).

    Returns
    -------
    F_x : ndarray, shape (3, 3)
        ``∂pose'/∂pose = [[1, 0, −Δs sin φ], [0, 1, Δs cos φ], [0, 0, 1]]``.
    F_u : ndarray, shape (3, 2)
        ``∂pose'/∂(s_l, s_r)``, ``φ = θ + Δθ/2``.

    Notes
    -----
    The entries come from :func:`_dead_reckon`, which
    :meth:`DiffDriveRobot.predict` runs for every increment.
    """
    q = Compat.resolve(compat)
    x, y, th = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    _, _, _, jac = _dead_reckon((x, y, th), _NO_COV, [float(s_l)], [float(s_r)], float(b),
                                quirk1=q.abs_displacements)
    assert jac is not None
    a0, a1, u00, u01, u10, u11, inv_b = jac
    F_x = np.array([[1.0, 0.0, a0], [0.0, 1.0, a1], [0.0, 0.0, 1.0]])
    F_u = np.array([[u00, u01], [u10, u11], [-inv_b, inv_b]])
    return F_x, F_u


Cov6 = tuple[float, float, float, float, float, float]
Jac7 = tuple[float, float, float, float, float, float, float]


def _dead_reckon(pose: tuple[float, float, float], cov: Cov6, s_l: Sequence[float],
                 s_r: Sequence[float], b: float, kl: float = 0.0, kr: float = 0.0,
                 quirk1: bool = False, sgn: float = 1.0
                 ) -> tuple[list[tuple[float, float, float]], list[Cov6], tuple[float, float],
                            Jac7 | None]:
    """Odometry over a sequence of wheel increments (``robotdd/predict``, spec §4).

    The one implementation of the odometry: :meth:`DiffDriveRobot.predict` (what the SLAM
    loop runs), :func:`odometry_step` and :func:`odometry_jacobians` all call it. It works
    on floats: the SLAM loop runs ~100 increments per step, where numpy's per-call
    overhead on 3-vectors and 3x3 matrices would cost ten times the arithmetic.

    Parameters
    ----------
    pose : (x, y, θ)
        Start pose [m, m, rad].
    cov : (C00, C01, C02, C11, C12, C22)
        Upper triangle of its covariance.
    s_l, s_r : sequence of float
        Signed left and right wheel displacements ``Δφ · r`` of each increment [m].
    b : float
        Wheelbase [m].
    kl, kr : float
        Error growth coefficients [m]: ``U = diag(k_l |s_l|, k_r |s_r|)`` is a variance in m²
        (the manual's "[1/m]" is an erratum, see the book's errata appendix).
    quirk1 : bool
        :attr:`Compat.abs_displacements`: Jacobians from ``|s_l|``, ``|s_r|``.
    sgn : float
        ``−1`` for :attr:`Compat.cross_sign` (the ``(x, θ)``, ``(y, θ)`` terms of
        ``Q = F_u U F_uᵀ`` negated), else ``1``.

    Returns
    -------
    poses : list of (x, y, θ)
        The start pose, then the pose after each increment.
    covs : list of (C00, C01, C02, C11, C12, C22)
        Likewise for the covariance.
    F : (F02, F12)
        The non-constant entries of ``F = F_n ⋯ F_1``: every ``F_x = I + (a0, a1, 0)
        e_3ᵀ``, and since ``e_3ᵀ (a0, a1, 0) = 0`` the product is ``I + (Σa0, Σa1, 0) e_3ᵀ``.
    jac : (a0, a1, u00, u01, u10, u11, 1/b) or None
        ``F_x`` and ``F_u = [[u00, u01], [u10, u11], [−1/b, 1/b]]`` of the last
        increment (``None`` without increments).
    """
    x, y, th = pose
    c00, c01, c02, c11, c12, c22 = cov
    inv_b = 1.0 / b
    u20, u21 = -inv_b, inv_b  # the third row of F_u
    poses, covs = [pose], [cov]
    f02 = f12 = -0.0  # -0.0 + a == a for every a: each sum starts at its first term
    jac = None
    cos, sin = math.cos, math.sin
    for sl, sr in zip(s_l, s_r, strict=True):
        # 1. first moment, always with the signed displacements
        ds = 0.5 * (sr + sl)
        dth = (sr - sl) / b
        ph = th + 0.5 * dth
        c, s = cos(ph), sin(ph)
        x_new, y_new, th_new = x + ds * c, y + ds * s, fold_once(th + dth, half_open=False)
        # 2. Jacobians F_x, F_u at the pose before the increment (quirk 1: from |s|)
        al, ar = abs(sl), abs(sr)
        if quirk1:
            ds = 0.5 * (ar + al)
            ph = th + 0.5 * ((ar - al) / b)
            c, s = cos(ph), sin(ph)
        k = ds * 0.5 * inv_b
        a0, a1 = -ds * s, ds * c
        u00, u01, u10, u11 = 0.5 * c + k * s, 0.5 * c - k * s, 0.5 * s - k * c, 0.5 * s + k * c
        # 3. covariance C <- F_x C F_x^T + F_u U F_u^T, written out (F_x is triangular)
        ul, ur = kl * al, kr * ar
        c00, c01, c02, c11, c12, c22 = (
            c00 + 2.0 * a0 * c02 + a0 * a0 * c22 + ul * u00 * u00 + ur * u01 * u01,
            c01 + a0 * c12 + a1 * c02 + a0 * a1 * c22 + ul * u00 * u10 + ur * u01 * u11,
            c02 + a0 * c22 + sgn * (ul * u00 * u20 + ur * u01 * u21),
            c11 + 2.0 * a1 * c12 + a1 * a1 * c22 + ul * u10 * u10 + ur * u11 * u11,
            c12 + a1 * c22 + sgn * (ul * u10 * u20 + ur * u11 * u21),
            c22 + ul * u20 * u20 + ur * u21 * u21)
        f02 += a0
        f12 += a1
        x, y, th = x_new, y_new, th_new
        poses.append((x, y, th))
        covs.append((c00, c01, c02, c11, c12, c22))
        jac = (a0, a1, u00, u01, u10, u11, inv_b)
    return poses, covs, (f02, f12), jac


_NO_COV: Cov6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _wheel_angles(readings: Any) -> NDArray[np.float64]:
    """``(n, 2)`` array of ``(φ_l, φ_r)`` from Readings (data1, data2), pairs or an array."""
    if isinstance(readings, np.ndarray):
        a = np.asarray(readings, dtype=float)
        if a.ndim != 2 or a.shape[1] != 2:
            raise ValueError(f"encoder readings array must have shape (n, 2), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("encoder readings contain NaN or inf")
        return a
    out: list[tuple[float, float]] = []
    for i, r in enumerate(readings):
        data = getattr(r, "data", None)
        pair = tuple(r) if data is None else data  # a plain pair, or a Reading's fields
        if len(pair) < 2:
            raise ValueError(f"encoder reading {i} needs two data fields (φ_l, φ_r), got {r!r}")
        left, right = pair[0], pair[1]
        # navbook.io delivers plain floats; anything else is checked field by field
        if not (isinstance(left, float) and isinstance(right, float)
                and math.isfinite(left) and math.isfinite(right)):
            left, right = (_one_number(pair[j], i, j) for j in (0, 1))
        out.append((left, right))
    return np.array(out, dtype=float).reshape(-1, 2)


def _one_number(v: Any, i: int, j: int) -> float:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.size != 1 or not math.isfinite(a[0]):
        raise ValueError(f"encoder reading {i}: data{j + 1} must be one finite number, "
                         f"got {v!r}")
    return float(a[0])


#: The robot types by ``kind`` (a :class:`navbook.registry.Registry`: one case rule, an
#: error on a duplicate kind, :class:`navbook.registry.UnknownNameError` on lookup).
ROBOT_TYPES: Registry[type[Robot]] = Registry("robot class")


def register_robot(cls: type[Robot], kind: str | None = None, *,
                   replace: bool = False) -> type[Robot]:
    """Register a robot class under ``kind`` (default ``cls.kind``); usable as a decorator.

    Subclasses of :class:`Robot` that set ``kind`` in their class body are registered
    automatically (``class Mine(DiffDriveRobot, replace=True)`` to take over a kind).
    ``replace`` allows taking a kind another class holds; without it that is a
    :class:`navbook.registry.DuplicateNameError` (re-defining the same class — a re-run
    notebook cell — is not a duplicate).
    """
    if not (isinstance(cls, type) and issubclass(cls, Robot)):
        raise TypeError(f"{cls!r} is not a subclass of navbook.robots.Robot")
    name = kind if kind is not None else getattr(cls, "kind", None)
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"robot class {cls.__name__} needs a non-empty string kind")
    return ROBOT_TYPES.register(name, cls, replace=replace)


def get_robot_class(kind: str) -> type[Robot]:
    """The robot class registered under ``kind`` (e.g. the setup's ``'robotdd'``),
    case-insensitive.

    Raises
    ------
    navbook.registry.UnknownNameError
        (a ``KeyError``) if none is; the message suggests the closest kind and lists the
        known ones.
    """
    return ROBOT_TYPES.get(kind)


def robot_types() -> dict[str, type[Robot]]:
    """A copy of the registry ``{kind: class}``."""
    return ROBOT_TYPES.as_dict()


def odometry_sensor(experiment: Any) -> int:
    """The number of the sensor that gives the odometry of ``experiment``'s robot.

    Declared by the robot class (:attr:`Robot.odometry_sensor`, 1 for ``robotdd``: the
    toolbox's wheel encoders are sensor 1). An unknown robot class gives 1.
    """
    try:
        return int(get_robot_class(experiment.robot.cls).odometry_sensor)
    except KeyError:
        return Robot.odometry_sensor


def robot_problems(experiment: Any, *, replay: bool = False) -> list[Any]:
    """What the robot of ``experiment`` needs that its settings lack (not raised).

    ``params.robot.class`` must be registered (:func:`get_robot_class`); then the class
    says what it needs (:meth:`Robot.setup_problems`, ``replay`` as there).

    Returns
    -------
    list of navbook.io.SetupFileError
        Naming the setup file, the field and its line when known.
    """
    try:
        cls = get_robot_class(experiment.robot.cls)
    except KeyError:
        known = ", ".join(ROBOT_TYPES.names())
        return [experiment.field_error(
            "robot.class", f"unknown robot class {excerpt(experiment.robot.cls, 40)!r}"
            + (f"; known: {excerpt(known, 120)}" if known else ""))]
    return list(cls.setup_problems(experiment, replay=replay))


def odometry_readings(step: Any, sensor: int) -> Any:
    """A step's readings of the odometry sensor as :meth:`Robot.predict_step` takes them:
    the fast ``(n, k)`` array of its data fields when they are all scalar
    (:meth:`navbook.io.Step.array`), else the list of readings."""
    try:
        return step.array(sensor)
    except (AttributeError, ValueError, KeyError):
        return step.sensors.get(sensor, [])


def setup_robot(experiment: Any) -> Robot:
    """The robot of an experiment's ``params.robot``, built by its registered class
    (:func:`get_robot_class`, :meth:`Robot.from_settings`)."""
    return get_robot_class(experiment.robot.cls).from_settings(experiment.robot)


def dead_reckoning(experiment: Any, start: int = 1, steps: int | None = None,
                   robot: Robot | None = None, *, compat: bool | Compat = False,
                   chain: bool | None = None) -> Iterator[tuple[Any, Robot, Trajectory]]:
    """Replay an experiment's odometry alone: ``(step, robot, path)`` for every step.

    The robot is the setup's (:func:`setup_robot`) unless given; each step is
    :meth:`Robot.replay_step` over the odometry sensor's readings
    (:func:`odometry_sensor`). When that sensor is also the master (an experiment reduced
    to its encoders), every step holds one reading and consecutive steps are chained.

    Parameters
    ----------
    experiment : navbook.io.Experiment
    start, steps : int
        As :func:`navbook.io.iter_steps`.
    robot : Robot, optional
    compat : bool or Compat
        The original's odometry quirks (:meth:`DiffDriveRobot.predict`).
    chain : bool, optional
        Pair the last reading of a step with the first of the next; default: when the
        odometry sensor is the master.

    Yields
    ------
    step : navbook.io.Step
    robot : Robot
        At the end of the step.
    path : Trajectory
        The poses of the step's readings (row 0: the pose before the step; empty when
        the step has fewer than two readings to pair).
    """
    from navbook.io import iter_steps

    sid = odometry_sensor(experiment)
    sensor = experiment.sensors[sid]
    if robot is None:
        robot = setup_robot(experiment)
    if chain is None:
        chain = experiment.master == sid
    empty = Trajectory(np.zeros((0, 3)), np.zeros((0, 3, 3)))
    prev: list[Any] = []
    for step in iter_steps(experiment, start=start, steps=steps):
        enc = list(step.sensors.get(sid, []))
        if chain:
            enc, prev = prev + enc, enc[-1:] or prev
        if len(enc) >= 2:
            robot, path = robot.replay_step(enc, sensor, compat=compat)
        else:
            path = empty
        yield step, robot, path


class Robot:
    """Base class of the robots a map can hold (toolbox ``@robot``).

    A robot has a pose ``x`` ``(3,)`` = ``(x, y, θ)`` [m, m, rad] with covariance ``C``
    ``(3, 3)``, an ``id`` and further attributes returned by :meth:`params`; the
    constructor must accept ``x=``, ``C=``, ``id=`` and the keys of :meth:`params` as
    keywords (that is how a map rebuilds its robot, also from a JSON file). A subclass
    sets ``kind`` and implements :meth:`params`, :meth:`from_settings` and
    :meth:`predict_step`.
    """

    kind: ClassVar[str]
    dim: ClassVar[int] = 3
    typename: ClassVar[str] = "robot"
    #: The number of the setup's sensor that gives this robot's odometry (the toolbox's
    #: convention: sensor 1, the wheel encoders). :func:`odometry_sensor` reads it.
    odometry_sensor: ClassVar[int] = 1
    x: NDArray[np.float64]
    C: NDArray[np.float64]
    id: int

    def __init_subclass__(cls, replace: bool = False, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if "kind" in cls.__dict__:
            register_robot(cls, replace=replace)

    def params(self) -> dict[str, Any]:
        """The non-state attributes, JSON-serialisable (map files keep them)."""
        raise NotImplementedError

    @classmethod
    def from_settings(cls, settings: Any, time: float = 0.0) -> Robot:
        """The robot of a setup file's ``params.robot`` (a :class:`navbook.io.RobotSettings`)."""
        raise NotImplementedError

    def predict_step(self, readings: Any, sensor: Any, compat: bool | Compat = False
                     ) -> tuple[Robot, NDArray[np.float64], Trajectory]:
        """Dead-reckon over one step: what the SLAM loop calls.

        Parameters
        ----------
        readings : ndarray, shape (n, k), or list of navbook.io.Reading
            The step's readings of the odometry sensor (:attr:`odometry_sensor`; an array
            of its data fields when they are all scalar, from
            :func:`odometry_readings`).
        sensor : navbook.io.SensorSettings
            The odometry sensor's settings (e.g. the error model's ``kl``, ``kr``).
        compat : bool or Compat

        Returns
        -------
        robot : Robot
            The predicted robot (``self`` unchanged).
        F : ndarray, shape (3, 3)
            Process Jacobian of the step.
        path : Trajectory
            Pose and covariance after every reading.
        """
        raise NotImplementedError

    def replay_step(self, readings: Any, sensor: Any, compat: bool | Compat = False
                    ) -> tuple[Robot, Trajectory]:
        """Dead-reckon the pose over one step for *showing* raw data (``drawrawdata``).

        Unlike :meth:`predict_step` it must work with partial settings (no error model):
        the covariance may be meaningless. The default calls :meth:`predict_step`.

        Returns
        -------
        robot : Robot
            The robot at the end of the step.
        path : Trajectory
            The poses after every reading (row 0: the start pose).
        """
        robot, _F, path = self.predict_step(readings, sensor, compat=compat)
        return robot, path

    @classmethod
    def setup_problems(cls, experiment: Any, *, replay: bool = False) -> list[Any]:
        """What this robot type needs from an experiment's settings that they lack.

        The SLAM check (:func:`navbook.slam.slam_problems`) and ``navbook rawdata`` ask
        the robot class (through :func:`robot_problems`): a new robot type states its own
        needs here (e.g. its odometry sensor's fields).

        Parameters
        ----------
        experiment : navbook.io.Experiment
        replay : bool
            Only what :meth:`replay_step` needs (drawing the raw data), not the error
            model SLAM needs too.

        Returns
        -------
        list of navbook.io.SetupFileError
            Built with :meth:`navbook.io.Experiment.field_error` (file, line, field);
            empty by default.
        """
        return []

    def draw(self, ax: Any = None, **kw: Any) -> Any:
        """Draw the robot (delegates to :func:`navbook.plotting.draw_robot`).

        Returns the matplotlib artists created.
        """
        from navbook.plotting import draw_robot

        return draw_robot(self, ax=ax, **kw)


class DiffDriveRobot(Robot):
    """Differential-drive robot with pose, covariance and kinematics (toolbox ``robotdd``).

    Parameters
    ----------
    name : str
        Robot name.
    x : array_like, shape (3,), optional
        Pose ``(x, y, θ)`` [m, m, rad]; default zeros.
    C : array_like, shape (3, 3), optional
        Pose covariance; default zeros.
    rl, rr : float
        Left and right wheel radius [m] (default 0.08, the original's).
    b : float
        Wheelbase [m] (default 0.4, the original's).
    formtype : int
        Drawing form type 0–5 of ``drawrobot`` (default 0).
    time : float
        Timestamp or discrete time index.
    id : int
        Entity identifier (default 0; the robot is the map's first entity).

    Examples
    --------
    The manual's constructor example ``robotdd('Piggy',[1;2;pi],eye(3),0.2,0.2,0.5,4,t)``:

    >>> r = DiffDriveRobot('Piggy', [1, 2, np.pi], np.eye(3), 0.2, 0.2, 0.5, 4, 0.0)
    >>> r.b, r.formtype
    (0.5, 4)
    """

    kind: ClassVar[str] = "robotdd"
    dim: ClassVar[int] = 3
    typename: ClassVar[str] = "differential drive robot"

    def __init__(self, name: str = "", x: ArrayLike | None = None, C: ArrayLike | None = None,
                 rl: float = 0.08, rr: float = 0.08, b: float = 0.4, formtype: int = 0,
                 time: float = 0.0, id: int = 0) -> None:
        self.name = str(name)
        self.x = self._pose(x)
        self.C = self._cov(C)
        self.rl = self._positive(rl, "rl")
        self.rr = self._positive(rr, "rr")
        self.b = self._positive(b, "b")
        if isinstance(formtype, bool) or int(formtype) != formtype or not 0 <= formtype <= 5:
            raise ValueError(f"formtype must be an integer 0..5, got {formtype!r}")
        self.formtype = int(formtype)
        self.time = float(time)
        self.id = int(id)

    @staticmethod
    def _pose(x: ArrayLike | None) -> NDArray[np.float64]:
        if x is None:
            return np.zeros(3)
        a = np.asarray(x, dtype=float)
        if a.size != 3 or a.ndim > 2:
            raise ValueError(f"robot pose x must have shape (3,), got {a.shape}")
        a = a.reshape(3).copy()
        if not np.isfinite(a).all():
            raise ValueError(f"robot pose x must be finite, got {a!r}")
        return a

    @staticmethod
    def _cov(C: ArrayLike | None) -> NDArray[np.float64]:
        if C is None:
            return np.zeros((3, 3))
        a = np.asarray(C, dtype=float)
        if a.shape != (3, 3):
            raise ValueError(f"robot covariance C must have shape (3, 3), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("robot covariance C must be finite")
        return a.copy()

    @staticmethod
    def _positive(v: float, name: str) -> float:
        f = float(v)
        if not f > 0 or not math.isfinite(f):
            raise ValueError(f"robot {name} must be a positive length in m, got {v!r}")
        return f

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_settings(cls, settings: Any, time: float = 0.0) -> DiffDriveRobot:
        """Build the robot of an experiment (toolbox ``robotdd(params)``).

        Parameters
        ----------
        settings : navbook.io.RobotSettings or any object with attributes
            ``name, cls, formtype, b, rl, rr, x, C`` (missing or ``None`` ones take the
            original's defaults: ``x = 0``, ``C = zeros(3)``, ``rl = rr = 0.08``,
            ``b = 0.4``, formtype 0).
        time : float
            Timestamp of the robot.

        Raises
        ------
        ValueError
            If ``settings.cls`` names a robot class other than ``robotdd``.
        """
        def get(field: str, default: Any) -> Any:
            v = getattr(settings, field, None)
            return default if v is None else v

        kind = get("cls", cls.kind)
        if str(kind).strip() and Registry.key(kind) != Registry.key(cls.kind):
            raise ValueError(f"robot class {kind!r} is not supported (params.robot.class must "
                             f"be {cls.kind!r})")
        return cls(name=get("name", ""), x=get("x", None), C=get("C", None),
                   rl=get("rl", 0.08), rr=get("rr", 0.08), b=get("b", 0.4),
                   formtype=get("formtype", 0), time=time)

    def copy(self, **changes: Any) -> DiffDriveRobot:
        """A copy, with attributes replaced by ``changes`` (e.g. ``x=..., C=...``)."""
        kw: dict[str, Any] = dict(name=self.name, x=self.x, C=self.C, rl=self.rl, rr=self.rr,
                                  b=self.b, formtype=self.formtype, time=self.time, id=self.id)
        unknown = set(changes) - set(kw)
        if unknown:
            raise TypeError(f"unknown robot attribute(s): {sorted(unknown)}")
        kw.update(changes)
        return type(self)(**kw)

    def params(self) -> dict[str, Any]:
        """The non-state attributes (for map JSON files)."""
        return dict(name=self.name, rl=self.rl, rr=self.rr, b=self.b,
                    formtype=self.formtype, time=self.time)

    # ------------------------------------------------------------------ odometry
    def predict_step(self, readings: Any, sensor: Any, compat: bool | Compat = False
                     ) -> tuple[DiffDriveRobot, NDArray[np.float64], Trajectory]:
        """:meth:`predict` with the odometry sensor's (sensor 1's) settings:
        ``data1 = φ_l``, ``data2 = φ_r`` and the error growth ``sensor.kl``, ``sensor.kr``
        (see :meth:`Robot.predict_step`)."""
        if isinstance(readings, np.ndarray) and readings.ndim == 2:
            readings = readings[:, :2]
        return self.predict(readings, sensor.kl, sensor.kr, compat=compat)

    def predict(self, readings: Sequence[Any] | NDArray[np.float64] | Iterable[Any],
                kl: float, kr: float, compat: bool | Compat = False
                ) -> tuple[DiffDriveRobot, NDArray[np.float64], Trajectory]:
        """Dead-reckon over one step's encoder readings (toolbox ``robotdd/predict``).

        Consecutive readings are processed pairwise (spec §4): ``s_l = Δφ_l r_l``,
        ``s_r = Δφ_r r_r``, ``Δs = (s_r + s_l)/2``, ``Δθ = (s_r − s_l)/b``; pose
        ``x += Δs cos φ``, ``y += Δs sin φ``, ``θ += Δθ`` folded once into ``[0, 2π)``,
        ``φ = θ + Δθ/2``; covariance ``C ← F_x C F_xᵀ + F_u U F_uᵀ`` with
        ``U = diag(k_l|s_l|, k_r|s_r|)`` (see :func:`odometry_jacobians`).

        Parameters
        ----------
        readings : list of navbook.io.Reading, or array_like, shape (n, 2)
            The step's encoder readings: ``data1 = φ_l``, ``data2 = φ_r``, absolute wheel
            angles [rad]. Pairs ``(φ_l, φ_r)`` are accepted too.
        kl, kr : float
            Error growth coefficients of the left and right wheel [m]
            (``sensor1.kl``, ``sensor1.kr``).
        compat : bool or Compat
            ``True`` reproduces the original's three quirks (:meth:`Compat.original`);
            the default ``False`` is the corrected model. In compatibility mode:

            - quirk 1 (``abs_displacements``): ``F_x``, ``F_u`` and their ``φ`` use
              ``|s_l|``, ``|s_r|`` — so ``F`` and the covariance are wrong when
              reversing or turning on the spot; the pose is unaffected;
            - quirk 2 (``cross_sign``): the entries ``Q_13, Q_31, Q_23, Q_32`` of the
              input noise ``Q = F_u U F_uᵀ`` are added with the wrong sign;
            - quirk 3 (``min_three_readings``): with fewer than three readings nothing is
              predicted (``F = I``, the path repeats the start pose).

        Returns
        -------
        robot : DiffDriveRobot
            A copy of this robot with the final pose and covariance (``self`` unchanged).
        F : ndarray, shape (3, 3)
            The step's process Jacobian ``F_n ⋯ F_1`` of the per-pair ``F_x``; the SLAM
            loop propagates the robot–feature cross-covariances with it.
        path : Trajectory
            Pose ``(n, 3)`` and covariance ``(n, 3, 3)`` after every reading (row 0: the
            start pose).
        """
        q = Compat.resolve(compat)
        ang = _wheel_angles(readings)
        n = ang.shape[0]
        kl = float(kl)
        kr = float(kr)
        if not (kl >= 0 and kr >= 0):
            raise ValueError(f"error growth coefficients kl, kr must be >= 0, got {kl}, {kr}")
        rl, rr, b = self.rl, self.rr, self.b
        x, y, th = (float(v) for v in self.x)
        C = self.C
        c00, c01, c02 = float(C[0, 0]), float(C[0, 1]), float(C[0, 2])
        c11, c12, c22 = float(C[1, 1]), float(C[1, 2]), float(C[2, 2])
        if n == 0:
            return self.copy(), np.eye(3), Trajectory(np.zeros((0, 3)), np.zeros((0, 3, 3)))
        if n == 1 or (q.min_three_readings and n < 3):  # nothing to predict (quirk 3)
            px = np.tile([x, y, th], (n, 1))
            upper = np.array([c00, c01, c02, c11, c12, c22])
            pC = np.tile(upper[[0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(3, 3), (n, 1, 1))
            return self.copy(x=px[-1], C=pC[-1]), np.eye(3), Trajectory(px, pC)

        # one increment per pair of consecutive readings: the pose, the Jacobians at the
        # pose before it, the covariance; F = F_n ... F_1 = I + (Σ a) e_3ᵀ (e_3ᵀ a = 0)
        s_l = (np.diff(ang[:, 0]) * rl).tolist()
        s_r = (np.diff(ang[:, 1]) * rr).tolist()
        sgn = -1.0 if q.cross_sign else 1.0  # quirk 2: (x,θ), (y,θ) terms of Q negated
        poses, covs, (f02, f12), _ = _dead_reckon(
            (x, y, th), (c00, c01, c02, c11, c12, c22), s_l, s_r, b, kl, kr,
            q.abs_displacements, sgn)
        F = np.eye(3)
        F[0, 2], F[1, 2] = f02, f12
        px = np.array(poses)
        pC = np.array(covs)[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(n, 3, 3)
        return self.copy(x=px[-1], C=pC[-1]), F, Trajectory(px, pC)

    def replay_step(self, readings: Any, sensor: Any, compat: bool | Compat = False
                    ) -> tuple[DiffDriveRobot, Trajectory]:
        """The pose path of one step (:meth:`Robot.replay_step`); a missing ``kl`` or
        ``kr`` counts as 0 (the path does not depend on them)."""
        if isinstance(readings, np.ndarray) and readings.ndim == 2:
            readings = readings[:, :2]
        robot, _F, path = self.predict(readings, getattr(sensor, "kl", None) or 0.0,
                                       getattr(sensor, "kr", None) or 0.0, compat=compat)
        return robot, path

    @classmethod
    def setup_problems(cls, experiment: Any, *, replay: bool = False) -> list[Any]:
        """The wheel encoders' needs (:meth:`Robot.setup_problems`), in this order:

        - the odometry sensor's (:attr:`odometry_sensor`, sensor 1) index string maps at
          least two data fields and the first two, ``data1 = φ_l`` and ``data2 = φ_r``
          (rad), are scalar (``params.sensor1.indexstr``);
        - unless ``replay``: ``params.sensor1.kl`` and ``params.sensor1.kr`` (odometry
          error growth, m).
        """
        out: list[Any] = []
        sid = odometry_sensor(experiment)
        enc = experiment.sensors.get(sid)
        if enc is None:
            return out
        sf = enc.index.scalar_fields
        if len(sf) < 2 or not (sf[0] and sf[1]):
            kinds = ", ".join("scalar" if f else "vector" for f in sf) or "none"
            out.append(experiment.field_error(
                f"sensor{sid}.indexstr",
                f"SLAM reads sensor {sid} as the wheel encoders: its index string must map "
                f"two scalar data fields, data1 = phi_l and data2 = phi_r (left and right "
                f"wheel angles in rad), e.g. '1,2,4,3'; {excerpt(enc.indexstr, 40)!r} maps "
                f"{len(sf)} data field{'s' if len(sf) != 1 else ''} ({kinds})",
            ))
        for key, side in (("kl", "left"), ("kr", "right")):
            if not replay and getattr(enc, key) is None:
                out.append(experiment.field_error(
                    f"sensor{sid}.{key}",
                    f"is missing: SLAM needs the odometry error growth factor of the "
                    f"{side} wheel in m (sensor {sid}, the wheel encoders), e.g. "
                    f"params.sensor{sid}.{key} = 0.00005;",
                ))
        return out

    # ------------------------------------------------------------------ display
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DiffDriveRobot):
            return NotImplemented
        return (self.params() == other.params() and self.id == other.id
                and np.array_equal(self.x, other.x) and np.array_equal(self.C, other.C))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        c = np.array2string(self.C, precision=5, prefix="C = ")
        return "\n".join([
            f"{self.typename} id = {self.id}",
            f"name = {self.name}",
            f"time = {self.time:g}",
            f"form type = {self.formtype}",
            f"x = {np.array2string(self.x, precision=5)}",
            f"C = {c}",
            f"rl = {self.rl:g}",
            f"rr = {self.rr:g}",
            f"b = {self.b:g}",
        ])
