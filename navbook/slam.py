"""EKF-SLAM with nearest-neighbour (NNSF) data association.

Toolbox counterparts: the ``slam`` folder (manual 1.3 and 2.5): ``robotdisplacement``,
``predictmeasurements``, ``matchnnsf``, ``estimatemap``, ``integratenewobs`` and ``slam``.
One step is exactly ``spec/ALGORITHMS.md`` section 8:

1. :func:`robot_displacement` — dead-reckon the robot with the step's encoder readings
   and propagate the robot–feature cross-covariances with the process Jacobian ``F``;
2. :func:`observe` — run the extraction function of every sensor that has one;
3. :func:`predict_measurements` — every map feature seen from the predicted robot;
4. :func:`match_nnsf` — gate with ``chi2inv(alpha, dim)`` and keep only unambiguous pairs;
5. :func:`estimate` — one stacked EKF update over all accepted pairings;
6. :func:`integrate_new` — add the unmatched observations with the *updated* robot.

Every function changes the map it is given **in place** and returns what it computed,
so a chapter can run a step one piece at a time; :func:`run_slam` loops over a whole
experiment. The functions are generic in the feature type: they only use a feature
class's ``dim``, ``predict``/``predict_many``, ``integrate`` and ``innovation``
(:mod:`navbook.features`), so a new feature type needs no change here.

Cost per step with ``n`` state elements and ``p`` stacked measurement rows: the
prediction is ``O(n)``, the measurement prediction ``O(m)`` vectorised per feature class,
the update ``O(n² p)`` — the covariance is one dense array, and nothing is ``O(n³)``.
"""

from __future__ import annotations

import csv
import functools
import os
import re
import time as _time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from navbook.features import Feature, merge_segments
from navbook.io.errors import NavbookInputError
from navbook.map import StochasticMap
from navbook.registry import Registry
from navbook.robots import (
    Compat,
    Robot,
    get_robot_class,
    odometry_readings,
    odometry_sensor,
    robot_problems,
)
from navbook.stats import chi2inv

if TYPE_CHECKING:
    from navbook.io import Experiment, Step

__all__ = [
    "MeasurementPrediction",
    "Pairing",
    "Matching",
    "StepResult",
    "SlamResult",
    "CovarianceError",
    "SlamNumericalError",
    "robot_displacement",
    "observe",
    "predict_measurements",
    "match_nnsf",
    "estimate",
    "integrate_new",
    "merge_segments",
    "slam_step",
    "run_slam",
    "resolve_experiment",
    "initial_map",
    "compare_modes",
    "ModeComparison",
    "HISTORY_HEADER",
    "FeaturePrediction",
    "check_map_covariance",
    "slam_problems",
    "check_slam",
    "register_association",
    "ASSOCIATIONS",
    "Innovation",
    "innovation",
    "StepHooks",
    "register_manager",
    "MANAGERS",
]

#: Column names of :meth:`SlamResult.write_history_csv` (the quantities of the original's
#: ``<exp>_steps.txt``).
HISTORY_HEADER = ("step", "n_obs", "n_matched", "n_new", "x", "y", "theta",
                  "Cxx", "Cxy", "Cxtheta", "Cyy", "Cytheta", "Cthetatheta")


class SlamNumericalError(NavbookInputError, ArithmeticError):
    """A SLAM run failed numerically: a ``LinAlgError``, a NaN or inf in the state or the
    covariance, a covariance that is no longer symmetric positive semi-definite.

    Raised by :func:`slam_step` (and so :func:`run_slam`) with a one-line message that
    names the setup file, the step, the phase of the step and the settings that most
    likely caused it, e.g. ``setup file x.m: step 33 (update): the innovation covariance
    ... is not positive definite; likely settings: robot.C, ...``. It is a
    :class:`navbook.io.NavbookInputError` (the cause is a setting), so the command line
    reports it in one line and exits with status 2.

    Attributes
    ----------
    step : int or None
        The 1-based step number.
    phase : str or None
        ``"prediction"``, ``"observation"``, ``"measurement prediction"``, ``"matching"``,
        ``"update"``, ``"integration"`` or ``"covariance check"``.
    settings : tuple of str
        The likely settings, in the names of :meth:`navbook.io.Experiment.with_overrides`.
    """

    def __init__(self, message: str, *, file: Any = None, line: int | None = None,
                 field: str | None = None, kind: str | None = None,
                 step: int | None = None, phase: str | None = None,
                 settings: Sequence[str] = ()) -> None:
        self.step, self.phase, self.settings = step, phase, tuple(settings)
        super().__init__(message, file=file, line=line, field=field, kind=kind)


class CovarianceError(SlamNumericalError):
    """The map covariance stopped being symmetric positive semi-definite, or an update's
    innovation covariance is not positive definite."""


# ---------------------------------------------------------------------------- step 1
def robot_displacement(m: StochasticMap, robot: Robot,
                       F: NDArray[np.float64]) -> None:
    """Put the predicted robot into the map and propagate its cross-covariances.

    Toolbox name: ``robotdisplacement``. ``x_R, C_RR`` are replaced by the prediction;
    every robot–feature cross-covariance becomes ``F C_Rf`` (the first three rows and
    columns of the map covariance), which is ``O(n)``.

    Parameters
    ----------
    m : StochasticMap
        Changed in place.
    robot : navbook.robots.Robot
        The predicted robot (pose ``(3,)`` and covariance ``(3, 3)``).
    F : ndarray, shape (3, 3)
        Process Jacobian of the prediction.
    """
    C = m.C
    if C.shape[0] > 3:
        cross = np.asarray(F, dtype=float) @ C[0:3, 3:]
        C[0:3, 3:] = cross
        C[3:, 0:3] = cross.T
    m.set_robot(robot)


# ---------------------------------------------------------------------------- step 2
def observe(experiment: Experiment, step: Step) -> list[Feature]:
    """The step's local map: the observations of every sensor with an extraction function.

    Parameters
    ----------
    experiment : navbook.io.Experiment
    step : navbook.io.Step

    Returns
    -------
    list of Feature
        In the robot frame (sensor offset applied), sensors in increasing id order, each
        sensor's features in extraction order.
    """
    from navbook.extraction import get_extractor

    local: list[Feature] = []
    for sid in sorted(experiment.sensors):
        sensor = experiment.sensors[sid]
        if not sensor.extractionfnc:
            continue
        readings = step.sensors.get(sid, [])
        if not readings:
            continue
        local.extend(get_extractor(sensor.extractionfnc)(readings, sensor, experiment.params))
    return local


# ---------------------------------------------------------------------------- step 3
@dataclass
class MeasurementPrediction:
    """Every map feature predicted into the robot frame (toolbox ``predictmeasurements``).

    Features are grouped by class for vectorised work; ``index`` maps a map feature (its
    position ``j`` in map order) to ``(group, row)``.

    Attributes
    ----------
    ids : list of int
        Map feature ids, in map order.
    classes : list of type
        Their classes.
    groups : dict
        ``{cls: _Group}`` with, for the ``m`` features of that class: ``features`` (their
        positions in map order), ``idx`` ``(m, dim)`` state positions, ``z`` ``(m, dim)``,
        ``C`` ``(m, dim, dim)`` predicted covariances ``[H_r H_m] C_joint [H_r H_m]ᵀ``,
        ``H_r`` ``(m, dim, 3)`` and ``H_m`` ``(m, dim, dim)``.
    """

    ids: list[int]
    classes: list[type]
    groups: dict[type, _Group]
    index: list[tuple[type, int]]

    def __len__(self) -> int:
        return len(self.ids)

    def feature(self, j: int) -> FeaturePrediction:
        """The prediction of map feature ``j`` (position in map order): a
        :class:`FeaturePrediction` ``(z, C, H_r, H_m, idx)``."""
        cls, row = self.index[j]
        g = self.groups[cls]
        return FeaturePrediction(g.z[row], g.C[row], g.H_r[row], g.H_m[row], g.idx[row])


