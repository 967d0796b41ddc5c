"""EKF localization against a fixed, known map.

The toolbox's manual calls localization "not yet implemented"; this is the filter every
course teaches before SLAM. The state is the robot pose ``(3,)`` alone. Each step:

1. predict the robot with the step's encoder readings (the robot type's
   ``predict_step``, the same odometry model as SLAM, ``compat`` included);
2. extract the local map (:func:`navbook.slam.observe`, the same extractors);
3. predict every map feature into the robot frame: ``z = h(x_R, x_f)`` with
   ``C = H_r C_R H_rᵀ + H_m C_f H_mᵀ`` — the map's feature covariance enters, and the
   map is treated as independent of the robot (its robot–feature cross-covariances are
   dropped);
4. match with the same NNSF as SLAM (:func:`navbook.slam.match_nnsf`); unmatched
   observations are *counted*, not added;
5. one stacked update of the pose: ``S = H_r C_R H_rᵀ + H_m C_ff H_mᵀ + R`` (with the
   map's covariance between the matched features), ``K = C_R H_rᵀ S⁻¹``,
   ``x_R ← x_R + K ν``, ``C_R ← C_R − K H_r C_R``. The map never changes.

The cost of a step is ``O(m)`` in the number of map features for the prediction and
``O(observations × m)`` for the matching, nothing quadratic in ``m``.
"""

from __future__ import annotations

