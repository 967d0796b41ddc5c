"""F_x transposed."""
import numpy as np

MUTANT = {"function": "odometry_jacobians", "expect": "transposed"}


def odometry_jacobians(x, s_l, s_r, b):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    c, s = np.cos(phi), np.sin(phi)
    F_x = np.array([[1, 0, -ds * s], [0, 1, ds * c], [0, 0, 1.0]])
    F_u = np.array([[c / 2 + ds * s / (2 * b), c / 2 - ds * s / (2 * b)],
                    [s / 2 - ds * c / (2 * b), s / 2 + ds * c / (2 * b)],
                    [-1 / b, 1 / b]])
    return F_x.T, F_u