class FeaturePrediction(NamedTuple):
    """One map feature predicted into the robot frame (:meth:`MeasurementPrediction.feature`).

    Attributes
    ----------
    z : ndarray, shape (dim,)
        Predicted measurement.
    C : ndarray, shape (dim, dim)
        Its covariance ``[H_r H_m] C_joint [H_r H_m]ᵀ``.
    H_r : ndarray, shape (dim, 3)
        Jacobian with respect to the robot pose.
    H_m : ndarray, shape (dim, dim)
        Jacobian with respect to the feature.
    idx : ndarray of int, shape (dim,)
        The feature's positions in the map state.
    """

    z: NDArray[np.float64]
    C: NDArray[np.float64]
    H_r: NDArray[np.float64]
    H_m: NDArray[np.float64]
    idx: NDArray[np.intp]


@dataclass
class _Group:
    features: NDArray[np.intp]
    idx: NDArray[np.intp]
    z: NDArray[np.float64]
    C: NDArray[np.float64]
    H_r: NDArray[np.float64]
    H_m: NDArray[np.float64]


def predict_measurements(m: StochasticMap) -> MeasurementPrediction:
    """Predict every map feature into the frame of the map's robot.

    Toolbox name: ``predictmeasurements``. For feature ``f`` with Jacobians ``H_r``,
    ``H_m``: ``z = h(x_R, x_f)`` and
    ``C = H_r C_RR H_rᵀ + H_r C_Rf H_mᵀ + H_m C_fR H_rᵀ + H_m C_ff H_mᵀ``.

    Parameters
    ----------
    m : StochasticMap

    Returns
    -------
    MeasurementPrediction
    """
    x, C = m.x, m.C
    x_r = x[0:3]
    C_rr = C[0:3, 0:3]
    order = [e.id for e in m]
    pos = {fid: j for j, fid in enumerate(order)}
    classes: list[type] = [type] * len(order)
    index: list[tuple[type, int]] = [(type, 0)] * len(order)
    groups: dict[type, _Group] = {}
    for cls, (ids, idx) in m.groups().items():
        Z, Hr, Hm = cls.predict_many(x[idx], x_r)
        C_rf = C[0:3][:, idx]                                  # (3, k, d)
        C_ff = C[idx[:, :, None], idx[:, None, :]]              # (k, d, d)
        HrC = np.einsum("kia,ab->kib", Hr, C_rr)
        S = np.einsum("kib,kjb->kij", HrC, Hr)
        cross = np.einsum("kia,akb,kjb->kij", Hr, C_rf, Hm)
        S += cross + np.swapaxes(cross, 1, 2)
        S += np.einsum("kia,kab,kjb->kij", Hm, C_ff, Hm)
        feats = np.array([pos[i] for i in ids], dtype=np.intp)
        groups[cls] = _Group(feats, idx, Z, S, Hr, Hm)
        for row, j in enumerate(feats):
            classes[j] = cls
            index[j] = (cls, row)
    return MeasurementPrediction(order, classes, groups, index)


# ---------------------------------------------------------------------------- step 4
@dataclass(frozen=True)
class Pairing:
    """One accepted association of an observation with a map feature.

    Attributes
    ----------
    observation : int
        Position of the observation in the local map (0-based).
    feature : int
        Position of the feature in map order (0-based).
    feature_id : int
        The map feature's id.
    distance : float
        Squared Mahalanobis distance ``νᵀ S⁻¹ ν`` of the pairing.
    """

    observation: int
    feature: int
    feature_id: int
    distance: float


@dataclass
class Matching:
    """Result of :func:`match_nnsf`.

    Attributes
    ----------
    pairings : list of Pairing
        Accepted pairings, in observation order.
    new : list of int
        Observations with no candidate: new features.
    ambiguous : list of int
        Observations with candidates but no unambiguous pairing: dropped.
    distances : ndarray, shape (n_obs, n_features), or None
        ``d_ij``; ``inf`` where observation and feature are of different types.
        ``None`` in a summary (:meth:`summary`).
    candidates : ndarray of bool, shape (n_obs, n_features), or None
        ``d_ij`` below the gate ``chi2inv(alpha, dim)`` of its feature class.
        ``None`` in a summary.
    gates : dict
        ``{cls: chi2inv(alpha, cls.dim)}`` per observed feature class.
    """

    pairings: list[Pairing]
    new: list[int]
    ambiguous: list[int]
    distances: NDArray[np.float64] | None
    candidates: NDArray[np.bool_] | None
    gates: dict[type, float] = field(default_factory=dict)

    def summary(self) -> Matching:
        """A copy without the ``(n_obs, n_features)`` matrices (pairings, new, ambiguous
        and gates are kept): what :func:`run_slam` keeps per step by default."""
        out = object.__new__(type(self))          # a shallow copy (any further field kept)
        out.__dict__.update(self.__dict__, distances=None, candidates=None)
        return out


def match_nnsf(prediction: MeasurementPrediction, observations: Sequence[Feature],
               alpha: float) -> Matching:
    """Conservative nearest-neighbour standard filter (toolbox ``matchnnsf``).

    For observation ``i`` and predicted feature ``j`` of the same type,
    ``S_ij = C_pred,j + C_obs,i`` and ``d_ij = ν_ijᵀ S_ij⁻¹ ν_ij`` with the type's
    innovation ``ν_ij``. The pair is a candidate when ``d_ij < chi2inv(alpha, dim)``; it
    is accepted only if observation ``i`` has exactly one candidate *and* feature ``j``
    has exactly one candidate. Observations without any candidate are new; the others
    that were not accepted are ambiguous and dropped.

    Parameters
    ----------
    prediction : MeasurementPrediction
    observations : sequence of Feature
        The local map (robot frame).
    alpha : float
        Confidence level of the gate in (0, 1) (``params.alpha``): a correct pairing
        passes with this probability; one minus it is the significance.

    Returns
    -------
    Matching
    """
    n_obs, n_f = len(observations), len(prediction)
    D = np.full((n_obs, n_f), np.inf)
    gates: dict[type, float] = {}
    by_cls: dict[type, list[int]] = {}
    for i, o in enumerate(observations):
        by_cls.setdefault(type(o), []).append(i)
    for cls, obs_idx in by_cls.items():
        gates[cls] = chi2inv(alpha, cls.dim)
        g = prediction.groups.get(cls)
        if g is None or len(g.features) == 0:
            continue
        zo = np.array([observations[i].x for i in obs_idx])          # (a, d)
        Co = np.array([observations[i].C for i in obs_idx])          # (a, d, d)
        nu = cls.innovation(zo[:, None, :], g.z[None, :, :])        # (a, k, d)
        S = Co[:, None] + g.C[None, :]                               # (a, k, d, d)
        sol = np.linalg.solve(S, nu[..., None])[..., 0]
        d = np.einsum("akd,akd->ak", nu, sol)
        D[np.ix_(obs_idx, g.features)] = d
    gate = np.full(n_f, -np.inf)
    for j, cls in enumerate(prediction.classes):
        gate[j] = gates.get(cls, -np.inf)
    cand = D < gate[None, :]
    per_obs = cand.sum(axis=1)
    per_feat = cand.sum(axis=0)
    pairings: list[Pairing] = []
    new: list[int] = []
    ambiguous: list[int] = []
    for i in range(n_obs):
        if per_obs[i] == 0:
            new.append(i)
            continue
        j = int(np.flatnonzero(cand[i])[0])
        if per_obs[i] == 1 and per_feat[j] == 1:
            pairings.append(Pairing(i, j, prediction.ids[j], float(D[i, j])))
        else:
            ambiguous.append(i)
    return Matching(pairings, new, ambiguous, D, cand, gates)


