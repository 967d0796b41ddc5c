"""The first-estimates Jacobian EKF (FEJ-EKF): a remedy of EKF-SLAM's inconsistency.

Toolbox counterpart: none. Huang, Mourikis & Roumeliotis (2008) show that the standard
EKF-SLAM evaluates its Jacobians at estimates that change from step to step, so that the
linearised system has an observable subspace of dimension 4 instead of the true 3: the
filter gains spurious information about the global heading and becomes optimistic
(inconsistent), above all in heading. Their remedy keeps the unobservable subspace of the
nonlinear system by evaluating

- the process Jacobian ``F`` with the robot's *propagated* estimates of the two steps:
  ``F = [[1, 0, −(ŷ_{k+1|k} − ŷ_{k|k−1})], [0, 1, x̂_{k+1|k} − x̂_{k|k−1}], [0, 0, 1]]``
  instead of the updated ``x̂_{k|k}`` (for the differential-drive odometry the composed
  Jacobian of a step has exactly this form, with the updated pose);
- the measurement Jacobians ``H_r``, ``H_m`` of a feature at its *first* estimate (the
  state it was initialised with), the robot at its propagated estimate.

Innovations, the map's means and the integration of new features are unchanged. With
``run_slam(..., jacobians="first-estimates")`` (CLI ``navbook slam --fej``) the hooks of
:class:`FirstEstimates` do this inside :func:`navbook.slam.slam_step`. The process noise
``Q`` of the step is kept as the robot computed it: ``Q = C⁻ − F C Fᵀ``, then
``C⁻_fej = F_fej C F_fejᵀ + Q``.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from navbook.map import StochasticMap
from navbook.slam import StepHooks, register_manager

if TYPE_CHECKING:
    from collections.abc import Sequence

    from navbook.features import Feature
    from navbook.io import Experiment, Step
    from navbook.robots import Robot
    from navbook.slam import Matching, MeasurementPrediction

__all__ = ["FirstEstimates", "first_estimates", "predicted_covariance"]


def predicted_covariance(C: NDArray[np.float64], idx: NDArray[np.intp],
                         H_r: NDArray[np.float64], H_m: NDArray[np.float64]
                         ) -> NDArray[np.float64]:
    """``[H_r H_m] C_joint [H_r H_m]ᵀ`` of ``k`` features at once.

    Parameters
    ----------
    C : ndarray, shape (n, n)
        The map covariance (robot first).
    idx : ndarray of int, shape (k, d)
        State positions of the features.
    H_r : ndarray, shape (k, d, 3)
    H_m : ndarray, shape (k, d, d)

    Returns
    -------
    ndarray, shape (k, d, d)
    """
    C_rr = C[0:3, 0:3]
    C_rf = C[0:3][:, idx]                                   # (3, k, d)
    C_ff = C[idx[:, :, None], idx[:, None, :]]              # (k, d, d)
    S = np.einsum("kia,ab,kjb->kij", H_r, C_rr, H_r)
    cross = np.einsum("kia,akb,kjb->kij", H_r, C_rf, H_m)
    S += cross + np.swapaxes(cross, 1, 2)
    S += np.einsum("kia,kab,kjb->kij", H_m, C_ff, H_m)
    return S


class FirstEstimates(StepHooks):
    """The FEJ-EKF's hooks for one SLAM run (state: the first estimates).

    Attributes
    ----------
    first : dict of int to ndarray
        Each feature's first estimate ``(dim,)`` (world frame).
    prev_predicted : ndarray, shape (3,), or None
        The robot's propagated pose of the previous step.
    """

    def __init__(self) -> None:
        self.first: dict[int, NDArray[np.float64]] = {}
        self.prev_predicted: NDArray[np.float64] | None = None

    def on_prediction(self, m: StochasticMap, pred: Robot, F: NDArray[np.float64]
                      ) -> tuple[Robot, NDArray[np.float64]]:
        x_upd = m.x[0:3].copy()
        prev = self.prev_predicted if self.prev_predicted is not None else x_upd
        self.prev_predicted = np.array(pred.x, dtype=float)
        F = np.asarray(F, dtype=float)
        C0 = m.C[0:3, 0:3]
        Q = np.asarray(pred.C, dtype=float) - F @ C0 @ F.T
        Ff = F.copy()
        Ff[0, 2] -= x_upd[1] - prev[1]
        Ff[1, 2] += x_upd[0] - prev[0]
        Cf = Ff @ C0 @ Ff.T + Q
        return pred.copy(C=0.5 * (Cf + Cf.T)), Ff

    def on_measurements(self, m: StochasticMap, prediction: MeasurementPrediction
                        ) -> MeasurementPrediction:
        x, C = m.x, m.C
        groups = {}
        for cls, g in prediction.groups.items():
            ids = [prediction.ids[j] for j in g.features]
            X = x[g.idx]
            for r, fid in enumerate(ids):
                if fid not in self.first:
                    self.first[fid] = X[r].copy()
            X0 = np.array([self.first[fid] for fid in ids]).reshape(X.shape)
            _, Hr, Hm = cls.predict_many(X0, x[0:3])
            groups[cls] = dataclasses.replace(g, H_r=Hr, H_m=Hm,
                                              C=predicted_covariance(C, g.idx, Hr, Hm))
        return dataclasses.replace(prediction, groups=groups)

    def on_step_end(self, m: StochasticMap, step: Step, observations: Sequence[Feature],
                    matching: Matching, new_ids: list[int]) -> dict[str, Any] | None:
        for fid in new_ids:
            if fid in m:
                self.first[fid] = m.x[m.entity(fid).slice].copy()
        for fid in [f for f in self.first if f not in m]:   # removed (management)
            del self.first[fid]
        return None


def first_estimates(experiment: Experiment | None = None) -> FirstEstimates:
    """A :class:`FirstEstimates` for one run (the factory ``run_slam`` uses)."""
    return FirstEstimates()


register_manager("first-estimates", first_estimates)
