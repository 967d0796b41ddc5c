"""Sign error in the last column of G_r (C_W computed with the right one)."""
import numpy as np

MUTANT = {"function": "integrate_point", "expect": "sign error in the last column"}


def integrate_point(p_R, C_p, x_R, C_R):
    c, s = np.cos(x_R[2]), np.sin(x_R[2])
    R = np.array([[c, -s], [s, c]])
    q = R @ p_R
    G_r = np.array([[1.0, 0.0, -q[1]], [0.0, 1.0, q[0]]])
    C_W = G_r @ C_R @ G_r.T + R @ C_p @ R.T
    return q + x_R[:2], C_W, G_r * np.array([1.0, 1.0, -1.0])
