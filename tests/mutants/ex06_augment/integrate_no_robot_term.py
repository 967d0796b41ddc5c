"""Wrong covariance term: the robot's uncertainty is not propagated into C_W."""
import numpy as np

MUTANT = {"function": "integrate_point", "expect": "robot's uncertainty"}


def integrate_point(p_R, C_p, x_R, C_R):
    c, s = np.cos(x_R[2]), np.sin(x_R[2])
    R = np.array([[c, -s], [s, c]])
    q = R @ p_R
    G_r = np.array([[1.0, 0.0, -q[1]], [0.0, 1.0, q[0]]])
    return q + x_R[:2], R @ C_p @ R.T, G_r
