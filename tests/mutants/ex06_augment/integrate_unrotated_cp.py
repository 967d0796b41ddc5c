"""Wrong covariance term: C_p added without rotating it into the world frame."""
import numpy as np

MUTANT = {"function": "integrate_point", "expect": "must be rotated"}


def integrate_point(p_R, C_p, x_R, C_R):
    c, s = np.cos(x_R[2]), np.sin(x_R[2])
    R = np.array([[c, -s], [s, c]])
    q = R @ p_R
    G_r = np.array([[1.0, 0.0, -q[1]], [0.0, 1.0, q[0]]])
    return q + x_R[:2], G_r @ C_R @ G_r.T + C_p, G_r