import csv
import os
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from navbook.features import Feature
from navbook.io.errors import NavbookInputError
from navbook.map import MapFileError, StochasticMap
from navbook.registry import Registry
from navbook.robots import (
    Compat,
    Robot,
    get_robot_class,
    odometry_readings,
    odometry_sensor,
)
from navbook.slam import (
    HISTORY_HEADER,
    Innovation,
    Matching,
    MeasurementPrediction,
    check_slam,
    innovation,
    match_nnsf,
    observe,
    predict_measurements,
    resolve_experiment,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from navbook.io import Experiment, Step

__all__ = [
    "LocalizationStep",
    "LocalizationResult",
    "localization_map",
    "load_map",
    "predict_against_map",
    "update_pose",
    "localization_step",
    "run_localization",
    "LOCALIZERS",
    "register_localizer",
]


def load_map(path: str | os.PathLike[str]) -> StochasticMap:
    """Read a map JSON file (``navbook slam --save-map``) for localization.

    Raises
    ------
    navbook.map.MapFileError
        Malformed JSON or fields (see :meth:`StochasticMap.load`), or a map without any
        feature (field ``entities``).
    """
    m = StochasticMap.load(path)
    if len(m) == 0:
        raise MapFileError("holds no feature: localization needs at least one map "
                           "feature", file=os.fspath(path), field="entities")
    return m


def localization_map(fixed: StochasticMap, robot: Robot) -> StochasticMap:
    """The working map of a localization run: ``fixed``'s features (state and
    covariance copied, never changed) with ``robot`` in the robot slot and zero
    robot–feature cross-covariance.

    Raises
    ------
    navbook.map.MapFileError
        ``fixed`` holds no feature.
    """
    if len(fixed) == 0:
        raise MapFileError("holds no feature: localization needs at least one map feature",
                           field="entities")
    m = fixed.copy()
    if not m.has_robot:
        raise MapFileError("has no robot entity (a --save-map file starts with it)",
                           field="entities[0]")
    C = m.C
    C[0:3, 3:] = 0.0
    C[3:, 0:3] = 0.0
    m.set_robot(robot)
    return m


def predict_against_map(lmap: StochasticMap, robot: Robot) -> MeasurementPrediction:
    """Put ``robot`` into the working map and predict every map feature (step 3)."""
    lmap.set_robot(robot)
    return predict_measurements(lmap)


def update_pose(lmap: StochasticMap, innov: Innovation, observations: Sequence[Feature],
                prediction: MeasurementPrediction) -> None:
    """The stacked EKF update of the pose only (step 5); changes ``lmap``'s robot."""
    if innov.dof == 0:
        return
    from navbook.slam import _stack

    nu, R, Hc, cols, _ = _stack(lmap, prediction, observations, innov.pairings)
    C_r = lmap.C[0:3, 0:3].copy()
    Hr = Hc[:, 0:3]
    PHt = C_r @ Hr.T                                        # (3, p)
    K = scipy.linalg.solve(innov.S, PHt.T, assume_a="sym").T
    x = lmap.x[0:3] + K @ nu
    C = C_r - K @ (Hr @ C_r)
    C = 0.5 * (C + C.T)
    lmap.set_robot(lmap.robot.copy(x=x, C=C))


@dataclass
class LocalizationStep:
    """What one localization step did (its :meth:`row` is a ``navbook slam`` history row,
    ``n_new`` always 0: nothing is added).

    Attributes
    ----------
    k, time, n_readings, predicted, updated, observations, matching
        As in :class:`navbook.slam.StepResult`.
    innovation : Innovation
    """

    k: int
    time: float
    n_readings: int
    predicted: tuple[NDArray[np.float64], NDArray[np.float64]]
    updated: tuple[NDArray[np.float64], NDArray[np.float64]]
    observations: list[Feature] | None
    matching: Matching
    innovation: Innovation
    _n_obs: int | None = field(default=None, repr=False)

    @property
    def n_obs(self) -> int:
        if self.observations is not None:
            return len(self.observations)
        return int(self._n_obs or 0)

    def summary(self) -> LocalizationStep:
        """A copy without the local map and the ``(n_obs, n_features)`` distance and
        candidate matrices (the counts, pairings, poses and innovation are kept): what
        :func:`run_localization` keeps per step by default, as SLAM does."""
        if self.observations is None:
            return self
        out = object.__new__(type(self))
        out.__dict__.update(self.__dict__, observations=None,
                            matching=self.matching.summary(), _n_obs=len(self.observations))
        return out

    @property
    def n_matched(self) -> int:
        return len(self.matching.pairings)

    @property
    def n_unmatched(self) -> int:
        """Observations not paired (no candidate, or ambiguous): counted, not added."""
        return self.n_obs - self.n_matched

    @property
    def n_new(self) -> int:
        return 0

    @property
    def pairings(self) -> list:
        return self.matching.pairings

    def row(self) -> tuple[float, ...]:
        """The step as one row of :data:`navbook.slam.HISTORY_HEADER`."""
        x, C = self.updated
        return (self.k, self.n_obs, self.n_matched, 0, *x,
                C[0, 0], C[0, 1], C[0, 2], C[1, 1], C[1, 2], C[2, 2])


def localization_step(lmap: StochasticMap, experiment: Experiment, step: Step, *,
                      compat: bool | Compat = False) -> LocalizationStep:
    """One EKF localization step on the working map ``lmap`` (see the module docstring).

    Parameters
    ----------
    lmap : StochasticMap
        From :func:`localization_map`; its robot is replaced, its features never change.
    experiment : navbook.io.Experiment
    step : navbook.io.Step
    compat : bool or Compat
        The odometry quirks of the original (as for SLAM).
    """
    from navbook.slam import _step_time

    sid = odometry_sensor(experiment)
    readings = odometry_readings(step, sid)
    pred, _, _ = lmap.robot.predict_step(readings, experiment.sensors[sid], compat=compat)
    t = _step_time(step, experiment)
    pred.time = lmap.time = t
    prediction = predict_against_map(lmap, pred)
    predicted = (pred.x.copy(), pred.C.copy())
    local = observe(experiment, step)
    matching = match_nnsf(prediction, local, experiment.params.alpha)
    innov = innovation(lmap, prediction, local, matching)
    update_pose(lmap, innov, local, prediction)
    r = lmap.robot
    return LocalizationStep(step.k, t, len(readings), predicted, (r.x.copy(), r.C.copy()),
                            local, matching, innov)


@dataclass
class LocalizationResult:
    """The outcome of :func:`run_localization` (like :class:`navbook.slam.SlamResult`).

    Attributes
    ----------
    map : StochasticMap
        The fixed map (unchanged), with the final robot.
    history : list of LocalizationStep
    experiment : navbook.io.Experiment
    compat : Compat
    seconds : float
    """

    map: StochasticMap
    history: list[LocalizationStep]
    experiment: Experiment
    compat: Compat
    seconds: float
    filter: str = "ekf"

    @property
    def n_steps(self) -> int:
        return len(self.history)

    @property
    def n_pairings(self) -> int:
        return sum(s.n_matched for s in self.history)

    @property
    def n_unmatched(self) -> int:
        return sum(s.n_unmatched for s in self.history)

    def poses(self) -> NDArray[np.float64]:
        """Updated poses, ``(steps, 3)``."""
        return np.array([s.updated[0] for s in self.history], dtype=float).reshape(-1, 3)

    def covariances(self) -> NDArray[np.float64]:
        """Updated pose covariances, ``(steps, 3, 3)``."""
        return np.array([s.updated[1] for s in self.history], dtype=float).reshape(-1, 3, 3)

    def history_array(self) -> NDArray[np.float64]:
        """``(steps, 13)``, columns :data:`navbook.slam.HISTORY_HEADER`."""
        return np.array([s.row() for s in self.history], dtype=float).reshape(-1, 13)

    def write_history_csv(self, path: str | os.PathLike[str]) -> None:
        """The history in the CSV format of ``navbook slam --history``."""
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(HISTORY_HEADER)
            for r in (s.row() for s in self.history):
                w.writerow([int(v) for v in r[:4]] + [repr(float(v)) for v in r[4:]])

    def summary(self) -> str:
        x = self.map.x[0:3]
        mode = "compatibility" if self.compat.any else "default"
        if self.filter != "ekf":
            mode += f" {self.filter}"
        where = self.experiment.path.name if self.experiment.path else self.experiment.name
        return (f"{self.n_steps} steps of {where} localized in {mode} mode against "
                f"{len(self.map)} map features: {self.n_pairings} accepted pairings, "
                f"{self.n_unmatched} observations unmatched; final robot pose "
                f"x = {x[0]:.4f} m, y = {x[1]:.4f} m, theta = {x[2]:.4f} rad; "
                f"{self.seconds:.2f} s.")


#: Localization filters by name for ``run_localization(..., filter=NAME)`` and ``navbook
#: localize --filter NAME``: ``factory(experiment, lmap, *, compat, rng, **options) ->
#: step function``. ``"ekf"`` is this module's; :mod:`navbook.ukf` registers ``"ukf"``
#: and :mod:`navbook.mcl` ``"pf"`` when imported (``navbook.run_localization`` and the CLI
#: import both).
LOCALIZERS: Registry[Callable[..., Any]] = Registry("localization filter")


def register_localizer(name: str, factory: Callable[..., Any], *,
                       replace: bool = False) -> None:
    """Make ``run_localization(..., filter=name)`` use ``factory`` (see :data:`LOCALIZERS`).

    ``factory(experiment, lmap, *, compat, rng, **options)`` checks its options and
    returns ``step(lmap, experiment, step) -> LocalizationStep``; the step replaces
    ``lmap``'s robot by the filter's mean and covariance and never changes its features.
    """
    LOCALIZERS.register(name, factory, replace=replace)


def _ekf_factory(experiment: Experiment, lmap: StochasticMap, *, compat: Compat,
                 rng: np.random.Generator | None = None) -> Callable[..., LocalizationStep]:
    def step(lm: StochasticMap, exp: Experiment, s: Step) -> LocalizationStep:
        return localization_step(lm, exp, s, compat=compat)

    return step


register_localizer("ekf", _ekf_factory)


def run_localization(experiment: Experiment | str | os.PathLike[str],
                     map: StochasticMap | str | os.PathLike[str],
                     start: int = 1, steps: int | None = None,
                     compat: bool | Compat = False, overrides: dict[str, Any] | None = None,
                     on_step: Callable[[LocalizationStep, StochasticMap], Any] | None = None,
                     *, filter: str = "ekf", rng: np.random.Generator | None = None,
                     options: dict[str, Any] | None = None,
                     keep: str = "summary") -> LocalizationResult:
    """Localization of an experiment against a fixed map (EKF by default).

    Parameters
    ----------
    experiment : Experiment, str or path-like
        As for :func:`navbook.slam.run_slam` (an experiment, a setup file or a name).
    map : StochasticMap, str or path-like
        The known map, or the path of a JSON file written by ``navbook slam --save-map``.
    start, steps, compat, overrides, on_step
        As for :func:`navbook.slam.run_slam`. The robot starts at the setup's
        ``params.robot.x``, ``params.robot.C``.
    filter : str
        A name in :data:`LOCALIZERS`: ``"ekf"`` (this module), ``"ukf"``
        (:mod:`navbook.ukf`), ``"pf"`` (:mod:`navbook.mcl`, Monte Carlo localization).
    rng : numpy.random.Generator, optional
        The only randomness (the particle filter's); default ``default_rng(0)``.
    options : dict, optional
        The filter's own settings (e.g. ``{"particles": 1000}`` for ``"pf"``); an
        unknown key is a :class:`navbook.io.NavbookInputError`.
    keep : {"summary", "full"}
        As for :func:`navbook.slam.run_slam`: ``"summary"`` keeps per step the counts,
        pairings, poses and innovation (:meth:`LocalizationStep.summary`), ``"full"``
        also the local map and the distance matrices; ``on_step`` always sees the full
        step.

    Returns
    -------
    LocalizationResult

    Raises
    ------
    navbook.map.MapFileError
        A map file that is malformed or holds no feature.
    navbook.io.SetupFileError
        Settings that lack something the extraction or the odometry needs.
    """
    from navbook import io

    t0 = _time.perf_counter()
    exp = resolve_experiment(experiment, overrides)
    check_slam(exp)
    fixed = load_map(map) if isinstance(map, (str, os.PathLike, Path)) else map
    if not isinstance(fixed, StochasticMap):
        raise NavbookInputError(f"map must be a StochasticMap or a JSON file, got "
                                f"{type(fixed).__name__}")
    if isinstance(map, StochasticMap):          # built in code: a file's checks
        from navbook.map import _check_loaded

        _check_loaded(fixed.x, fixed.C,
                      lambda f, msg: MapFileError(msg, field=f, kind="map"))
    if keep not in ("summary", "full"):
        raise ValueError(f"keep must be 'summary' or 'full', got {keep!r}")
    q = Compat.resolve(compat)
    robot = get_robot_class(exp.robot.cls).from_settings(exp.robot)
    lmap = localization_map(fixed, robot)
    try:
        factory = LOCALIZERS.get(filter)
    except KeyError as e:
        raise NavbookInputError(f"filter: {e.args[0]} ('ukf' and 'pf' are registered by "
                                "navbook.ukf and navbook.mcl, which "
                                "navbook.run_localization imports)") from None
    import inspect

    opts = dict(options or {})
    known = [n for n, p in inspect.signature(factory).parameters.items()
             if p.kind is p.KEYWORD_ONLY and n not in ("compat", "rng")]
    for k in opts:
        if k not in known:
            raise NavbookInputError(f"filter {Registry.key(filter)!r} has no option "
                                    f"{str(k)[:40]!r}; its options: {', '.join(known) or 'none'}")
    run_step = factory(exp, lmap, compat=q, rng=rng, **opts)
    history: list[LocalizationStep] = []
    for step in io.iter_steps(exp, start=start, steps=steps):
        res = run_step(lmap, exp, step)
        history.append(res if keep == "full" else res.summary())
        if on_step is not None:
            on_step(res, lmap)
    return LocalizationResult(lmap, history, exp, q, _time.perf_counter() - t0,
                              Registry.key(filter))
