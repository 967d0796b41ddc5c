"""An independent correct solution of exercise 6 (functions do not call each other)."""

import numpy as np


def integrate_point(p_R, C_p, x_R, C_R):
    c, s = np.cos(x_R[2]), np.sin(x_R[2])
    R = np.array([[c, -s], [s, c]])
    q = R @ p_R
    G_r = np.array([[1.0, 0.0, -q[1]], [0.0, 1.0, q[0]]])
    return q + x_R[:2], G_r @ C_R @ G_r.T + R @ C_p @ R.T, G_r


def augment(x, C, p_R, C_p):
    n = len(x)
    c, s = np.cos(x[2]), np.sin(x[2])
    R = np.array([[c, -s], [s, c]])
    q = R @ p_R
    G = np.zeros((2, n))                  # ∂p_W/∂x over the whole state
    G[:, :3] = [[1.0, 0.0, -q[1]], [0.0, 1.0, q[0]]]
    J = np.hstack([G, R])                 # ∂[p_W]/∂[x; p_R]
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = C
    big[n:, n:] = C_p
    A = np.vstack([np.hstack([np.eye(n), np.zeros((n, 2))]), J])
    return np.concatenate([x, q + x[:2]]), A @ big @ A.T
