"""The new feature added with zero cross-covariances."""
import numpy as np

MUTANT = {"function": "augment", "expect": "cross-covariances are missing"}


def augment(x, C, p_R, C_p):
    n = len(x)
    c, s = np.cos(x[2]), np.sin(x[2])
    R = np.array([[c, -s], [s, c]])
    q = R @ p_R
    G = np.array([[1.0, 0.0, -q[1]], [0.0, 1.0, q[0]]])
    Cn = np.zeros((n + 2, n + 2))
    Cn[:n, :n] = C
    Cn[n:, n:] = G @ C[:3, :3] @ G.T + R @ C_p @ R.T
    return np.concatenate([x, q + x[:2]]), Cn
