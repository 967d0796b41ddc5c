"""Graph SLAM: the full SLAM problem as sparse nonlinear least squares.

Not in the toolbox (its manual's future work). Where EKF-SLAM keeps one Gaussian over the
current pose and the map and linearises every measurement once, graph SLAM keeps *all*
poses ``x_0 … x_K`` and features ``m_1 … m_M`` as unknowns and minimises

    ½ Σ ‖L⁻¹ e‖²    over every factor, ``C = L Lᵀ`` its covariance,

relinearising at every iteration. The factors use navbook's own models, so the problem
is exactly the one the EKF approximates:

- a **prior** on the first pose, ``e = x̄_0 ⊖ x_0`` (the setup's ``robot.x``, ``robot.C``);
- one **odometry** factor per step, ``e = Δ_k − (⊖x_{k−1} ⊕ x_k)``, with the step's
  displacement ``Δ_k`` and Chong–Kleeman covariance ``C_Δ`` in the frame of ``x_{k−1}``
  (:func:`relative_motion`: the robot's own ``predict_step`` from the zero pose);
- one **observation** factor per paired observation,
  ``e = innovation(z, h(m_j, x_k))``, ``h`` and its Jacobians ``H_r``, ``H_m`` those of
  :meth:`navbook.features.Feature.predict` (points and (α, r)-lines; the angle unwrapped
  by the type's ``innovation``).

The sign convention: ``e`` is *observed − predicted* (as the EKF's innovation), its
Jacobian ``∂e/∂x = −[H_r H_m]``. The stages are public: :func:`record_ekf` (the front
end: an EKF run whose pairings become the factors), :func:`initial_values`,
:func:`linearize`, :func:`optimize` (Gauss–Newton or Levenberg–Marquardt on
``scipy.sparse``, a sparse LU of ``JᵀJ``), :func:`marginals` (blocks of ``(JᵀJ)⁻¹`` by
sparse solves), :func:`reassociate` (nearest neighbour on the current estimate) and
:func:`run_graph_slam`, which returns a :class:`GraphSlamResult`: a
:class:`navbook.slam.SlamResult` whose map and history are the smoothed ones.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from navbook.features import ArLineFeature, Feature, PointFeature
from navbook.geometry import diffangleunwrap, setangletorange
from navbook.map import StochasticMap
from navbook.robots import Robot, odometry_readings, odometry_sensor
from navbook.slam import (
    Matching,
    Pairing,
    SlamResult,
    StepResult,
    _step_time,
    check_slam,
    initial_map,
    observe,
    resolve_experiment,
    slam_step,
)
from navbook.stats import chi2inv

if TYPE_CHECKING:
    from navbook.io import Experiment

__all__ = [
    "FactorGraph",
    "ObservationBlock",
    "EkfRecord",
    "information",
    "GraphSlamResult",
    "OptimizeInfo",
    "relative_motion",
    "predict_batch",
    "record_ekf",
    "record_labels",
    "initial_values",
    "residuals",
    "linearize",
    "optimize",
    "marginals",
    "reassociate",
    "run_graph_slam",
]


# ---------------------------------------------------------------------------- models
def relative_motion(robot: Robot, readings: Any, sensor: Any
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The step's displacement and its Chong–Kleeman covariance in the start frame.

    The robot's own :meth:`~navbook.robots.Robot.predict_step` run from the zero pose with
    zero covariance: the differential drive's odometry commutes with a rigid motion of its
    start pose, so ``x_k = x_{k−1} ⊕ Δ`` and ``C_k = F C_{k−1} Fᵀ + J2⊕ C_Δ J2⊕ᵀ`` are
    what :meth:`~navbook.robots.DiffDriveRobot.predict` computes from ``x_{k−1}``.

    Parameters
    ----------
    robot : navbook.robots.Robot
        The robot (its parameters; its pose is not used).
    readings : list of navbook.io.Reading
        The step's odometry readings.
    sensor : navbook.io.SensorSettings
        The odometry sensor (``kl``, ``kr``).

    Returns
    -------
    delta : ndarray, shape (3,)
        ``(Δx, Δy, Δθ)`` [m, m, rad] in the frame of the pose before the step, ``Δθ`` in
        ``[−π, π)``.
    C : ndarray, shape (3, 3)
        Its covariance (singular when the robot did not move or moved in one increment).
    """
    zero = robot.copy(x=np.zeros(3), C=np.zeros((3, 3)))
    pred, _F, _ = zero.predict_step(readings, sensor, compat=False)
    d = np.array(pred.x, dtype=float)
    d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
    C = np.array(pred.C, dtype=float)
    return d, 0.5 * (C + C.T)


