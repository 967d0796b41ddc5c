"""Wrong covariance term: U = diag(k_l s_l, k_r s_r) without the absolute value."""
import numpy as np

MUTANT = {"function": "odometry_covariance", "expect": "|s|"}


def odometry_covariance(x, C, s_l, s_r, b, kl, kr):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    c, s = np.cos(phi), np.sin(phi)
    F = np.array([[1, 0, -ds * s], [0, 1, ds * c], [0, 0, 1.0]])
    G = np.array([[c / 2 + ds * s / (2 * b), c / 2 - ds * s / (2 * b)],
                  [s / 2 - ds * c / (2 * b), s / 2 + ds * c / (2 * b)],
                  [-1 / b, 1 / b]])
    return F @ C @ F.T + G @ np.diag([kl * s_l, kr * s_r]) @ G.T
