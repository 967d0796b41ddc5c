"""Exercise 6: map augmentation — a new point feature and its cross-covariances.

Write the two functions below with numpy only (you may use ``navbook.geometry``'s
compound and Jacobians, but not the features' ``integrate``, ``navbook.slam.integrate_new``
or the map's ``add``; the grader flags those). The statement is in ``ex06_augment.ipynb``;
check your work with ``navbook grade ex06_augment.py``.

The map state is ``x = [x_R; f_1; …; f_m]`` (robot pose first, then point features),
``C`` its full covariance. Manual: 2.5.3 integratenewobs, 2.7.6 pointfeature/integrate.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def integrate_point(p_R, C_p, x_R, C_R):
    """A point observed in the robot frame, in the world frame.

    Parameters
    ----------
    p_R : ndarray, shape (2,)
        The point in the robot frame, m.
    C_p : ndarray, shape (2, 2)
        Its covariance.
    x_R : ndarray, shape (3,)
        Robot pose in the world frame.
    C_R : ndarray, shape (3, 3)
        Its covariance.

    Returns
    -------
    p_W : ndarray, shape (2,)
        ``x_R ⊕ p_R``.
    C_W : ndarray, shape (2, 2)
        Its covariance (robot and observation uncertainty).
    G_r : ndarray, shape (2, 3)
        ``∂p_W/∂x_R``.

    The values are returned as a tuple: ``return p_W, C_W, G_r`` (not a list).
    """
    raise NotImplementedError


def augment(x, C, p_R, C_p):
    """Add a new point feature, observed at ``p_R`` in the robot frame, to the map.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Map state, robot pose ``x[0:3]`` first.
    C : ndarray, shape (n, n)
        Map covariance.
    p_R, C_p : ndarray, shapes (2,) and (2, 2)
        The observation.

    Returns
    -------
    x_new : ndarray, shape (n + 2,)
    C_new : ndarray, shape (n + 2, n + 2)
        With the new feature's cross-covariances with the robot *and* every feature.

    The values are returned as a tuple: ``return x_new, C_new`` (not a list).
    """
    raise NotImplementedError