def _predict_points(X_f: NDArray[np.float64], X_r: NDArray[np.float64]
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    c, s = np.cos(X_r[:, 2]), np.sin(X_r[:, 2])
    dx, dy = X_f[:, 0] - X_r[:, 0], X_f[:, 1] - X_r[:, 1]
    zx = dx * c + dy * s
    zy = -dx * s + dy * c
    k = X_f.shape[0]
    Hr = np.empty((k, 2, 3))
    Hr[:, 0, 0], Hr[:, 0, 1], Hr[:, 0, 2] = -c, -s, zy
    Hr[:, 1, 0], Hr[:, 1, 1], Hr[:, 1, 2] = s, -c, -zx
    Hm = np.empty((k, 2, 2))
    Hm[:, 0, 0], Hm[:, 0, 1], Hm[:, 1, 0], Hm[:, 1, 1] = c, s, -s, c
    return np.stack([zx, zy], axis=-1), Hr, Hm


def _predict_lines(X_f: NDArray[np.float64], X_r: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    a, r = X_f[:, 0], X_f[:, 1]
    xr, yr, th = X_r[:, 0], X_r[:, 1], X_r[:, 2]
    ca, sa = np.cos(a), np.sin(a)
    k = X_f.shape[0]
    Hr = np.zeros((k, 2, 3))
    Hr[:, 0, 2] = -1.0
    Hr[:, 1, 0], Hr[:, 1, 1] = -ca, -sa
    Hm = np.zeros((k, 2, 2))
    Hm[:, 0, 0] = Hm[:, 1, 1] = 1.0
    Hm[:, 1, 0] = xr * sa - yr * ca
    z = np.stack([np.asarray(setangletorange(a - th)), r - xr * ca - yr * sa], axis=-1)
    return z, Hr, Hm


#: Written-out batch versions of ``predict`` (the same formulas, one pose per feature);
#: ``tests/test_graphslam.py`` checks them against :meth:`Feature.predict`.
_BATCH: dict[type, Callable[..., Any]] = {PointFeature: _predict_points,
                                          ArLineFeature: _predict_lines}


def predict_batch(cls: type[Feature], X_f: NDArray[np.float64], X_r: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:meth:`Feature.predict` of ``k`` features, each from its own robot pose.

    Parameters
    ----------
    cls : type
        The feature class.
    X_f : ndarray, shape (k, dim)
        Features in the world frame.
    X_r : ndarray, shape (k, 3)
        Robot poses [m, m, rad].

    Returns
    -------
    z : ndarray, shape (k, dim)
    H_r : ndarray, shape (k, dim, 3)
    H_m : ndarray, shape (k, dim, dim)
    """
    X_f = np.asarray(X_f, dtype=float).reshape(-1, cls.dim)
    X_r = np.asarray(X_r, dtype=float).reshape(-1, 3)
    for base in cls.__mro__:
        fn = _BATCH.get(base)
        if fn is not None and cls.predict.__func__ is base.predict.__func__:  # type: ignore[attr-defined]
            return fn(X_f, X_r)
    k, d = X_f.shape[0], cls.dim
    Z, Hr, Hm = np.empty((k, d)), np.empty((k, d, 3)), np.empty((k, d, d))
    for i in range(k):
        Z[i], Hr[i], Hm[i] = cls.predict(X_f[i], X_r[i])
    return Z, Hr, Hm


def _odometry_predict(Xa: NDArray[np.float64], Xb: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``⊖x_a ⊕ x_b`` (without folding θ) and its Jacobians, ``(k, 3)``, ``(k, 3, 3)`` ×2."""
    c, s = np.cos(Xa[:, 2]), np.sin(Xa[:, 2])
    dx, dy = Xb[:, 0] - Xa[:, 0], Xb[:, 1] - Xa[:, 1]
    ux = c * dx + s * dy
    uy = -s * dx + c * dy
    k = Xa.shape[0]
    Ja = np.zeros((k, 3, 3))
    Ja[:, 0, 0], Ja[:, 0, 1], Ja[:, 0, 2] = -c, -s, uy
    Ja[:, 1, 0], Ja[:, 1, 1], Ja[:, 1, 2] = s, -c, -ux
    Ja[:, 2, 2] = -1.0
    Jb = np.zeros((k, 3, 3))
    Jb[:, 0, 0], Jb[:, 0, 1], Jb[:, 1, 0], Jb[:, 1, 1] = c, s, -s, c
    Jb[:, 2, 2] = 1.0
    return np.stack([ux, uy, Xb[:, 2] - Xa[:, 2]], axis=-1), Ja, Jb


def _whitener(C: NDArray[np.float64]) -> NDArray[np.float64]:
    """``L⁻¹`` with ``C = L Lᵀ``, for a stack ``(k, d, d)``."""
    L = np.linalg.cholesky(C)
    eye = np.broadcast_to(np.eye(C.shape[-1]), C.shape)
    return np.linalg.solve(L, eye)


# ---------------------------------------------------------------------------- the graph
@dataclass
class ObservationBlock:
    """The observation factors of one feature class.

    Attributes
    ----------
    cls : type
        Feature class.
    pose : ndarray of int, shape (k,)
        Pose index (0 = the prior's pose, ``k`` = after step ``k``'s odometry).
    feature : ndarray of int, shape (k,)
        Position of the feature in :attr:`FactorGraph.feature_ids`.
    z : ndarray, shape (k, dim)
        Observations in the robot frame.
    C : ndarray, shape (k, dim, dim)
        Their covariances.
    observation : ndarray of int, shape (k,)
        Position of the observation in its step's local map.
    """

    cls: type[Feature]
    pose: NDArray[np.intp]
    feature: NDArray[np.intp]
    z: NDArray[np.float64]
    C: NDArray[np.float64]
    observation: NDArray[np.intp]

    def __len__(self) -> int:
        return int(self.pose.shape[0])


@dataclass
class _StepObs:
    """What one step observed (for the history and for re-association)."""

    k: int
    time: float
    n_readings: int
    observations: list[Feature]


@dataclass
class FactorGraph:
    """Poses, features and factors of one run.

    The unknowns are stacked as ``[x_0, x_1, …, x_K, m_1, …, m_M]``: ``K + 1`` poses
    ``(3,)`` [m, m, rad], then the features in :attr:`feature_ids` order.

    Attributes
    ----------
    prior : tuple of ndarray
        Pose ``(3,)`` and covariance ``(3, 3)`` of the prior on ``x_0``.
    delta : ndarray, shape (K, 3)
        Odometry displacement of step ``k`` (row ``k − 1``), frame of ``x_{k−1}``.
    delta_C : ndarray, shape (K, 3, 3)
        Its covariance (with :attr:`floor` added on the diagonal).
    blocks : list of ObservationBlock
        The observation factors, one block per feature class.
    feature_ids : list of int
        Map ids of the features, in state order.
    feature_classes : list of type
    steps : list of _StepObs
        Step number, time, readings and local map of each step (for the history).
    floor : float
        Variance added to the prior's and the odometry's diagonal [m², rad²]: a step
        without motion has ``C_Δ = 0``, a single increment a singular ``C_Δ``.
    """

    prior: tuple[NDArray[np.float64], NDArray[np.float64]]
    delta: NDArray[np.float64]
    delta_C: NDArray[np.float64]
    blocks: list[ObservationBlock]
    feature_ids: list[int]
    feature_classes: list[type[Feature]]
    steps: list[_StepObs] = field(default_factory=list)
    floor: float = 1e-9

    @property
    def n_poses(self) -> int:
        return int(self.delta.shape[0]) + 1

    @property
    def feature_offsets(self) -> NDArray[np.intp]:
        """Start of each feature in the state vector, ``(M,)``."""
        dims = np.array([c.dim for c in self.feature_classes], dtype=np.intp)
        return 3 * self.n_poses + np.concatenate([[0], np.cumsum(dims)[:-1]]).astype(np.intp) \
            if len(dims) else np.zeros(0, dtype=np.intp)

    @property
    def size(self) -> int:
        """Length of the state vector."""
        return 3 * self.n_poses + sum(c.dim for c in self.feature_classes)

    @property
    def n_factors(self) -> int:
        return 1 + int(self.delta.shape[0]) + sum(len(b) for b in self.blocks)

    def pose_slice(self, k: int) -> slice:
        return slice(3 * k, 3 * k + 3)

    def feature_slice(self, j: int) -> slice:
        o = int(self.feature_offsets[j])
        return slice(o, o + self.feature_classes[j].dim)

    def pairings(self) -> dict[int, list[tuple[int, int]]]:
        """``{pose: [(observation, feature position), …]}`` of every observation factor."""
        out: dict[int, list[tuple[int, int]]] = {}
        for b in self.blocks:
            for p, i, j in zip(b.pose.tolist(), b.observation.tolist(), b.feature.tolist(),
                               strict=True):
                out.setdefault(p, []).append((i, j))
        return out


def _blocks_from(pairs: Sequence[tuple[int, int, Feature, int]]) -> list[ObservationBlock]:
    """Observation blocks from ``(pose, observation index, observation, feature pos)``."""
    by_cls: dict[type, list[tuple[int, int, Feature, int]]] = {}
    for item in pairs:
        by_cls.setdefault(type(item[2]), []).append(item)
    out = []
    for cls, items in by_cls.items():
        d = cls.dim
        out.append(ObservationBlock(
            cls, np.array([t[0] for t in items], dtype=np.intp),
            np.array([t[3] for t in items], dtype=np.intp),
            np.array([t[2].x for t in items], dtype=float).reshape(-1, d),
            np.array([t[2].C for t in items], dtype=float).reshape(-1, d, d),
            np.array([t[1] for t in items], dtype=np.intp)))
    return out


# ---------------------------------------------------------------------------- front end
@dataclass
class EkfRecord:
    """An EKF-SLAM run recorded for graph SLAM (:func:`record_ekf`).

    Attributes
    ----------
    graph : FactorGraph
    poses : ndarray, shape (K + 1, 3)
        The EKF's pose after every step (row 0: the initial pose).
    map : StochasticMap
        The EKF's final map.
    history : list of StepResult
        The EKF's history (summaries).
    experiment : navbook.io.Experiment
    """

    graph: FactorGraph
    poses: NDArray[np.float64]
    map: StochasticMap
    history: list[StepResult]
    experiment: Experiment


def record_ekf(experiment: Experiment | str | Any, start: int = 1, steps: int | None = None,
               *, overrides: dict[str, Any] | None = None,
               associate: Any = None, floor: float = 1e-9) -> EkfRecord:
    """Run EKF-SLAM and record its factor graph: the front end of graph SLAM.

    Every step gives one odometry factor (:func:`relative_motion` of its readings) and one
    observation factor per pairing the EKF accepted and per observation it added as a
    new feature (under the EKF's feature id). Ambiguous observations are left out, as the
    EKF leaves them out.

    Parameters
    ----------
    experiment : Experiment, str or path-like
        As for :func:`navbook.slam.run_slam`.
    start, steps, overrides
        As for :func:`navbook.slam.run_slam`.
    associate : None, "nnsf", "labels" or callable
        The EKF's data association (``"labels"``: a simulated run's known one).
    floor : float
        See :attr:`FactorGraph.floor`.

    Returns
    -------
    EkfRecord
    """
    from navbook import io
    from navbook.slam import _resolve_associate

    if associate == "labels":
        import navbook.sim  # noqa: F401  (registers "labels")
    exp = resolve_experiment(experiment, overrides)
    check_slam(exp)
    m = initial_map(exp)
    assoc = _resolve_associate(associate, exp)
    sid = odometry_sensor(exp)
    robot0 = m.robot
    assert robot0 is not None
    prior = (np.array(robot0.x, dtype=float), np.array(robot0.C, dtype=float))
    deltas, dCs, poses = [], [], [prior[0].copy()]
    pairs: list[tuple[int, int, Feature, int]] = []
    fpos: dict[int, int] = {}
    fids: list[int] = []
    fcls: list[type[Feature]] = []
    stepobs: list[_StepObs] = []
    history: list[StepResult] = []
    for step in io.iter_steps(exp, start=start, steps=steps):
        readings = odometry_readings(step, sid)
        d, C = relative_motion(m.robot, readings, exp.sensors[sid])
        res = slam_step(m, exp, step, associate=assoc)
        kpose = len(poses)
        deltas.append(d)
        dCs.append(C)
        poses.append(m.x[0:3].copy())
        obs = list(res.observations or [])
        for i, fid in zip(res.matching.new, res.new_ids, strict=True):
            fpos[fid] = len(fids)
            fids.append(fid)
            fcls.append(type(obs[i]))
        for pr in res.matching.pairings:
            pairs.append((kpose, pr.observation, obs[pr.observation], fpos[pr.feature_id]))
        for i, fid in zip(res.matching.new, res.new_ids, strict=True):
            pairs.append((kpose, i, obs[i], fpos[fid]))
        stepobs.append(_StepObs(step.k, res.time, res.n_readings, obs))
        history.append(res.summary())
    floor_I = floor * np.eye(3)
    graph = FactorGraph((prior[0], prior[1] + floor_I),
                        np.array(deltas, dtype=float).reshape(-1, 3),
                        np.array(dCs, dtype=float).reshape(-1, 3, 3) + floor_I,
                        _blocks_from(pairs), fids, fcls, stepobs, floor)
    return EkfRecord(graph, np.array(poses).reshape(-1, 3), m, history, exp)


def record_labels(experiment: Experiment | str | Any, start: int = 1,
                  steps: int | None = None, *, overrides: dict[str, Any] | None = None,
                  floor: float = 1e-9) -> EkfRecord:
    """The factor graph of a simulated run with the simulator's known association.

    No filter runs: every step's observations (the same extraction as EKF-SLAM) are
    paired by :class:`navbook.sim.KnownAssociation`'s ``world_feature`` (the labels and
    the true pose pick the world feature, which the estimate never sees); a feature's id
    is its world id. The record's poses are dead reckoning and its map ``None``, so start
    :func:`optimize` from ``initial_values(record, "odometry")``. This front end costs
    ``O(1)`` per step, which is what a 20 000-step benchmark needs.

    Parameters and returns as for :func:`record_ekf`.
    """
    from navbook import io
    from navbook.sim import KnownAssociation

    exp = resolve_experiment(experiment, overrides)
    check_slam(exp)
    known = KnownAssociation(exp)
    m = initial_map(exp)
    robot = m.robot
    assert robot is not None
    sid = odometry_sensor(exp)
    prior = (np.array(robot.x, dtype=float), np.array(robot.C, dtype=float))
    deltas, dCs = [], []
    pairs: list[tuple[int, int, Feature, int]] = []
    fpos: dict[int, int] = {}
    fids: list[int] = []
    fcls: list[type[Feature]] = []
    stepobs: list[_StepObs] = []
    history: list[StepResult] = []
    for kpose, step in enumerate(io.iter_steps(exp, start=start, steps=steps), start=1):
        readings = odometry_readings(step, sid)
        d, C = relative_motion(robot, readings, exp.sensors[sid])
        deltas.append(d)
        dCs.append(C)
        obs = observe(exp, step)
        used: set[int] = set()
        new_ids: list[int] = []
        for i, o in enumerate(obs):
            wf = known.world_feature(step.k, o)
            if wf is None or wf in used:
                continue
            used.add(wf)
            if wf not in fpos:
                fpos[wf] = len(fids)
                fids.append(wf)
                fcls.append(type(o))
                new_ids.append(wf)
            pairs.append((kpose, i, o, fpos[wf]))
        t = _step_time(step, exp)
        stepobs.append(_StepObs(step.k, t, len(readings), obs))
        history.append(StepResult(step.k, t, len(readings), (prior[0], prior[1]),
                                  (prior[0], prior[1]), None,
                                  Matching([], [], [], None, None, {}), new_ids,
                                  _n_obs=len(obs)))
    floor_I = floor * np.eye(3)
    graph = FactorGraph((prior[0], prior[1] + floor_I),
                        np.array(deltas, dtype=float).reshape(-1, 3),
                        np.array(dCs, dtype=float).reshape(-1, 3, 3) + floor_I,
                        _blocks_from(pairs), fids, fcls, stepobs, floor)
    rec = EkfRecord(graph, np.zeros((graph.n_poses, 3)), None, history, exp)  # type: ignore[arg-type]
    x = initial_values(rec, "odometry")
    rec.poses = x[:3 * graph.n_poses].reshape(-1, 3).copy()
    return rec


def initial_values(record: EkfRecord, source: Literal["ekf", "odometry"] = "ekf"
                   ) -> NDArray[np.float64]:
    """A starting point for :func:`optimize`, ``(n,)``.

    ``"ekf"``: the EKF's pose after every step and its final features. ``"odometry"``:
    dead reckoning (the prior's pose compounded with every ``Δ_k``) and each feature
    integrated from the first pose that observed it.
    """
    g = record.graph
    x = np.zeros(g.size)
    if source == "ekf" and record.map is not None:
        x[:3 * g.n_poses] = record.poses.ravel()
        for j, fid in enumerate(g.feature_ids):
            x[g.feature_slice(j)] = record.map.entity(fid).x
        return x
    if source not in ("odometry", "ekf"):
        raise ValueError(f"source must be 'ekf' or 'odometry', got {source!r}")
    P = np.zeros((g.n_poses, 3))
    P[0] = g.prior[0]
    for k in range(1, g.n_poses):
        a, d = P[k - 1], g.delta[k - 1]
        c, s = math.cos(a[2]), math.sin(a[2])
        P[k] = (a[0] + c * d[0] - s * d[1], a[1] + s * d[0] + c * d[1], a[2] + d[2])
    x[:3 * g.n_poses] = P.ravel()
    done = np.zeros(len(g.feature_ids), dtype=bool)
    for b in g.blocks:
        for t in np.argsort(b.pose, kind="stable"):
            j = int(b.feature[t])
            if not done[j]:
                xf, _, _ = b.cls.integrate(b.z[t], b.C[t], P[b.pose[t]], np.zeros((3, 3)))
                x[g.feature_slice(j)] = xf
                done[j] = True
    return x


# ---------------------------------------------------------------------------- linearise
def residuals(graph: FactorGraph, x: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """The unwhitened errors ``e`` (observed − predicted) of every factor.

    Returns
    -------
    list of ndarray
        ``[prior (3,), odometry (K, 3), one (k, dim) per observation block]``.
    """
    return [e for e, _ in _errors(graph, x, jacobians=False)]


def _errors(graph: FactorGraph, x: NDArray[np.float64], jacobians: bool = True
            ) -> list[tuple[NDArray[np.float64], Any]]:
    P = x[:3 * graph.n_poses].reshape(-1, 3)
    out: list[tuple[NDArray[np.float64], Any]] = []
    x0, _ = graph.prior
    e0 = x0 - P[0]
    e0[2] = diffangleunwrap(float(x0[2]), float(P[0, 2]))
    out.append((e0, None))
    h, Ja, Jb = _odometry_predict(P[:-1], P[1:])
    e = graph.delta - h
    e[:, 2] = diffangleunwrap(graph.delta[:, 2], h[:, 2])
    out.append((e, (Ja, Jb)))
    offs = graph.feature_offsets
    for b in graph.blocks:
        d = b.cls.dim
        cols = offs[b.feature][:, None] + np.arange(d)[None, :]
        z, Hr, Hm = predict_batch(b.cls, x[cols], P[b.pose])
        out.append((np.asarray(b.cls.innovation(b.z, z)).reshape(-1, d), (Hr, Hm, cols)))
    return out


@dataclass
class _Whiteners:
    prior: NDArray[np.float64]
    odometry: NDArray[np.float64]
    blocks: list[NDArray[np.float64]]


def _whiteners(graph: FactorGraph) -> _Whiteners:
    return _Whiteners(_whitener(graph.prior[1][None])[0], _whitener(graph.delta_C),
                      [_whitener(b.C) for b in graph.blocks])


def linearize(graph: FactorGraph, x: NDArray[np.float64],
              whiteners: _Whiteners | None = None) -> tuple[NDArray[np.float64], Any]:
    """Whitened residual ``r = L⁻¹ e`` ``(p,)`` and its sparse Jacobian ``∂r/∂x`` ``(p, n)``.

    Parameters
    ----------
    graph : FactorGraph
    x : ndarray, shape (n,)
        The point of linearisation.

    Returns
    -------
    r : ndarray, shape (p,)
    J : scipy.sparse.csr_matrix, shape (p, n)
        ``−L⁻¹ [H_r H_m]`` per observation, ``−L⁻¹ [∂h/∂x_{k−1} ∂h/∂x_k]`` per odometry
        factor, ``L⁻¹`` for the prior (assembled from COO triplets, never dense).
    """
    import scipy.sparse as sp

    W = whiteners or _whiteners(graph)
    errs = _errors(graph, x)
    rs, rows, cols, vals = [], [], [], []
    row0 = 0
    # prior: e = x0 - x  ->  de/dx = -I, r = W e, dr/dx = -W
    e0, _ = errs[0]
    rs.append(W.prior @ e0)
    rr, cc = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
    rows.append(rr.ravel())
    cols.append(cc.ravel())
    vals.append(-W.prior.ravel())
    row0 += 3
    # odometry: e = delta - h(x_{k-1}, x_k)
    e, (Ja, Jb) = errs[1]
    K = e.shape[0]
    if K:
        rs.append(np.einsum("kij,kj->ki", W.odometry, e).ravel())
        A = -np.einsum("kij,kjl->kil", W.odometry, Ja)
        B = -np.einsum("kij,kjl->kil", W.odometry, Jb)
        kk = np.arange(K)
        r_idx = row0 + 3 * kk[:, None, None] + np.arange(3)[None, :, None]
        r_idx = np.broadcast_to(r_idx, (K, 3, 3))
        ca = 3 * kk[:, None, None] + np.arange(3)[None, None, :]
        ca = np.broadcast_to(ca, (K, 3, 3))
        rows += [r_idx.ravel(), r_idx.ravel()]
        cols += [ca.ravel(), (ca + 3).ravel()]
        vals += [A.ravel(), B.ravel()]
        row0 += 3 * K
    for b, Wb, (e, (Hr, Hm, fcols)) in zip(graph.blocks, W.blocks, errs[2:], strict=True):
        k, d = e.shape
        if not k:
            continue
        rs.append(np.einsum("kij,kj->ki", Wb, e).ravel())
        Ar = -np.einsum("kij,kjl->kil", Wb, Hr)            # (k, d, 3)
        Am = -np.einsum("kij,kjl->kil", Wb, Hm)            # (k, d, d)
        r_idx = row0 + d * np.arange(k)[:, None] + np.arange(d)[None, :]      # (k, d)
        pc = 3 * b.pose[:, None] + np.arange(3)[None, :]                       # (k, 3)
        rows += [np.broadcast_to(r_idx[:, :, None], (k, d, 3)).ravel(),
                 np.broadcast_to(r_idx[:, :, None], (k, d, d)).ravel()]
        cols += [np.broadcast_to(pc[:, None, :], (k, d, 3)).ravel(),
                 np.broadcast_to(fcols[:, None, :], (k, d, d)).ravel()]
        vals += [Ar.ravel(), Am.ravel()]
        row0 += k * d
    J = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(row0, graph.size))
    return np.concatenate(rs), J


# ---------------------------------------------------------------------------- solve
@dataclass
class OptimizeInfo:
    """What :func:`optimize` did.

    Attributes
    ----------
    method : str
        ``"gn"`` or ``"lm"``.
    iterations : int
    costs : list of float
        ``½‖r‖²`` at the start and after every accepted step.
    converged : bool
    seconds : float
    """

    method: str
    iterations: int
    costs: list[float]
    converged: bool
    seconds: float

    @property
    def cost(self) -> float:
        return self.costs[-1]


def _factorize(A: Any) -> Any:
    import scipy.sparse.linalg as spl

    return spl.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A",
                    options={"SymmetricMode": True})


def optimize(graph: FactorGraph, x0: NDArray[np.float64], *,
             method: Literal["gn", "lm"] = "lm", max_iterations: int = 100,
             tol: float = 1e-10, lam: float = 1e-4) -> tuple[NDArray[np.float64], OptimizeInfo]:
    """Minimise ``½‖r(x)‖²`` by Gauss–Newton or Levenberg–Marquardt.

    Each iteration linearises (:func:`linearize`), forms ``H = JᵀJ`` and ``g = Jᵀr``
    (sparse) and solves ``(H + λ diag H) δ = −g`` by a sparse LU (SuperLU with a
    minimum-degree ordering of ``H``; ``λ = 0`` for Gauss–Newton). LM accepts a step only
    if it lowers the cost and adapts ``λ`` (÷10 on success, ×10 on failure).

    Parameters
    ----------
    graph : FactorGraph
    x0 : ndarray, shape (n,)
        Starting point (:func:`initial_values`).
    method : {"gn", "lm"}
    max_iterations : int
    tol : float
        Stop when the step's largest entry is below ``tol`` or the cost's relative
        decrease is below ``tol²``.
    lam : float
        LM's starting damping.

    Returns
    -------
    x : ndarray, shape (n,)
    info : OptimizeInfo
    """
    import scipy.sparse as sp

    if method not in ("gn", "lm"):
        raise ValueError(f"method must be 'gn' or 'lm', got {method!r}")
    t0 = _time.perf_counter()
    W = _whiteners(graph)
    x = np.array(x0, dtype=float)
    r, J = linearize(graph, x, W)
    cost = 0.5 * float(r @ r)
    costs = [cost]
    converged = False
    it = 0
    for i in range(1, max_iterations + 1):
        it = i
        H = (J.T @ J).tocsc()
        g = J.T @ r
        if method == "lm":
            D = sp.diags(np.maximum(H.diagonal(), 1e-12))
            while True:
                delta = -_factorize(H + lam * D).solve(g)
                x_new = x + delta
                r_new, J_new = linearize(graph, x_new, W)
                c_new = 0.5 * float(r_new @ r_new)
                if c_new <= cost or float(np.abs(delta).max(initial=0.0)) < tol:
                    lam = max(lam / 10, 1e-12)
                    break
                lam *= 10
                if lam > 1e12:
                    break
        else:
            delta = -_factorize(H).solve(g)
            x_new = x + delta
            r_new, J_new = linearize(graph, x_new, W)
            c_new = 0.5 * float(r_new @ r_new)
        small = float(np.abs(delta).max(initial=0.0)) < tol
        if c_new > cost and not small:       # LM found no descent: at the optimum
            converged = True
            break
        decrease = cost - c_new
        x, r, J, cost = x_new, r_new, J_new, c_new
        costs.append(cost)
        if small or abs(decrease) <= tol * tol * max(cost, 1e-300):
            converged = True
            break
    return x, OptimizeInfo(method, it, costs, converged, _time.perf_counter() - t0)


def information(graph: FactorGraph, x: NDArray[np.float64]) -> Any:
    """The information matrix ``H = JᵀJ`` at ``x`` (``scipy.sparse``, ``(n, n)``)."""
    _, J = linearize(graph, x)
    return (J.T @ J).tocsc()


def marginals(graph: FactorGraph, x: NDArray[np.float64], *,
              poses: Sequence[int] | None = None, features: Sequence[int] | None = None,
              joint: Sequence[int] | None = None, chunk: int = 512
              ) -> dict[str, Any]:
    """Marginal covariances from ``(JᵀJ)⁻¹`` at ``x``, by sparse solves.

    ``H`` is factorised once; each requested block is read from ``H⁻¹ E`` for the unit
    columns ``E`` it needs, ``chunk`` columns at a time, so the cost is the number of
    columns times the factor's size, and nothing ``(n, n)`` is formed.

    Parameters
    ----------
    graph : FactorGraph
    x : ndarray, shape (n,)
    poses : sequence of int, optional
        Pose indices whose ``(3, 3)`` marginals are wanted (default: all).
    features : sequence of int, optional
        Feature positions whose ``(dim, dim)`` marginals are wanted (default: all).
    joint : sequence of int, optional
        State indices whose joint covariance is wanted (e.g. the last pose and every
        feature, for the map).

    Returns
    -------
    dict
        ``"poses"``: ``(len(poses), 3, 3)``; ``"features"``: list of ``(dim, dim)``;
        ``"joint"``: ``(len(joint), len(joint))`` or None.
    """
    lu = _factorize(information(graph, x))
    n = graph.size
    poses = range(graph.n_poses) if poses is None else poses
    features = range(len(graph.feature_ids)) if features is None else features

    def solve_cols(idx: NDArray[np.intp]) -> NDArray[np.float64]:
        E = np.zeros((n, len(idx)))
        E[idx, np.arange(len(idx))] = 1.0
        return np.asarray(lu.solve(E))

    P = np.array([3 * int(k) + np.arange(3) for k in poses], dtype=np.intp).reshape(-1, 3)
    out_p = np.zeros((P.shape[0], 3, 3))
    per = max(chunk // 3, 1)
    for s in range(0, P.shape[0], per):
        blk = P[s:s + per]
        X = solve_cols(blk.ravel())                           # (n, 3b)
        for t, ix in enumerate(blk):
            B = X[ix, 3 * t:3 * t + 3]
            out_p[s + t] = 0.5 * (B + B.T)
    out_f = []
    for j in features:
        sl = graph.feature_slice(int(j))
        ix = np.arange(sl.start, sl.stop)
        B = solve_cols(ix)[ix]
        out_f.append(0.5 * (B + B.T))
    out_j = None
    if joint is not None:
        ix = np.asarray(joint, dtype=np.intp)
        cols = []
        for s in range(0, len(ix), chunk):
            cols.append(solve_cols(ix[s:s + chunk])[ix])
        B = np.concatenate(cols, axis=1) if cols else np.zeros((0, 0))
        out_j = 0.5 * (B + B.T)
    return {"poses": out_p, "features": out_f, "joint": out_j}


# ---------------------------------------------------------------------------- association
def reassociate(graph: FactorGraph, x: NDArray[np.float64], alpha: float
                ) -> tuple[FactorGraph, int]:
    """Nearest-neighbour data association on the current estimate.

    Every observation of every step is predicted against every feature of its class
    from the step's current pose; ``d = νᵀ C_z⁻¹ ν`` (the observation's own covariance:
    the estimate's uncertainty is not added) and the observation is paired with its
    nearest feature if ``d < chi2inv(alpha, dim)``. A feature gets at most one
    observation per step (the nearest wins); observations with no feature inside the
    gate are left out. The feature set stays that of ``graph``.

    Parameters
    ----------
    graph : FactorGraph
    x : ndarray, shape (n,)
    alpha : float
        Gate confidence level (``params.alpha``).

    Returns
    -------
    graph : FactorGraph
        A copy with new observation blocks.
    changed : int
        How many observation factors differ from ``graph``'s.
    """
    old = {(p, i): j for p, lst in graph.pairings().items() for i, j in lst}
    P = x[:3 * graph.n_poses].reshape(-1, 3)
    offs = graph.feature_offsets
    by_cls: dict[type, NDArray[np.intp]] = {}
    for c in set(graph.feature_classes):
        by_cls[c] = np.array([j for j, cj in enumerate(graph.feature_classes) if cj is c],
                             dtype=np.intp)
    pairs: list[tuple[int, int, Feature, int]] = []
    for kpose, st in enumerate(graph.steps, start=1):
        taken: dict[int, tuple[float, int, Feature]] = {}
        for i, o in enumerate(st.observations):
            cls = type(o)
            js = by_cls.get(cls)
            if js is None or not len(js):
                continue
            cols = offs[js][:, None] + np.arange(cls.dim)[None, :]
            z, _, _ = predict_batch(cls, x[cols], np.broadcast_to(P[kpose], (len(js), 3)))
            nu = np.asarray(cls.innovation(o.x[None, :], z))
            d = np.einsum("ki,ki->k", nu, np.linalg.solve(o.C, nu.T).T)
            best = int(np.argmin(d))
            if d[best] >= chi2inv(alpha, cls.dim):
                continue
            j = int(js[best])
            if j not in taken or taken[j][0] > d[best]:
                taken[j] = (float(d[best]), i, o)
        for j, (_, i, o) in taken.items():
            pairs.append((kpose, i, o, j))
    pairs.sort(key=lambda t: (t[0], t[1]))
    new = {(p, i): j for p, i, _, j in pairs}
    changed = len(set(old.items()) ^ set(new.items()))
    g = FactorGraph(graph.prior, graph.delta, graph.delta_C, _blocks_from(pairs),
                    graph.feature_ids, graph.feature_classes, graph.steps, graph.floor)
    return g, changed


# ---------------------------------------------------------------------------- the run
@dataclass
class GraphSlamResult(SlamResult):
    """The outcome of :func:`run_graph_slam`: a :class:`navbook.slam.SlamResult` whose
    ``map`` holds the smoothed final pose and features with their joint marginal
    covariance and whose ``history`` rows hold every smoothed pose with its marginal.

    Extra attributes: ``graph`` (the :class:`FactorGraph` solved), ``x`` (the optimum
    ``(n,)``), ``info`` (:class:`OptimizeInfo`), ``ekf`` (the front end's
    :class:`EkfRecord`), ``method`` (``"graph"``), ``reassociations`` (changes per round).
    """

    graph: FactorGraph | None = None
    x: NDArray[np.float64] | None = None
    info: OptimizeInfo | None = None
    ekf: EkfRecord | None = None
    method: str = "graph"
    reassociations: list[int] = field(default_factory=list)

    def summary(self) -> str:
        x = self.map.x[0:3]
        where = self.experiment.path.name if self.experiment.path else self.experiment.name
        g, info = self.graph, self.info
        assert g is not None and info is not None
        return (f"graph SLAM ({info.method.upper()}, {info.iterations} iterations, "
                f"cost {info.cost:.6g}) over {self.n_steps} steps of {where}: "
                f"{g.n_poses} poses, {len(self.map)} features, {g.n_factors} factors; "
                f"final robot pose x = {x[0]:.4f} m, y = {x[1]:.4f} m, "
                f"theta = {x[2]:.4f} rad; {self.seconds:.2f} s.")


def run_graph_slam(experiment: Experiment | str | Any, start: int = 1,
                   steps: int | None = None, *, overrides: dict[str, Any] | None = None,
                   associate: Any = None, reassociate_rounds: int = 0,
                   method: Literal["gn", "lm"] = "lm", init: Literal["ekf", "odometry"] = "ekf",
                   covariances: Literal["all", "map", "none"] = "all",
                   max_iterations: int = 100, tol: float = 1e-10,
                   floor: float = 1e-9,
                   front_end: Literal["ekf", "labels"] = "ekf") -> GraphSlamResult:
    """Graph SLAM over a whole experiment.

    The front end is an EKF-SLAM run (:func:`record_ekf`) whose pairings become the
    observation factors (NNSF, ``"labels"`` for a simulated run, or your own
    association); its estimates are the initial guess. The back end is :func:`optimize`;
    then, with ``reassociate_rounds > 0``, :func:`reassociate` pairs the observations anew
    on the optimum and the graph is solved again, until no pairing changes.

    Parameters
    ----------
    experiment : Experiment, str or path-like
    start, steps, overrides
        As for :func:`navbook.slam.run_slam`.
    associate : None, "nnsf", "labels" or callable
        The front end's association.
    reassociate_rounds : int
        At most this many rounds of nearest-neighbour re-association.
    method : {"gn", "lm"}
    init : {"ekf", "odometry"}
        The starting point (:func:`initial_values`).
    covariances : {"all", "map", "none"}
        ``"all"``: every pose's marginal (the history) and the map's joint covariance;
        ``"map"``: only the map's (history covariances are zero); ``"none"``: neither.
    max_iterations, tol
        See :func:`optimize`.
    floor : float
        See :attr:`FactorGraph.floor`.
    front_end : {"ekf", "labels"}
        ``"labels"``: no filter, a simulated run's known association
        (:func:`record_labels`); the start is dead reckoning and ``associate`` is unused.

    Returns
    -------
    GraphSlamResult
    """
    t0 = _time.perf_counter()
    if front_end == "labels":
        rec = record_labels(experiment, start, steps, overrides=overrides, floor=floor)
    elif front_end == "ekf":
        rec = record_ekf(experiment, start, steps, overrides=overrides, associate=associate,
                         floor=floor)
    else:
        raise ValueError(f"front_end must be 'ekf' or 'labels', got {front_end!r}")
    g = rec.graph
    x = initial_values(rec, init)
    x, info = optimize(g, x, method=method, max_iterations=max_iterations, tol=tol)
    changes: list[int] = []
    alpha = rec.experiment.params.alpha or 0.99
    for _ in range(reassociate_rounds):
        g2, changed = reassociate(g, x, alpha)
        changes.append(changed)
        if not changed:
            break
        g = g2
        x, info = optimize(g, x, method=method, max_iterations=max_iterations, tol=tol)
    m = _smoothed_map(rec, g, x, covariances)
    history = _smoothed_history(rec, g, x, covariances)
    from navbook.robots import Compat

    return GraphSlamResult(m, history, rec.experiment, Compat.corrected(),
                           _time.perf_counter() - t0, graph=g, x=x, info=info, ekf=rec,
                           reassociations=changes)


def _fold_state(g: FactorGraph, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pose angles into ``[0, 2π)``, line angles too (the EKF's ranges)."""
    y = x.copy()
    y[2:3 * g.n_poses:3] = setangletorange(y[2:3 * g.n_poses:3])
    for j, c in enumerate(g.feature_classes):
        if issubclass(c, ArLineFeature):
            s = g.feature_slice(j)
            y[s.start] = setangletorange(float(y[s.start]))
    return y


def _smoothed_map(rec: EkfRecord, g: FactorGraph, x: NDArray[np.float64],
                  covariances: str) -> StochasticMap:
    y = _fold_state(g, x)
    if rec.map is None:
        m = initial_map(rec.experiment)
        for j, fid in enumerate(g.feature_ids):
            c = g.feature_classes[j]
            m.add(c.from_state(None, np.zeros(c.dim), np.zeros((c.dim, c.dim)), {}), id=fid)
    else:
        m = rec.map.copy()
    K = g.n_poses - 1
    idx = [3 * K, 3 * K + 1, 3 * K + 2]
    order = [g.feature_ids.index(e.id) for e in m]
    for j in order:
        s = g.feature_slice(j)
        idx.extend(range(s.start, s.stop))
    xs = y[np.array(idx, dtype=np.intp)]
    if covariances == "none":
        C = np.zeros((len(idx), len(idx)))
    else:
        C = marginals(g, x, poses=[], features=[], joint=idx)["joint"]
    m.set_state(xs, C)
    return m


def _smoothed_history(rec: EkfRecord, g: FactorGraph, x: NDArray[np.float64],
                      covariances: str) -> list[StepResult]:
    y = _fold_state(g, x)
    P = y[:3 * g.n_poses].reshape(-1, 3)
    if covariances == "all":
        Cs = marginals(g, x, features=[])["poses"]
    else:
        Cs = np.zeros((g.n_poses, 3, 3))
    pairs = g.pairings()
    out = []
    for kpose, (st, ekf) in enumerate(zip(g.steps, rec.history, strict=True), start=1):
        lst = pairs.get(kpose, [])
        new = set(ekf.new_ids)
        pr = [Pairing(i, j, g.feature_ids[j], float("nan")) for i, j in lst
              if g.feature_ids[j] not in new]
        n_new = [i for i, j in lst if g.feature_ids[j] in new]
        matching = Matching(pr, n_new, [], None, None, {})
        upd = (P[kpose].copy(), Cs[kpose].copy())
        out.append(StepResult(st.k, st.time, st.n_readings, upd, upd, None, matching,
                              list(ekf.new_ids), None, _n_obs=len(st.observations)))
    return out
