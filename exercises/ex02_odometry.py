"""Exercise 2: one odometry step of a differential-drive robot, with its covariance.

Write the three functions below with numpy only (do not call navbook.robots; the grader
flags that). The statement is in ``ex02_odometry.ipynb``; check your work with
``navbook grade ex02_odometry.py`` or the notebook's last cell.

Wheel displacements ``s_l = Δφ_l r_l`` and ``s_r = Δφ_r r_r`` are signed, in metres;
``b`` is the wheelbase. Manual: 2.11.5 robotdd/predict (Chong & Kleeman's model).
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def odometry_mean(x, s_l, s_r, b):
    """Pose after one increment of the wheels.

    Parameters
    ----------
    x : ndarray, shape (3,)
        Pose ``(x, y, θ)`` before the increment, m and rad.
    s_l, s_r : float
        Signed left and right wheel displacements, m.
    b : float
        Wheelbase, m.

    Returns
    -------
    ndarray, shape (3,)
        The new pose; its orientation folded once into ``[0, 2π)``.
    """
    raise NotImplementedError


def odometry_jacobians(x, s_l, s_r, b):
    """Jacobians of :func:`odometry_mean`.

    Returns
    -------
    F_x : ndarray, shape (3, 3)
        Derivative of the new pose by the old pose.
    F_u : ndarray, shape (3, 2)
        Derivative of the new pose by ``(s_l, s_r)``.

    The values are returned as a tuple: ``return F_x, F_u`` (not a list).
    """
    raise NotImplementedError


def odometry_covariance(x, C, s_l, s_r, b, kl, kr):
    """Covariance of the new pose: ``F_x C F_xᵀ + F_u U F_uᵀ``, ``U = diag(k_l|s_l|, k_r|s_r|)``.

    Parameters
    ----------
    x : ndarray, shape (3,)
        Pose before the increment.
    C : ndarray, shape (3, 3)
        Its covariance.
    s_l, s_r, b : float
        As in :func:`odometry_mean`.
    kl, kr : float
        Error growth coefficients of the wheels, 1/m (variance per metre travelled).

    Returns
    -------
    ndarray, shape (3, 3)
    """
    raise NotImplementedError