# ---------------------------------------------------------------------------- step 5
def _stack(m: StochasticMap, prediction: MeasurementPrediction,
           observations: Sequence[Feature], pairings: Sequence[Pairing]
           ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                      NDArray[np.intp], NDArray[np.float64]]:
    """Stacked innovation ``ν (p,)``, observation covariance ``R (p, p)``, the non-zero
    columns ``cols`` of the stacked Jacobian and those columns ``Hc (p, len(cols))``, and
    the stacked predictions ``z_pred (p,)``."""
    nus, Rs, zp = [], [], []
    cols = [0, 1, 2]
    blocks = []
    for pr in pairings:
        obs = observations[pr.observation]
        z, _, Hr, Hm, idx = prediction.feature(pr.feature)
        cls = type(obs)
        nus.append(cls.innovation(obs.x, z))
        Rs.append(obs.C)
        zp.append(z)
        blocks.append((Hr, Hm, len(cols)))
        cols.extend(int(i) for i in idx)
    p = sum(len(v) for v in nus)
    Hc = np.zeros((p, len(cols)))
    R = np.zeros((p, p))                        # block-diagonal (filled here: cheaper
    row = 0                                     # than scipy.linalg.block_diag)
    for (Hr, Hm, c0), Ri in zip(blocks, Rs, strict=True):
        d = Hr.shape[0]
        Hc[row:row + d, 0:3] = Hr
        Hc[row:row + d, c0:c0 + Hm.shape[1]] = Hm
        R[row:row + d, row:row + d] = Ri
        row += d
    return (np.concatenate(nus), R, Hc, np.array(cols, dtype=np.intp), np.concatenate(zp))


def estimate(m: StochasticMap, prediction: MeasurementPrediction,
             observations: Sequence[Feature], matching: Matching | Sequence[Pairing],
             *, method: Literal["navbook", "original", "filterpy"] = "navbook"
             ) -> NDArray[np.float64]:
    """Stacked EKF update over all accepted pairings (toolbox ``estimatemap``).

    ``S = H C Hᵀ + R``, ``K = C Hᵀ S⁻¹``, ``x ← x + K ν``, ``C ← C − K H C``, with the
    pairings stacked in observation order, ``R`` block-diagonal of the observations'
    covariances and ``H`` holding ``H_r`` at the robot and ``H_m`` at the feature. Only
    the non-zero columns of ``H`` are formed, so the cost is ``O(n² p)``. Like the
    original, no angle is re-wrapped afterwards (a map may hold α < 0 or ≥ 2π).

    The default computes the same update in a form that keeps ``C`` symmetric: with the
    Cholesky factor ``S = L Lᵀ`` and ``W = L⁻¹ H C`` ``(p, n)``, ``x ← x + Wᵀ L⁻¹ ν``
    and ``C ← C − Wᵀ W`` (``Wᵀ W`` is exactly symmetric, so no asymmetry can build up
    from step to step and be amplified, which is what broke ``C − K H C`` for a large
    initial robot covariance).

    Parameters
    ----------
    m : StochasticMap
        Changed in place.
    prediction : MeasurementPrediction
        The prediction the pairings were made with.
    observations : sequence of Feature
        The local map.
    matching : Matching or sequence of Pairing
    method : {"navbook", "original", "filterpy"}
        ``"navbook"``: the symmetric Cholesky form above. ``"original"``: the original's
        arithmetic ``K = solve(S, H C)ᵀ``, ``C −= K H C`` bit for bit (what
        :func:`slam_step` uses in compatibility mode). ``"filterpy"`` performs the same
        update through :meth:`filterpy.kalman.ExtendedKalmanFilter.update` (Joseph form,
        full ``H``, an angle-aware residual) — a cross-check, ``O(n³)``; its covariance
        is symmetrised afterwards.

    Returns
    -------
    ndarray, shape (p,)
        The stacked innovation ``ν`` (empty when nothing was matched).

    Raises
    ------
    CovarianceError
        When ``S`` is not positive definite (checked in every method; the message
        says so, :func:`slam_step` adds the step).
    """
    pairings = matching.pairings if isinstance(matching, Matching) else list(matching)
    if not pairings:
        return np.zeros(0)
    if method not in ("navbook", "original", "filterpy"):
        raise ValueError(f"method must be 'navbook', 'original' or 'filterpy', got {method!r}")
    nu, R, Hc, cols, zp = _stack(m, prediction, observations, pairings)
    x, C = m.x, m.C
    if method == "filterpy":
        _cholesky_innovation(Hc @ C[np.ix_(cols, cols)] @ Hc.T + R)
        _update_filterpy(m, observations, pairings, zp, R, Hc, cols)
        _filterpy_psd(m.C)
        return nu
    if method == "original":
        PHt = C[:, cols] @ Hc.T                     # C Hᵀ, (n, p)
        S = Hc @ PHt[cols, :] + R                   # (p, p)
        _cholesky_innovation(S)                     # only checks: the arithmetic is the original's
        K = scipy.linalg.solve(S, PHt.T, assume_a="sym").T  # C Hᵀ S⁻¹, (n, p)
        HC = Hc @ C[cols, :]                        # H C, (p, n)
        x += K @ nu
        C -= K @ HC
        return nu
    HC = Hc @ C[cols, :]                            # H C, (p, n)
    S = HC[:, cols] @ Hc.T + R                      # (p, p)
    L = _cholesky_innovation(S)
    n = C.shape[0]
    Wv = scipy.linalg.solve_triangular(L, np.column_stack([HC, nu]), lower=True,
                                       check_finite=False)   # L⁻¹ [H C | ν], (p, n + 1)
    W = Wv[:, :n]                                   # (p, n)
    x += W.T @ Wv[:, n]
    _subtract_gram(C, W)                            # C −= Wᵀ W, exactly symmetric
    return nu


def _subtract_gram(C: NDArray[np.float64], W: NDArray[np.float64], block: int = 256) -> None:
    """``C −= Wᵀ W`` in place, ``O(n² p)``, keeping an exactly symmetric ``C`` exactly
    symmetric, without an ``(n, n)`` temporary.

    By row panels of ``block`` rows: the diagonal block with ``Wᵢᵀ Wᵢ`` (BLAS ``syrk``,
    exactly symmetric), the panel right of it with one product ``B = Wᵢᵀ W_{>i}``,
    subtracted from the panel and, transposed, from its mirror below the diagonal.
    """
    n = C.shape[0]
    if n <= 2 * block:
        C -= W.T @ W
        return
    for i0 in range(0, n, block):
        i1 = min(i0 + block, n)
        Wi = W[:, i0:i1]
        C[i0:i1, i0:i1] -= Wi.T @ Wi
        if i1 < n:
            B = Wi.T @ W[:, i1:]
            C[i0:i1, i1:] -= B
            C[i1:, i0:i1] -= B.T


