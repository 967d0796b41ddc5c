"""The original toolbox's quirk: cross terms (x,θ), (y,θ) of the input noise negated."""
import numpy as np

MUTANT = {"function": "odometry_covariance", "expect": "wrong sign"}


def odometry_covariance(x, C, s_l, s_r, b, kl, kr):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    c, s = np.cos(phi), np.sin(phi)
    F = np.array([[1, 0, -ds * s], [0, 1, ds * c], [0, 0, 1.0]])
    G = np.array([[c / 2 + ds * s / (2 * b), c / 2 - ds * s / (2 * b)],
                  [s / 2 - ds * c / (2 * b), s / 2 + ds * c / (2 * b)],
                  [1 / b, -1 / b]])
    return F @ C @ F.T + G @ np.diag([kl * abs(s_l), kr * abs(s_r)]) @ G.T
