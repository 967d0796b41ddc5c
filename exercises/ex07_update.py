"""Exercise 7: the stacked EKF update of the map.

Write the two functions below with numpy only (you may use ``navbook.geometry``, e.g.
``diffangleunwrap``, but not ``navbook.slam.estimate`` or filterpy's Kalman filters; the
grader flags those). The statement is in ``ex07_update.ipynb``; check your work with
``navbook grade ex07_update.py``.

The map state is ``x = [x_R; f_1; …; f_m]``: the robot pose ``(x, y, θ)`` first, then ``m``
line features ``f_j = (α_j, r_j)``, so feature ``j`` (0-based) sits at ``x[3+2j : 5+2j]``;
``C`` is its full covariance. Manual: 2.5.1 estimatemap; spec §8 step 5.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def stack_measurements(pairs, z_obs, C_obs, z_pred, H_r, H_m, n):
    """The stacked innovation, observation covariance and measurement Jacobian.

    Parameters
    ----------
    pairs : list of (int, int)
        The accepted pairings ``(i, j)``: observation ``i`` is feature ``j`` of the map
        (both 0-based). Stack them in this order.
    z_obs : ndarray, shape (k, 2)
        The observed lines ``(α, r)`` in the robot frame (rad, m), α in ``[−π, π)``.
    C_obs : ndarray, shape (k, 2, 2)
        Their covariances.
    z_pred : ndarray, shape (m, 2)
        Every map feature predicted into the robot frame, α in ``[0, 2π)``.
    H_r : ndarray, shape (m, 2, 3)
        ``∂z_pred[j]/∂x_R`` for every feature.
    H_m : ndarray, shape (m, 2, 2)
        ``∂z_pred[j]/∂f_j`` for every feature.
    n : int
        Size of the map state, ``3 + 2m``.

    Returns
    -------
    nu : ndarray, shape (p,)
        ``p = 2 len(pairs)``; block ``b`` is ``z_obs[i] − z_pred[j]`` of pair ``b``, with the
        α difference unwrapped into ``[−π, π]``.
    R : ndarray, shape (p, p)
        Block-diagonal, block ``b`` the covariance of pair ``b``'s observation.
    H : ndarray, shape (p, n)
        Row block ``b``: ``H_r[j]`` at the robot's columns, ``H_m[j]`` at feature ``j``'s
        columns, zeros elsewhere.

    The values are returned as a tuple: ``return nu, R, H`` (not a list).
    """
    raise NotImplementedError


def stack_update(x, C, nu, R, H):
    """The extended Kalman filter update with stacked measurements.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Map state.
    C : ndarray, shape (n, n)
        Its covariance.
    nu : ndarray, shape (p,)
        Stacked innovation.
    R : ndarray, shape (p, p)
        Its observation covariance (symmetric positive definite).
    H : ndarray, shape (p, n)
        Stacked measurement Jacobian.

    Returns
    -------
    x_new : ndarray, shape (n,)
        ``x + K ν`` with ``K = C Hᵀ S⁻¹`` and ``S = H C Hᵀ + R`` (no angle re-wrapped,
        like the original).
    C_new : ndarray, shape (n, n)
        ``C − K H C``.

    The values are returned as a tuple: ``return x_new, C_new`` (not a list).
    """
    raise NotImplementedError