def _cholesky_innovation(S: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower Cholesky factor of the (symmetrised) innovation covariance ``S (p, p)``.

    Raises :class:`CovarianceError` when ``S`` is not finite or not positive definite.
    """
    S = (S + S.T) / 2
    if not np.isfinite(S).all():
        raise CovarianceError("the innovation covariance S = H C H^T + R of the update "
                              "is not finite")
    try:
        return np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        lam = float(np.linalg.eigvalsh(S).min())
        raise CovarianceError("the innovation covariance S = H C H^T + R of the update is "
                              f"not positive definite (smallest eigenvalue {lam:.3g})"
                              ) from None


def _filterpy_psd(C: NDArray[np.float64], tol: float = 1e-9) -> None:
    """Say plainly why filterpy's update failed when it leaves ``C`` indefinite.

    Its Joseph form ``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` (with ``K`` from ``S⁻¹``) is PSD
    only to rounding errors that grow with the condition number of ``S``; a large
    ``robot.C`` against a small sensor noise makes them larger than the covariance left.
    """
    if not C.size or not np.isfinite(C).all():
        return
    lam = np.linalg.eigvalsh(C)
    if lam[0] < -tol * max(float(np.abs(C).max()), 1e-300):
        raise CovarianceError(
            f"filterpy's update lost positive definiteness (smallest eigenvalue "
            f"{lam[0]:.3g}: its rounding grows with a large robot.C); drop --filterpy")


def _update_filterpy(m: StochasticMap, observations: Sequence[Feature],
                     pairings: Sequence[Pairing], zp: NDArray[np.float64],
                     R: NDArray[np.float64], Hc: NDArray[np.float64],
                     cols: NDArray[np.intp]) -> None:
    from filterpy.kalman import ExtendedKalmanFilter

    n = m.size
    p = R.shape[0]
    H = np.zeros((p, n))
    H[:, cols] = Hc
    z = np.concatenate([observations[pr.observation].x for pr in pairings])
    slices, row = [], 0
    for pr in pairings:
        cls = type(observations[pr.observation])
        slices.append((cls, slice(row, row + cls.dim)))
        row += cls.dim

    def residual(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.empty(p)
        for cls, sl in slices:
            out[sl] = cls.innovation(a[sl], b[sl])
        return out

    ekf = ExtendedKalmanFilter(dim_x=n, dim_z=p)
    ekf.x = m.x.copy()
    ekf.P = m.C.copy()
    ekf.update(z, HJacobian=lambda _x: H, Hx=lambda _x: zp, R=R, residual=residual)
    P = np.asarray(ekf.P, dtype=float)
    # filterpy's Joseph form (I-KH) P (I-KH)^T + K R K^T is symmetric only to rounding;
    # left alone, that asymmetry grows from step to step (issue 13)
    m.set_state(ekf.x, (P + P.T) / 2)


@dataclass
class Innovation:
    """The stacked innovation of one update, for NIS (normalised innovation squared).

    Attributes
    ----------
    nu : ndarray, shape (p,)
        Stacked innovation ``ν``, pairings in observation order (what :func:`estimate`
        returns).
    S : ndarray, shape (p, p)
        Its covariance ``H C Hᵀ + R`` before the update.
    pairings : list of Pairing
        The pairings stacked, in order.
    dims : list of int
        Rows of ``ν`` per pairing.
    """

    nu: NDArray[np.float64]
    S: NDArray[np.float64]
    pairings: list[Pairing]
    dims: list[int]

    @property
    def dof(self) -> int:
        """Degrees of freedom ``p`` of the NIS."""
        return int(self.nu.shape[0])

    def nis(self) -> float:
        """``νᵀ S⁻¹ ν`` (0 when nothing was matched)."""
        if self.dof == 0:
            return 0.0
        return float(self.nu @ scipy.linalg.solve(self.S, self.nu, assume_a="sym"))


def innovation(m: StochasticMap, prediction: MeasurementPrediction,
               observations: Sequence[Feature],
               matching: Matching | Sequence[Pairing]) -> Innovation:
    """The stacked innovation ``ν`` and its covariance ``S`` that :func:`estimate` uses.

    Call it *before* :func:`estimate` (which changes the map). ``S = H C Hᵀ + R`` over
    the non-zero columns of ``H``, ``O(p² q)`` for ``q`` such columns. :func:`slam_step`
    stores it in :attr:`StepResult.innovation` (navbook's addition; the original keeps
    no innovation).
    """
    pairings = matching.pairings if isinstance(matching, Matching) else list(matching)
    if not pairings:
        return Innovation(np.zeros(0), np.zeros((0, 0)), [], [])
    nu, R, Hc, cols, _ = _stack(m, prediction, observations, pairings)
    S = Hc @ m.C[np.ix_(cols, cols)] @ Hc.T + R
    dims = [type(observations[p.observation]).dim for p in pairings]
    return Innovation(nu, 0.5 * (S + S.T), list(pairings), dims)


#: ``associate(map, prediction, observations, step, alpha) -> Matching``: a data
#: association to use instead of :func:`match_nnsf` (e.g. the simulator's known one,
#: :class:`navbook.sim.KnownAssociation`).
Associate = Callable[..., Matching]


# ---------------------------------------------------------------------------- step 6
def integrate_new(m: StochasticMap, observations: Sequence[Feature],
                  new: Iterable[int], *, symmetric: bool = True) -> list[int]:
    """Add unmatched observations to the map with the current (updated) robot.

    Toolbox name: ``integratenewobs``. For each new observation, in order,
    ``integrate`` gives ``x_f``, ``C_ff`` and ``G_r``; the cross-covariance with every
    entity ``j`` already in the map (robot included, and the features added before it
    in this step) is ``G_r C_Rj``. The new feature's id is the number of entities before
    it (spec §8).

    Parameters
    ----------
    m : StochasticMap
        Changed in place.
    observations : sequence of Feature
        The local map (robot frame).
    new : iterable of int
        Positions of the observations to add.
    symmetric : bool
        Symmetrise ``C_ff`` (``(C_ff + C_ffᵀ)/2``: the product ``G C Gᵀ`` is symmetric
        only to rounding, and with a large robot covariance that rounding outlives the
        covariance's shrinking, issue 22). ``False`` keeps the original's arithmetic bit
        for bit (compatibility mode).

    Returns
    -------
    list of int
        The ids of the added features.
    """
    ids: list[int] = []
    for i in new:
        obs = observations[i]
        cls = type(obs)
        x_r, C = m.x[0:3].copy(), m.C
        x_f, C_f, G_r = cls.integrate(obs.x, obs.C, x_r, C[0:3, 0:3])
        if symmetric:
            C_f = (C_f + C_f.T) / 2
        cross = G_r @ C[0:3, :]
        extras = obs.world_extras(x_r)     # the type's own extras (lines: segments)
        f = cls.from_state(None, x_f, C_f, extras)
        ids.append(m.add(f, cross=cross, id=m.next_id()))
    return ids


def _merge_observations(m: StochasticMap, observations: Sequence[Feature],
                        pairings: Sequence[Pairing]) -> None:
    """Let every matched observation record itself in its map feature's extras
    (:meth:`navbook.features.Feature.merge_extras`: lines add their observed segments,
    world frame, merged along the updated line), with the updated robot pose."""
    x_r = m.x[0:3].copy()
    for pr in pairings:
        obs = observations[pr.observation]
        if type(obs).merge_extras is Feature.merge_extras:
            continue                        # the type keeps nothing per observation
        e = m.entity(pr.feature_id)
        obs.merge_extras(e.extras, x_r, m.x[e.slice])


# ---------------------------------------------------------------------------- one step
@dataclass
class StepResult:
    """What one SLAM step did.

    Attributes
    ----------
    k : int
        Step number (1-based, as the original counts).
    time : float
        Timestamp of the master sensor's reading.
    n_readings : int
        Encoder readings used for the prediction.
    predicted : tuple of ndarray
        Robot pose ``(3,)`` and covariance ``(3, 3)`` after the prediction.
    updated : tuple of ndarray
        Robot pose and covariance after the update and the augmentation.
    observations : list of Feature or None
        The local map (robot frame); ``None`` in a summary (:meth:`summary`).
    matching : Matching
        In a summary without its distance and candidate matrices
        (:meth:`Matching.summary`).
    new_ids : list of int
        Ids of the features added in this step.
    innovation : Innovation or None
        ``ν``, ``S`` and the pairings of the step's update (for NIS).
    """

    k: int
    time: float
    n_readings: int
    predicted: tuple[NDArray[np.float64], NDArray[np.float64]]
    updated: tuple[NDArray[np.float64], NDArray[np.float64]]
    observations: list[Feature] | None
    matching: Matching
    new_ids: list[int]
    innovation: Innovation | None = None
    _n_obs: int | None = field(default=None, repr=False)
    #: What the step's hooks did (feature management: ``{"removed": [...], "merged":
    #: [(kept, removed), ...], ...}``); ``None`` without hooks.
    managed: dict[str, Any] | None = None

    @property
    def n_obs(self) -> int:
        return len(self.observations) if self.observations is not None else int(self._n_obs or 0)

    @property
    def is_summary(self) -> bool:
        """Whether the step's local map and matrices were dropped (:meth:`summary`)."""
        return self.observations is None

    def summary(self) -> StepResult:
        """A copy that keeps what the history of a long run needs: step, time, robot
        before and after the update, the counts, the pairings, the new and ambiguous
        observations and the new ids; the local map and the ``(n_obs, n_features)``
        distance and candidate matrices are dropped. Any further field is kept."""
        if self.observations is None:
            return self
        out = object.__new__(type(self))          # a shallow copy (any further field kept)
        out.__dict__.update(self.__dict__, observations=None,
                            matching=self.matching.summary(), _n_obs=len(self.observations))
        return out

    @property
    def n_matched(self) -> int:
        return len(self.matching.pairings)

    @property
    def n_new(self) -> int:
        return len(self.new_ids)

    @property
    def pairings(self) -> list[Pairing]:
        return self.matching.pairings

    def row(self) -> tuple[float, ...]:
        """The step as one row of :data:`HISTORY_HEADER`."""
        x, C = self.updated
        return (self.k, self.n_obs, self.n_matched, self.n_new, *x,
                C[0, 0], C[0, 1], C[0, 2], C[1, 1], C[1, 2], C[2, 2])


def _quiet_numerics(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Run ``fn`` without numpy's RuntimeWarnings: its NaN, inf and overflow are checked
    and reported as :class:`SlamNumericalError` instead."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with np.errstate(all="ignore"):
            return fn(*args, **kwargs)

    return wrapper


@_quiet_numerics
def slam_step(m: StochasticMap, experiment: Experiment, step: Step, *,
              compat: bool | Compat = False,
              update: Literal["navbook", "original", "filterpy"] = "navbook",
              check: bool = False, associate: Associate | None = None,
              hooks: Sequence[StepHooks] = ()) -> StepResult:
    """Run one SLAM step (spec §8) on map ``m`` in place.

    Parameters
    ----------
    m : StochasticMap
        Holds the robot first; changed in place.
    experiment : navbook.io.Experiment
    step : navbook.io.Step
    compat : bool or navbook.robots.Compat
        Reproduce the original's odometry quirks and, when any quirk is on, the
        original's update arithmetic (``update="navbook"`` then means
        ``method="original"`` of :func:`estimate`).
    update : {"navbook", "original", "filterpy"}
        Which EKF update to use (see :func:`estimate`).
    check : bool
        Debug mode: raise :class:`CovarianceError` naming the step when the covariance
        is no longer symmetric positive semi-definite (an ``O(n³)`` eigenvalue check).
    associate : callable, optional
        ``associate(m, prediction, observations, step, alpha) -> Matching`` replaces
        :func:`match_nnsf` (see :data:`Associate`).
    hooks : sequence of StepHooks
        Called in order at four points of the step (:class:`StepHooks`): feature
        management (:mod:`navbook.management`), first-estimates Jacobians
        (:mod:`navbook.fej`). Empty: the step of spec §8.

    Returns
    -------
    StepResult

    Raises
    ------
    SlamNumericalError
        Any numerical failure (``LinAlgError``, NaN or inf in the robot, the
        observations, the state or the covariance, a negative variance; in
        compatibility mode also a covariance that lost its symmetry), naming the step,
        its phase and the likely settings. Every step checks the state and the
        covariance for NaN/inf and negative variances (``O(n²)``).
    """
    q = Compat.resolve(compat)
    method = "original" if (update == "navbook" and q.any) else update
    sid = odometry_sensor(experiment)
    readings = odometry_readings(step, sid)
    robot = m.robot
    if robot is None:
        raise ValueError("slam_step needs a map that holds the robot (see initial_map)")
    with _phase(experiment, step.k, "prediction"):
        pred, F, _ = robot.predict_step(readings, experiment.sensors[sid], compat=q)
        for h in hooks:
            pred, F = h.on_prediction(m, pred, F)
        t = _step_time(step, experiment)
        pred.time = m.time = t  # the map and its robot carry the master sensor's timestamp
        robot_displacement(m, pred, F)
        _finite("the predicted robot pose", m.x[0:3])
        _finite("the predicted robot covariance", m.C[0:3, :])
    predicted = (m.x[0:3].copy(), m.C[0:3, 0:3].copy())
    with _phase(experiment, step.k, "observation"):
        local = observe(experiment, step)
        _finite_features("observation", local)
    with _phase(experiment, step.k, "measurement prediction"):
        prediction = predict_measurements(m)
        for h in hooks:
            prediction = h.on_measurements(m, prediction)
        for g in prediction.groups.values():
            _finite("the predicted measurements", g.z, g.C)
    with _phase(experiment, step.k, "matching"):
        if associate is None:
            matching = match_nnsf(prediction, local, experiment.params.alpha)
        else:
            matching = associate(m, prediction, local, step, experiment.params.alpha)
        for h in hooks:
            matching = h.on_matching(m, prediction, local, matching, step)
    with _phase(experiment, step.k, "update"):
        innov = innovation(m, prediction, local, matching)
        estimate(m, prediction, local, matching, method=method)
        if matching.pairings:
            _finite("the updated state", m.x)
            _finite("the updated covariance", m.C)
            _sane_covariance(m.C, symmetric=method == "original")
    _merge_observations(m, local, matching.pairings)
    with _phase(experiment, step.k, "integration"):
        n0 = m.size
        new_ids = integrate_new(m, local, matching.new, symmetric=method != "original")
        if m.size > n0:
            _finite("the new features", m.x[n0:], m.C[n0:, :])
            _sane_covariance(m.C, symmetric=False)
    managed = None
    if hooks:
        with _phase(experiment, step.k, "management"):
            managed = {}
            for h in hooks:
                managed.update(h.on_step_end(m, step, local, matching, new_ids) or {})
            _finite("the managed map", m.x, m.C)
    if check:
        with _phase(experiment, step.k, "covariance check"):
            check_map_covariance(m)
    return StepResult(step.k, t, len(readings), predicted,
                      (m.x[0:3].copy(), m.C[0:3, 0:3].copy()), local, matching, new_ids,
                      innovation=innov, managed=managed)


def _finite(what: str, *arrays: NDArray[np.float64]) -> None:
    for a in arrays:
        if not np.isfinite(a).all():
            raise SlamNumericalError(f"NaN or inf in {what}")


def _finite_features(what: str, features: Sequence[Feature]) -> None:
    """:func:`_finite` over the states and covariances of many features, in one call."""
    if features and not np.isfinite(np.concatenate(
            [a for f in features for a in (f.x.ravel(), f.C.ravel())])).all():
        for i, f in enumerate(features):
            _finite(f"{what} {i}", f.x, f.C)


def _sane_covariance(C: NDArray[np.float64], *, symmetric: bool, tol: float = 1e-9) -> None:
    """The cheap checks of every step: no negative variance (``O(n)``) and, for the
    original's update (which does not keep ``C`` symmetric), symmetry (``O(n²)``)."""
    d = np.diagonal(C)
    scale = max(float(np.abs(d).max(initial=0.0)), 1e-300)
    if d.size and float(d.min()) < -tol * scale:
        i = int(np.argmin(d))
        raise CovarianceError(f"the map covariance has a negative variance "
                              f"C[{i},{i}] = {float(d[i]):.3g}")
    if symmetric:
        asym = float(np.abs(C - C.T).max(initial=0.0))
        if asym > tol * max(float(np.abs(C).max(initial=0.0)), 1e-300):
            raise CovarianceError(f"the map covariance is no longer symmetric: "
                                  f"max |C - C^T| = {asym:.3g} (the original's C - K H C; "
                                  "a large robot.C amplifies it: drop --compat)")


#: The settings that most likely cause a numerical failure in each phase of a step.
_LIKELY = {
    "prediction": ("robot.x", "robot.C", "robot.b", "robot.rl", "robot.rr",
                   "sensor1.kl", "sensor1.kr", "the encoder data"),
    "observation": ("sensorN.stdrho", "sensorN.anglereso", "sensorN.xs", "the scan data"),
    "measurement prediction": ("robot.C", "robot.x"),
    "matching": ("alpha", "sensorN.stdrho", "robot.C"),
    "update": ("robot.C", "sensor1.kl", "sensor1.kr", "sensorN.stdrho"),
    "integration": ("robot.x", "robot.C", "sensorN.stdrho", "sensorN.xs"),
    "covariance check": ("robot.C", "sensor1.kl", "sensor1.kr", "sensorN.stdrho"),
    "management": ("newalpha", "mergealpha", "robot.C"),
}

#: Exceptions of numpy/scipy that mean a numerical failure (a ``ValueError`` only when
#: it speaks of NaN, inf or finiteness: scipy's "array must not contain infs or NaNs", a
#: feature's "C contains NaN", a robot's "pose x must be finite").
_NUMERICAL = (np.linalg.LinAlgError, FloatingPointError, OverflowError, ZeroDivisionError)
_NAN_WORDS = re.compile(r"(?i)\b(nan|nans|inf|infs|finite)\b")


class _phase:
    """``with _phase(experiment, k, "update"): ...`` turns a numerical failure inside one
    phase of step ``k`` into a :class:`SlamNumericalError` naming the setup file, the
    step, the phase and the likely settings. (A class, not a generator: it is entered
    six times a step.)"""

    __slots__ = ("experiment", "k", "phase")

    def __init__(self, experiment: Experiment, k: int, phase: str) -> None:
        self.experiment, self.k, self.phase = experiment, k, phase

    def __enter__(self) -> None:
        return None

    def __exit__(self, tp: type[BaseException] | None, e: BaseException | None,
                 tb: Any) -> bool:
        if e is None:
            return False
        exp, k, phase = self.experiment, self.k, self.phase
        if isinstance(e, SlamNumericalError):
            if e.step is not None:
                return False
            raise _located(type(e), e.reason, exp, k, phase) from e
        if isinstance(e, _NUMERICAL):
            raise _located(SlamNumericalError, f"{type(e).__name__}: {e}", exp, k,
                           phase) from e
        # numpy/scipy's "infs or NaNs", a feature's "contains NaN", a robot's "finite"
        if (isinstance(e, ValueError) and not isinstance(e, NavbookInputError)
                and _NAN_WORDS.search(str(e))):
            raise _located(SlamNumericalError, f"NaN or inf ({e})", exp, k, phase) from e
        return False


def _located(cls: type[SlamNumericalError], reason: str, experiment: Experiment, k: int,
             phase: str) -> SlamNumericalError:
    sids = [str(s) for s in sorted(getattr(experiment, "sensors", {}) or {})
            if getattr(experiment.sensors[s], "extractionfnc", None)]
    likely: list[str] = []
    for name in _LIKELY.get(phase, ()):
        if name.startswith("sensorN."):
            likely.extend(f"sensor{s}.{name[8:]}" for s in sids or ["N"])
        else:
            likely.append(name)
    reason = " ".join(str(reason).split())
    if len(reason) > 160:
        reason = reason[:157] + "..."
    path = getattr(experiment, "path", None)
    msg = f"step {k} ({phase}): {reason}; likely settings: {', '.join(likely)}"
    return cls(msg, file=path,
               kind="setup file" if path else None, step=k, phase=phase, settings=likely)


def _step_time(step: Step, experiment: Experiment) -> float:
    rs = step.sensors.get(experiment.master, [])
    return float(rs[-1].time) if rs else float("nan")


def check_map_covariance(m: StochasticMap, k: int | None = None, *, tol: float = 1e-9,
                         fast: bool = False) -> None:
    """Raise :class:`CovarianceError` if the map covariance is not symmetric PSD.

    Symmetry is checked relative to the largest entry; definiteness through the smallest
    eigenvalue, ``λ_min ≥ −tol · max|C|`` (``O(n³)``, so only in debug mode and once at
    the end of :func:`run_slam`). ``fast=True`` tests the same bound with one Cholesky
    factorisation of ``C + tol · max|C| · I`` (a few times faster than the eigenvalues,
    which are then computed only for the message).
    """
    C = m.C
    where = f" after step {k}" if k is not None else ""
    if not np.isfinite(C).all():
        raise CovarianceError(f"map covariance holds NaN or inf{where}")
    scale = max(float(np.abs(C).max(initial=0.0)), 1e-300)
    asym = float(np.abs(C - C.T).max(initial=0.0))
    if asym > tol * scale:
        raise CovarianceError(f"map covariance is not symmetric{where}: "
                              f"max |C - C^T| = {asym:.3g}")
    if not C.size:
        return
    Cs = (C + C.T) / 2
    if fast:
        Cs[np.diag_indices_from(Cs)] += tol * scale
        try:
            scipy.linalg.cholesky(Cs, lower=True, check_finite=False, overwrite_a=True)
            return
        except np.linalg.LinAlgError:
            Cs = (C + C.T) / 2
    lam = float(np.linalg.eigvalsh(Cs).min())
    if lam < -tol * scale:
        raise CovarianceError(f"map covariance is not positive semi-definite{where}: "
                              f"smallest eigenvalue {lam:.3g}")


# ---------------------------------------------------------------------------- the loop
@dataclass
class SlamResult:
    """The outcome of :func:`run_slam`.

    Attributes
    ----------
    map : StochasticMap
        The final map.
    history : list of StepResult
        One entry per step run: summaries (:meth:`StepResult.summary`) unless the run
        was asked to ``keep="full"``.
    experiment : navbook.io.Experiment
        The experiment as run (overrides applied).
    compat : Compat
    seconds : float
        Wall-clock time of the run, file reading included.
    """

    map: StochasticMap
    history: list[StepResult]
    experiment: Experiment
    compat: Compat
    seconds: float

    @property
    def n_steps(self) -> int:
        return len(self.history)

    @property
    def n_pairings(self) -> int:
        return sum(s.n_matched for s in self.history)

    def history_array(self) -> NDArray[np.float64]:
        """The history as an array of shape ``(steps, 13)``, columns :data:`HISTORY_HEADER`."""
        return np.array([s.row() for s in self.history], dtype=float).reshape(-1, 13)

    def write_history_csv(self, path: str | os.PathLike[str]) -> None:
        """Write one row per step with the header :data:`HISTORY_HEADER`."""
        rows = [s.row() for s in self.history]
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(HISTORY_HEADER)
            for r in rows:
                w.writerow([int(v) for v in r[:4]] + [repr(float(v)) for v in r[4:]])

    def summary(self) -> str:
        """A one-paragraph summary: steps, features, pairings, final pose, seconds."""
        x = self.map.x[0:3]
        mode = "compatibility" if self.compat.any else "default"
        where = self.experiment.path.name if self.experiment.path else self.experiment.name
        return (f"{self.n_steps} steps of {where} in {mode} mode: "
                f"{len(self.map)} features, {self.n_pairings} accepted pairings; final "
                f"robot pose x = {x[0]:.4f} m, y = {x[1]:.4f} m, theta = {x[2]:.4f} rad; "
                f"{self.seconds:.2f} s.")


def slam_problems(experiment: Experiment) -> list[NavbookInputError]:
    """What SLAM needs that an experiment's settings lack, as errors (not raised).

    Reading a setup file (:mod:`navbook.io`) checks only the settings themselves; what
    the robot, the extractors and the matching need is checked here, each layer asked for
    its own part, in this order:

    - the robot (:func:`navbook.robots.robot_problems`): ``params.robot.class`` is a
      registered robot class, then what that class needs
      (:meth:`navbook.robots.Robot.setup_problems`; for ``robotdd``: its odometry sensor,
      sensor 1, maps the two wheel angles ``data1 = φ_l``, ``data2 = φ_r`` as scalar
      fields, and ``kl``, ``kr`` are given);
    - ``params.alpha`` (NNSF significance level) when some sensor has an
      ``extractionfnc``;
    - the extraction functions (:func:`navbook.extraction.extractor_problems`): each
      ``extractionfnc`` is registered and the parameters it declares in ``requires`` are
      present.

    Returns
    -------
    list of navbook.io.SetupFileError
        Each naming the setup file, the field and (when the field is in the file) its
        line; empty when the settings are complete for :func:`run_slam`.
    """
    from navbook.extraction import extractor_problems
    from navbook.io.errors import excerpt

    out: list[NavbookInputError] = list(robot_problems(experiment))
    users = [(i, s) for i, s in sorted(experiment.sensors.items()) if s.extractionfnc]
    if users and experiment.params.alpha is None:
        which = ", ".join(f"sensor {i} ({excerpt(s.extractionfnc, 40)})" for i, s in users)
        out.append(experiment.field_error(
            "alpha", f"is missing: SLAM matches the observations of {which} with the "
            "significance level alpha in (0, 1), e.g. params.alpha = 0.99;"))
    out += extractor_problems(experiment)
    return out


def check_slam(experiment: Experiment) -> None:
    """Raise when an experiment's settings lack something SLAM needs
    (see :func:`slam_problems`).

    Raises
    ------
    navbook.io.SetupFileError
        The first problem, naming the setup file, the field and its line when known;
        the message lists the fields of any further problems.
    """
    from navbook.io.errors import SetupFileError

    problems = slam_problems(experiment)
    if not problems:
        return
    first = problems[0]
    more = [p.field for p in problems[1:]]
    message = first.reason
    if more:
        message += f" (also: {', '.join(more)})"
    raise SetupFileError(message, file=first.file, line=first.line, field=first.field)


def resolve_experiment(experiment: Experiment | str | os.PathLike[str],
                       overrides: dict[str, Any] | None = None) -> Experiment:
    """An :class:`navbook.io.Experiment` from an experiment, a setup file or a dataset name.

    Parameters
    ----------
    experiment : Experiment, str or path-like
        An experiment object, the path of a setup file (``.m`` or ``.toml``), or the name
        of one of the CAS datasets (see :func:`navbook.datasets.names`).
    overrides : dict, optional
        Setup parameters to replace, e.g. ``{"alpha": 0.99, "windowsize": 9}``.
    """
    from navbook import datasets, io

    if isinstance(experiment, io.Experiment):
        exp = experiment
    else:
        p = Path(os.fspath(experiment))
        if p.suffix in (".m", ".toml") or p.is_file():
            exp = io.read_setup(p)
        else:
            exp = datasets.load(str(experiment))
    return exp.with_overrides(overrides) if overrides else exp


def initial_map(experiment: Experiment) -> StochasticMap:
    """A map holding only the robot at the experiment's initial pose (toolbox ``initmap``).

    The robot class is the setup's ``params.robot.class`` (``'robotdd'``:
    :class:`~navbook.robots.DiffDriveRobot`), looked up with
    :func:`navbook.robots.get_robot_class`, so a registered robot type of your own is
    used without any change here.

    Raises
    ------
    KeyError
        When no robot class of that name is registered (:meth:`run_slam` reports it
        earlier, through :func:`check_slam`).
    """
    cls = get_robot_class(experiment.robot.cls)
    m = StochasticMap("global map", 0.0)
    m.add(cls.from_settings(experiment.robot))
    return m


def run_slam(experiment: Experiment | str | os.PathLike[str], start: int = 1,
             steps: int | None = None,
             compat: bool | Compat = False, overrides: dict[str, Any] | None = None,
             on_step: Callable[[StepResult, StochasticMap], Any] | None = None, *,
             update: Literal["navbook", "original", "filterpy"] = "navbook",
             check: bool = False,
             associate: Associate | Literal["nnsf", "labels", "jcbb"] | None = None,
             keep: Literal["summary", "full"] = "summary",
             manage: Any = None,
             jacobians: Literal["current", "first-estimates"] = "current") -> SlamResult:
    """Build a stochastic map from an experiment's data (toolbox ``slam``).

    Parameters
    ----------
    experiment : Experiment, str or path-like
        An :class:`navbook.io.Experiment`, a setup-file path or a dataset name
        (``"sjursflat-beacons"``, ``"bakery1"``, ...).
    start : int
        First step to process; ``start − 1`` steps are skipped. (The original's
        ``slam(setup, s, ...)`` skips ``s − 2``: its ``s = 1`` and ``s = 2`` are both
        navbook's ``start = 1``.)
    steps : int, optional
        How many steps to run; default: until a sensor's file ends.
    compat : bool or navbook.robots.Compat
        ``True`` reproduces the original's odometry quirks, so that results match the
        original to rounding; the default uses the corrected odometry model.
    overrides : dict, optional
        Setup parameters to replace, e.g. ``{"alpha": 0.99, "windowsize": 9}``.
    on_step : callable, optional
        Called as ``on_step(step_result, map)`` after every step (progress bars,
        animations) with the step's *full* result, whatever ``keep`` says. The map is
        the live map: copy it to keep a snapshot.
    update : {"navbook", "original", "filterpy"}
        ``"filterpy"`` runs every EKF update through filterpy (a cross-check);
        ``"original"`` the original's arithmetic (what compatibility mode uses).
    check : bool
        Debug mode: check the covariance after every step (see :func:`slam_step`).
    associate : callable, "nnsf" or "labels", optional
        Data association instead of NNSF: ``"labels"`` pairs observations by a simulated
        experiment's known association (:class:`navbook.sim.KnownAssociation`, from the
        ``labels.csv`` beside the setup file), or pass your own :data:`Associate`.
    keep : {"summary", "full"}
        What the history keeps of each step. ``"summary"`` (default): the counts,
        pairings, ambiguous and new observations, the robot before and after the update
        (:meth:`StepResult.summary`), a few hundred bytes a step. ``"full"``: also the
        local map and the distance and candidate matrices (which grow with the map).
    manage : None, bool, str, dict or StepHooks
        Feature management (:mod:`navbook.management`). ``None`` (default): what the
        setup says (``params.manage = 1`` turns on the recommended set; without the key,
        none: the original's map). ``True`` or ``"recommended"``: the recommended set
        (a wider gate for new features, tentative features, merging); a dict: its
        options (:class:`navbook.management.ManageOptions` fields); ``False``: none, whatever
        the setup says; a :class:`StepHooks` object: used as given.
    jacobians : {"current", "first-estimates"}
        ``"first-estimates"``: the first-estimates Jacobian EKF (Huang, Mourikis &
        Roumeliotis 2008, :mod:`navbook.fej`), a remedy of EKF-SLAM's inconsistency.

    Returns
    -------
    SlamResult

    Raises
    ------
    navbook.io.SetupFileError
        When the settings lack something SLAM needs
        (:func:`check_slam`).
    SlamNumericalError
        When a step fails numerically (see :func:`slam_step`), or the final covariance
        is not symmetric positive semi-definite (checked once at the end, ``O(n³)``).
    """
    from navbook import io

    t0 = _time.perf_counter()
    exp = resolve_experiment(experiment, overrides)
    check_slam(exp)  # a missing alpha, kl, extraction parameter, ... named before step 1
    q = Compat.resolve(compat)
    if keep not in ("summary", "full"):
        raise ValueError(f"keep must be 'summary' or 'full', got {keep!r}")
    m = initial_map(exp)
    assoc = _resolve_associate(associate, exp)
    hooks = _resolve_hooks(manage, jacobians, exp)
    history: list[StepResult] = []
    k = None
    for step in io.iter_steps(exp, start=start, steps=steps):
        res = slam_step(m, exp, step, compat=q, update=update, check=check,
                        associate=assoc, hooks=hooks)
        k = step.k
        history.append(res if keep == "full" else res.summary())
        if on_step is not None:
            on_step(res, m)
    if k is not None and not check:  # check=True has checked every step already
        with _phase(exp, k, "covariance check"):
            check_map_covariance(m, fast=True)
    return SlamResult(m, history, exp, q, _time.perf_counter() - t0)


def _resolve_associate(associate: Any, exp: Experiment) -> Associate | None:
    if associate is None or associate == "nnsf":
        return None
    if isinstance(associate, str):
        try:
            factory = ASSOCIATIONS.get(associate)
        except KeyError as e:
            raise ValueError(f"associate: {e.args[0]} ('labels' is registered by "
                             "navbook.sim, which navbook.run_slam imports)") from None
        return factory(exp)
    if callable(associate):
        return associate
    raise ValueError(f"associate must be None, 'nnsf', a registered name or a callable, "
                     f"got {associate!r}")


#: Data associations by name for ``run_slam(..., associate=NAME)``: ``factory(experiment)
#: -> Associate``. :mod:`navbook.sim` registers ``"labels"`` (its known association).
ASSOCIATIONS: Registry[Callable[[Experiment], Associate]] = Registry("data association")


def register_association(name: str, factory: Callable[[Experiment], Associate], *,
                         replace: bool = False) -> None:
    """Make ``run_slam(..., associate=name)`` use ``factory(experiment)`` instead of NNSF."""
    ASSOCIATIONS.register(name, factory, replace=replace)


# ---------------------------------------------------------------------------- hooks
class StepHooks:
    """Four points of :func:`slam_step` where a hook may change the step (navbook's
    addition; the original has none). Every method's default does nothing, so a hook
    overrides only what it needs. A hook object keeps state between steps: make one
    per run (:func:`run_slam` does, through :data:`MANAGERS`).

    - ``on_prediction(m, pred, F) -> (pred, F)``: after the robot's prediction, before
      it enters the map (:func:`robot_displacement`);
    - ``on_measurements(m, prediction) -> prediction``: after
      :func:`predict_measurements`;
    - ``on_matching(m, prediction, observations, matching, step) -> matching``: after
      the data association, before the update;
    - ``on_step_end(m, step, observations, matching, new_ids) -> dict or None``: after
      the integration of new features; may change the map (remove, merge features);
      what it returns goes to :attr:`StepResult.managed`.
    """

    def on_prediction(self, m: StochasticMap, pred: Robot, F: NDArray[np.float64]
                      ) -> tuple[Robot, NDArray[np.float64]]:
        return pred, F

    def on_measurements(self, m: StochasticMap, prediction: MeasurementPrediction
                        ) -> MeasurementPrediction:
        return prediction

    def on_matching(self, m: StochasticMap, prediction: MeasurementPrediction,
                    observations: Sequence[Feature], matching: Matching, step: Step
                    ) -> Matching:
        return matching

    def on_step_end(self, m: StochasticMap, step: Step, observations: Sequence[Feature],
                    matching: Matching, new_ids: list[int]) -> dict[str, Any] | None:
        return None


#: Step hooks by name: ``factory(experiment, **options) -> StepHooks``.
#: :mod:`navbook.management` registers ``"features"`` (feature management) and
#: :mod:`navbook.fej` ``"first-estimates"``; :mod:`navbook.sim` imports both.
MANAGERS: Registry[Callable[..., StepHooks]] = Registry("step hook")


def register_manager(name: str, factory: Callable[..., StepHooks], *,
                     replace: bool = False) -> None:
    """Make ``run_slam(..., manage=name)`` use ``factory(experiment)``'s hooks."""
    MANAGERS.register(name, factory, replace=replace)


def _manager(name: str) -> Callable[..., StepHooks]:
    try:
        return MANAGERS.get(name)
    except KeyError as e:
        raise ValueError(f"manage: {e.args[0]} (registered by navbook.management and "
                         "navbook.fej, which navbook.sim imports)") from None


def _resolve_hooks(manage: Any, jacobians: str, exp: Experiment) -> list[StepHooks]:
    hooks: list[StepHooks] = []
    if manage is None:
        flag = exp.params.extra.get("manage")
        manage = bool(flag) if flag is not None else None
    if manage is True:
        manage = "recommended"
    if isinstance(manage, StepHooks):
        hooks.append(manage)
    elif isinstance(manage, dict):
        hooks.append(_manager("features")(exp, **manage))
    elif isinstance(manage, str):
        hooks.append(_manager("features")(exp) if manage == "recommended"
                     else _manager(manage)(exp))
    elif manage not in (None, False):
        raise ValueError(f"manage must be None, a bool, a name, a dict of options or "
                         f"StepHooks, got {manage!r}")
    if jacobians == "first-estimates":
        hooks.insert(0, _manager("first-estimates")(exp))
    elif jacobians != "current":
        raise ValueError(f"jacobians must be 'current' or 'first-estimates', got "
                         f"{jacobians!r}")
    return hooks


# ---------------------------------------------------------------------------- modes
@dataclass(frozen=True)
class ModeComparison:
    """How far navbook's default (corrected odometry) run lands from the compat run.

    Attributes
    ----------
    experiment : str
    steps : int
        Steps run in both modes.
    features_compat, features_default : int
        Final feature counts.
    pairings_compat, pairings_default : int
        Accepted pairings over the run.
    steps_with_other_counts : int
        Steps whose (observations, pairings, new features) differ between the modes.
    robot_position : float
        Largest distance [m] between the updated robot positions of the two runs.
    robot_heading : float
        Largest heading difference [rad] of the updated robots.
    feature_differences : dict of str to float
        Largest difference of corresponding final features by name, as each feature type
        names them (:meth:`navbook.features.Feature.differences`): ``point_position``
        [m] for points, ``line_alpha`` [rad] and ``line_r`` [m] for lines; empty when
        the maps do not correspond feature by feature. ``point_position``, ``line_alpha``
        and ``line_r`` are also attributes (``None`` when absent).
    sd_ratio : float
        Largest ratio of final standard deviations, default over compat.
    """

    experiment: str
    steps: int
    features_compat: int
    features_default: int
    pairings_compat: int
    pairings_default: int
    steps_with_other_counts: int
    robot_position: float
    robot_heading: float
    feature_differences: dict[str, float]
    sd_ratio: float | None

    @property
    def point_position(self) -> float | None:
        """``feature_differences["point_position"]`` (None without points)."""
        return self.feature_differences.get("point_position")

    @property
    def line_alpha(self) -> float | None:
        """``feature_differences["line_alpha"]`` (None without lines)."""
        return self.feature_differences.get("line_alpha")

    @property
    def line_r(self) -> float | None:
        """``feature_differences["line_r"]`` (None without lines)."""
        return self.feature_differences.get("line_r")


def compare_modes(experiment: Experiment | str | os.PathLike[str], steps: int | None = None,
                  overrides: dict[str, Any] | None = None) -> ModeComparison:
    """Run an experiment in compatibility and in default mode and compare the results.

    The two modes differ in the odometry model (the original's three quirks,
    :class:`navbook.robots.Compat`) and, at the level of rounding, in the arithmetic of
    the update (:func:`estimate`: the original's ``C − K H C`` in compatibility mode, the
    symmetric Cholesky form by default). Feature differences are reported when both
    final maps hold the same feature types in the same order.

    Parameters
    ----------
    experiment : Experiment, str or path-like
        As for :func:`run_slam`.
    steps : int, optional
    overrides : dict, optional

    Returns
    -------
    ModeComparison
    """
    from navbook.geometry import diffangleunwrap

    a = run_slam(experiment, steps=steps, compat=True, overrides=overrides)
    b = run_slam(experiment, steps=steps, compat=False, overrides=overrides)
    ha, hb = a.history_array(), b.history_array()
    k = min(len(ha), len(hb))
    ha, hb = ha[:k], hb[:k]
    other = int(np.any(ha[:, 1:4] != hb[:, 1:4], axis=1).sum())
    dpos = float(np.hypot(*(ha[:, 4:6] - hb[:, 4:6]).T).max(initial=0.0))
    dth = float(np.abs(diffangleunwrap(ha[:, 6], hb[:, 6])).max(initial=0.0)) if k else 0.0
    ea, eb = list(a.map), list(b.map)
    diffs: dict[str, float] = {}
    sd = None
    if [e.kind for e in ea] == [e.kind for e in eb]:
        for e, f in zip(ea, eb, strict=True):
            for name, v in e.cls.differences(e.x, f.x).items():
                diffs[name] = max(diffs.get(name, v), v)
        if ea:
            sd = float(np.sqrt(np.diag(b.map.C)[3:] / np.diag(a.map.C)[3:]).max())
    name = getattr(a.experiment, "name", None) or str(experiment)
    return ModeComparison(name, k, len(ea), len(eb), a.n_pairings, b.n_pairings, other,
                          dpos, dth, diffs, sd)
