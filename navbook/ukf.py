"""UKF localization: the unscented Kalman filter on navbook's odometry and feature models.

The state is the robot pose ``(3,)`` against a fixed map, as in
:mod:`navbook.localization` (the EKF); only the two Gaussian approximations differ. Each
step:

1. **predict**: the scaled sigma points ``χ_i`` of ``N(x, C)`` (:func:`navbook.stats.
   sigma_points`, van der Merwe's, filterpy's order) are each moved by the robot's own
   odometry, ``f(χ_i)`` = the robot type's ``predict_step`` from ``χ_i`` over the step's
   encoder readings (no linearisation of the motion); the odometry error enters as the
   additive ``Q`` = the covariance that ``predict_step`` gives from the mean pose with
   ``C = 0`` (the Chong–Kleeman model summed over the step's increments). Mean and
   covariance by the unscented transform, with a circular mean for ``θ`` and wrapped
   residuals (:func:`pose_mean`, :func:`pose_residual`);
2. **gate**: the EKF's linearised prediction at the UKF's prior and its NNSF
   (:func:`navbook.localization.predict_against_map`, :func:`navbook.slam.match_nnsf`),
   so the UKF sees exactly the pairings the EKF would see with the same prior — a stated
   choice: the association is not what is compared;
3. **update**: sigma points redrawn from the prior (as filterpy does), each passed
   through the matched features' measurement models ``Cls.predict``; the stacked mean
   is angle-aware (:func:`measurement_mean`: ``ẑ = Z_0 + Σ W_i ν(Z_i, Z_0)`` with each
   class's own ``innovation``), ``S = Σ W_c ν νᵀ + R``, ``C_xz = Σ W_c Δx νᵀ``,
   ``K = C_xz S⁻¹``, ``x ← x + K ν(z, ẑ)``, ``C ← C − K S Kᵀ`` (symmetrised). ``R`` is the
   observations' covariance plus the map's, ``H_m C_ff H_mᵀ`` at the prior mean (the
   EKF's term; the map is fixed and independent of the robot).

``tests/test_ukf.py`` runs filterpy's ``UnscentedKalmanFilter`` with
``MerweScaledSigmaPoints`` on the same functions over whole runs (points and lines).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navbook.features import Feature
from navbook.geometry import circular_mean, diffangleunwrap, setangletorange
from navbook.localization import (
    LocalizationStep,
    predict_against_map,
    register_localizer,
)
from navbook.robots import Compat, Robot, odometry_readings, odometry_sensor
from navbook.slam import (
    Innovation,
    MeasurementPrediction,
    Pairing,
    match_nnsf,
    observe,
)
from navbook.stats import merwe_weights, sigma_points, unscented_transform

if TYPE_CHECKING:
    from navbook.io import Experiment, Step
    from navbook.map import StochasticMap

__all__ = [
    "UkfSettings",
    "pose_residual",
    "pose_mean",
    "ukf_predict",
    "MeasurementModel",
    "measurement_model",
    "ukf_update",
    "ukf_localization_step",
]


@dataclass(frozen=True)
class UkfSettings:
    """The sigma-point parameters (van der Merwe's scaled points).

    Attributes
    ----------
    alpha : float
        Spread of the points, ``0 < α <= 1``; 1 (default) puts them at ``±√(n + κ)``
        standard deviations, where the odometry's and the lines' non-linearity shows.
    beta : float
        2 for a Gaussian prior.
    kappa : float
        Secondary scaling (0).
    """

    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0

    def weights(self, n: int = 3) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return merwe_weights(n, self.alpha, self.beta, self.kappa)


def pose_residual(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """``a − b`` of poses with the heading difference unwrapped into ``[−π, π]``.

    Parameters
    ----------
    a : array_like, shape (3,) or (k, 3)
    b : array_like, shape (3,)

    Returns
    -------
    ndarray, shape of ``a``
    """
    A = np.asarray(a, dtype=float)
    B = np.asarray(b, dtype=float)
    d = A - B
    d[..., 2] = diffangleunwrap(A[..., 2], np.broadcast_to(B[..., 2], A[..., 2].shape))
    return d


def pose_mean(X: ArrayLike, w: ArrayLike) -> NDArray[np.float64]:
    """Weighted mean of sigma-point poses ``(k, 3)``: ``x``, ``y`` linear, ``θ`` by
    :func:`navbook.geometry.circular_mean` about the first (central) point, folded into
    ``[0, 2π)``."""
    Xa = np.asarray(X, dtype=float)
    wa = np.asarray(w, dtype=float)
    out = wa @ Xa
    out[2] = setangletorange(circular_mean(Xa[:, 2], wa, about=float(Xa[0, 2])))
    return out


def state_add(x: ArrayLike, dx: ArrayLike) -> NDArray[np.float64]:
    """``x + dx`` with the heading folded into ``[0, 2π)``."""
    out = np.asarray(x, dtype=float) + np.asarray(dx, dtype=float)
    out[2] = setangletorange(float(out[2]))
    return out


def _moved(robot: Robot, x: NDArray[np.float64], readings: Any, sensor: Any,
           compat: Compat) -> NDArray[np.float64]:
    r, _, _ = robot.copy(x=x, C=np.zeros((3, 3))).predict_step(readings, sensor, compat=compat)
    return r.x


def ukf_predict(robot: Robot, readings: Any, sensor: Any, *, compat: bool | Compat = False,
                settings: UkfSettings = UkfSettings()) -> Robot:
    """The unscented prediction of the pose over one step (step 1 of the module docstring).

    Parameters
    ----------
    robot : Robot
        Pose ``x (3,)`` and covariance ``C (3, 3)`` before the step (with a ``copy``).
    readings, sensor, compat
        As for :meth:`navbook.robots.Robot.predict_step`.
    settings : UkfSettings

    Returns
    -------
    Robot
        A copy with the predicted mean and covariance.
    """
    q = Compat.resolve(compat)
    Wm, Wc = settings.weights(3)
    X = sigma_points(robot.x, robot.C, settings.alpha, settings.kappa)
    Y = np.array([_moved(robot, s, readings, sensor, q) for s in X])
    Q = robot.copy(C=np.zeros((3, 3))).predict_step(readings, sensor, compat=q)[0].C
    x, C = unscented_transform(Y, Wm, Wc, Q, mean_fn=pose_mean, residual_fn=pose_residual)
    return robot.copy(x=x, C=0.5 * (C + C.T))


@dataclass
class MeasurementModel:
    """The stacked measurement function of one update: ``h(x_r)`` over the matched map
    features, its residual and its angle-aware mean.

    Attributes
    ----------
    z : ndarray, shape (p,)
        The stacked observations.
    R : ndarray, shape (p, p)
        Their covariance plus the map's ``H_m C_ff H_mᵀ`` (at the prior mean).
    blocks : list of (slice, type)
        Rows and feature class of each pairing.
    features : list of ndarray
        The matched map features' states, ``(dim,)`` each.
    """

    z: NDArray[np.float64]
    R: NDArray[np.float64]
    blocks: list[tuple[slice, type[Feature]]]
    features: list[NDArray[np.float64]]

    def h(self, x_r: ArrayLike) -> NDArray[np.float64]:
        """The matched features predicted from pose ``x_r (3,)``: ``(p,)``."""
        return np.concatenate([cls.predict(xf, x_r)[0]
                               for (_, cls), xf in zip(self.blocks, self.features, strict=True)])

    def residual(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """``a − b`` per block with its class's ``innovation``; ``a (…, p)``, ``b (p,)``."""
        A = np.asarray(a, dtype=float)
        B = np.asarray(b, dtype=float)
        out = np.empty(np.broadcast_shapes(A.shape, B.shape))
        for sl, cls in self.blocks:
            out[..., sl] = cls.innovation(A[..., sl], B[sl])
        return out

    def mean(self, Z: ArrayLike, w: ArrayLike) -> NDArray[np.float64]:
        """``Z_0 + Σ W_i ν(Z_i, Z_0)``: the weighted mean, angle-aware through the
        classes' innovations (:func:`navbook.geometry.circular_mean`'s ``about`` rule)."""
        Za = np.asarray(Z, dtype=float)
        return Za[0] + np.asarray(w, dtype=float) @ self.residual(Za, Za[0])


def measurement_model(lmap: StochasticMap, prediction: MeasurementPrediction,
                      observations: Sequence[Feature], pairings: Sequence[Pairing]
                      ) -> MeasurementModel:
    """The :class:`MeasurementModel` of the accepted ``pairings``."""
    from navbook.slam import _stack

    _, R, Hc, cols, _ = _stack(lmap, prediction, observations, pairings)
    Hm, fc = Hc[:, 3:], cols[3:]
    R = R + Hm @ lmap.C[np.ix_(fc, fc)] @ Hm.T
    blocks, feats, zs = [], [], []
    row = 0
    for pr in pairings:
        obs = observations[pr.observation]
        cls = type(obs)
        blocks.append((slice(row, row + cls.dim), cls))
        feats.append(lmap.x[prediction.feature(pr.feature).idx].copy())
        zs.append(obs.x)
        row += cls.dim
    return MeasurementModel(np.concatenate(zs), 0.5 * (R + R.T), blocks, feats)


def ukf_update(robot: Robot, model: MeasurementModel, pairings: Sequence[Pairing], *,
               settings: UkfSettings = UkfSettings()) -> tuple[Robot, Innovation]:
    """The unscented update of the pose (step 3 of the module docstring).

    Parameters
    ----------
    robot : Robot
        The prior (from :func:`ukf_predict`).
    model : MeasurementModel
        From :func:`measurement_model`.
    pairings : sequence of Pairing
    settings : UkfSettings

    Returns
    -------
    robot : Robot
        A copy with the posterior mean and covariance.
    innovation : Innovation
        ``ν = z ⊖ ẑ`` and ``S`` (for NIS).
    """
    import scipy.linalg

    Wm, Wc = settings.weights(3)
    X = sigma_points(robot.x, robot.C, settings.alpha, settings.kappa)
    Z = np.array([model.h(s) for s in X])
    zhat, S = unscented_transform(Z, Wm, Wc, model.R, mean_fn=model.mean,
                                  residual_fn=model.residual)
    dX = pose_residual(X, robot.x)
    dZ = model.residual(Z, zhat)
    Pxz = (dX * Wc[:, None]).T @ dZ
    S = 0.5 * (S + S.T)
    K = scipy.linalg.solve(S, Pxz.T, assume_a="sym").T
    nu = model.residual(model.z, zhat)
    x = state_add(robot.x, K @ nu)
    C = robot.C - K @ S @ K.T
    innov = Innovation(nu, S, list(pairings), [sl.stop - sl.start for sl, _ in model.blocks])
    return robot.copy(x=x, C=0.5 * (C + C.T)), innov


def ukf_localization_step(lmap: StochasticMap, experiment: Experiment, step: Step, *,
                          compat: bool | Compat = False,
                          settings: UkfSettings = UkfSettings()) -> LocalizationStep:
    """One UKF localization step on the working map ``lmap`` (module docstring); the
    counterpart of :func:`navbook.localization.localization_step`."""
    from navbook.slam import _step_time

    sid = odometry_sensor(experiment)
    readings = odometry_readings(step, sid)
    pred = ukf_predict(lmap.robot, readings, experiment.sensors[sid], compat=compat,
                       settings=settings)
    t = _step_time(step, experiment)
    pred.time = lmap.time = t
    prediction = predict_against_map(lmap, pred)
    predicted = (pred.x.copy(), pred.C.copy())
    local = observe(experiment, step)
    matching = match_nnsf(prediction, local, experiment.params.alpha)
    if matching.pairings:
        model = measurement_model(lmap, prediction, local, matching.pairings)
        post, innov = ukf_update(pred, model, matching.pairings, settings=settings)
        lmap.set_robot(post)
    else:
        innov = Innovation(np.zeros(0), np.zeros((0, 0)), [], [])
    r = lmap.robot
    return LocalizationStep(step.k, t, len(readings), predicted, (r.x.copy(), r.C.copy()),
                            local, matching, innov)


def _factory(experiment: Experiment, lmap: StochasticMap, *, compat: Compat,
             rng: np.random.Generator | None = None, alpha: float = 1.0, beta: float = 2.0,
             kappa: float = 0.0) -> Any:
    settings = UkfSettings(float(alpha), float(beta), float(kappa))
    settings.weights(3)                      # checks the values before the run

    def step(lm: StochasticMap, exp: Experiment, s: Step) -> LocalizationStep:
        return ukf_localization_step(lm, exp, s, compat=compat, settings=settings)

    return step


register_localizer("ukf", _factory)
