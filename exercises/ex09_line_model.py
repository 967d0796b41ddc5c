"""Exercise 9: the (α, r)-line measurement model in the robot frame, and its Jacobians.

Write the three functions below with numpy only (you may use ``navbook.geometry``, e.g.
``setangletorange``, but not ``navbook.features.ArLineFeature.predict``; the grader flags
that). The statement is in ``ex09_line_model.ipynb``; check your work with
``navbook grade ex09_line_model.py`` or the notebook's last cell.

A map line ``x_f = (α_W, r_W)`` is ``x cos α_W + y sin α_W = r_W`` in the world frame; the
robot is at ``x_r = (x, y, θ)`` (m, m, rad). Manual (the toolbox's user's guide): 2.8.8
arlinefeature/predict, 2.5.5 predictmeasurements.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def line_to_robot(x_f, x_r):
    """The map line seen from the robot: the measurement model ``z = h(x_r, x_f)``.

    Parameters
    ----------
    x_f : ndarray, shape (2,)
        The line ``(α_W, r_W)`` in the world frame (rad, m); α_W in any range.
    x_r : ndarray, shape (3,)
        The robot pose ``(x, y, θ)`` (m, m, rad); θ in any range.

    Returns
    -------
    z : ndarray, shape (2,)
        ``(α_R, r_R)``: ``α_R = α_W − θ`` wrapped into ``[0, 2π)``,
        ``r_R = r_W − x cos α_W − y sin α_W``. When the robot is beyond the line,
        ``r_R < 0``: keep it so (do not flip the line to ``(α_R + π, −r_R)``).
    """
    raise NotImplementedError


def line_jacobians(x_f, x_r):
    """The Jacobians of :func:`line_to_robot`.

    Parameters
    ----------
    x_f : ndarray, shape (2,)
        The line ``(α_W, r_W)`` (rad, m).
    x_r : ndarray, shape (3,)
        The robot pose ``(x, y, θ)`` (m, m, rad).

    Returns
    -------
    H_r : ndarray, shape (2, 3)
        ``∂z/∂x_r``: rows ``(α_R, r_R)``, columns ``(x, y, θ)``.
    H_m : ndarray, shape (2, 2)
        ``∂z/∂x_f``: rows ``(α_R, r_R)``, columns ``(α_W, r_W)``.
    """
    raise NotImplementedError


def predicted_line_covariance(x_f, C_f, x_r, C_r):
    """First-order covariance of the predicted measurement, robot and line independent.

    Parameters
    ----------
    x_f : ndarray, shape (2,)
        The map line ``(α_W, r_W)``.
    C_f : ndarray, shape (2, 2)
        Its covariance (the map's).
    x_r : ndarray, shape (3,)
        The robot pose.
    C_r : ndarray, shape (3, 3)
        Its covariance.

    Returns
    -------
    C : ndarray, shape (2, 2)
        ``H_r C_r H_rᵀ + H_m C_f H_mᵀ``.
    """
    raise NotImplementedError
