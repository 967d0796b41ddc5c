"""Reference solution of exercise 2: navbook's own functions (graded with allow_navbook)."""

import numpy as np

from navbook.robots import DiffDriveRobot, odometry_step
from navbook.robots import odometry_jacobians as _jac


def odometry_mean(x, s_l, s_r, b):
    return odometry_step(x, s_l, s_r, b)


def odometry_jacobians(x, s_l, s_r, b):
    return _jac(x, s_l, s_r, b)


def odometry_covariance(x, C, s_l, s_r, b, kl, kr):
    r = DiffDriveRobot("r", x, C, rl=1.0, rr=1.0, b=b)
    return r.predict(np.array([[0.0, 0.0], [s_l, s_r]]), kl, kr)[0].C
