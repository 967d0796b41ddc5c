"""Exercise 8: the EKF localization update against a known map.

Write the two functions below with numpy only (you may use ``navbook.geometry``, but not
``navbook.localization.update_pose``, ``navbook.slam.innovation`` or filterpy's Kalman
filters; the grader flags those). The statement is in ``ex08_localization.ipynb``; check
your work with ``navbook grade ex08_localization.py`` or the notebook's last cell.

In localization the state is the robot pose ``x_r = (x, y, θ)`` alone, with covariance
``C_r``; the map of ``m`` (α, r) lines is known, with covariance ``C_map`` ``(2m, 2m)``
(line ``j``, 0-based, at rows and columns ``2j : 2j+2``), and is never updated. The
original toolbox's manual lists localization as not yet implemented; navbook's is
``navbook.localization``.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def innovation_covariance(pairs, C_r, C_map, C_obs, H_r, H_m):
    """The covariance ``S`` of the stacked innovation of a localization update.

    Parameters
    ----------
    pairs : list of (int, int)
        The accepted pairings ``(i, j)``: observation ``i`` is map line ``j`` (both
        0-based). Stack them in this order.
    C_r : ndarray, shape (3, 3)
        Covariance of the (predicted) robot pose.
    C_map : ndarray, shape (2m, 2m)
        Covariance of the map's lines, cross-covariances between lines included.
    C_obs : ndarray, shape (k, 2, 2)
        Covariances of the observed lines.
    H_r : ndarray, shape (m, 2, 3)
        ``∂z_pred[j]/∂x_r`` for every map line.
    H_m : ndarray, shape (m, 2, 2)
        ``∂z_pred[j]/∂f_j`` for every map line.

    Returns
    -------
    S : ndarray, shape (p, p)
        ``p = 2 len(pairs)``: ``H C Hᵀ + R`` over the pose and the matched lines, i.e.
        block ``(a, b)`` is ``H_r[j_a] C_r H_r[j_b]ᵀ + H_m[j_a] C_map[j_a, j_b] H_m[j_b]ᵀ``,
        plus ``C_obs[i_a]`` when ``a = b`` (the robot and the map independent).
    """
    raise NotImplementedError


def pose_update(x_r, C_r, nu, S, H):
    """The EKF update of the pose alone.

    Parameters
    ----------
    x_r : ndarray, shape (3,)
        Predicted pose.
    C_r : ndarray, shape (3, 3)
        Its covariance.
    nu : ndarray, shape (p,)
        Stacked innovation (observed − predicted).
    S : ndarray, shape (p, p)
        Its covariance (from :func:`innovation_covariance`).
    H : ndarray, shape (p, 3)
        The stacked ``H_r`` of the pairings: ``∂ν/∂x_r``.

    Returns
    -------
    x_new : ndarray, shape (3,)
        ``x_r + K ν`` with ``K = C_r Hᵀ S⁻¹`` (θ need not be re-wrapped).
    C_new : ndarray, shape (3, 3)
        ``C_r − K H C_r``.
    """
    raise NotImplementedError
