"""Reference solution of exercise 6: navbook's own functions (graded with allow_navbook)."""

import numpy as np

from navbook.features import PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import integrate_new


def integrate_point(p_R, C_p, x_R, C_R):
    return PointFeature.integrate(p_R, C_p, x_R, C_R)


def augment(x, C, p_R, C_p):
    M = StochasticMap()
    M.add(DiffDriveRobot("r", x[:3], C[:3, :3]))
    for f in range((len(x) - 3) // 2):
        s = slice(3 + 2 * f, 5 + 2 * f)
        M.add(PointFeature(f + 1, x[s], C[s, s]))
    M.set_state(x, C)
    integrate_new(M, [PointFeature(None, p_R, C_p)], [0])
    return np.array(M.x), np.array(M.C)
