"""Wrong covariance: the input noise F_u U F_uᵀ is forgotten."""
import numpy as np

MUTANT = {"function": "odometry_covariance", "expect": "input noise"}


def odometry_covariance(x, C, s_l, s_r, b, kl, kr):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    F = np.array([[1, 0, -ds * np.sin(phi)], [0, 1, ds * np.cos(phi)], [0, 0, 1.0]])
    return F @ C @ F.T
