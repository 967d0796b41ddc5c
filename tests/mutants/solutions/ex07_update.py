"""An independent correct solution of exercise 7.

The update whitens the measurements with R's Cholesky factor and then processes them one
scalar at a time (exactly the stacked update, because each innovation is corrected for the
state change of the scalars processed before it), with the Joseph form.
"""

import numpy as np


def stack_measurements(pairs, z_obs, C_obs, z_pred, H_r, H_m, n):
    z_obs, C_obs = np.asarray(z_obs, float), np.asarray(C_obs, float)
    z_pred, H_r, H_m = np.asarray(z_pred, float), np.asarray(H_r, float), np.asarray(H_m, float)
    p = 2 * len(pairs)
    nu, R, H = np.zeros(p), np.zeros((p, p)), np.zeros((p, n))
    for b, (i, j) in enumerate(pairs):
        d = z_obs[i] - z_pred[j]
        d[0] = np.arctan2(np.sin(d[0]), np.cos(d[0]))
        rows = slice(2 * b, 2 * b + 2)
        nu[rows] = d
        R[rows, rows] = C_obs[i]
        sel = np.zeros((5, n))                 # picks [x_R; f_j] out of the state
        sel[:3, :3] = np.eye(3)
        sel[3:, 3 + 2 * j:5 + 2 * j] = np.eye(2)
        H[rows] = np.hstack([H_r[j], H_m[j]]) @ sel
    return nu, R, H


def stack_update(x, C, nu, R, H):
    x0 = np.array(x, dtype=float)
    xk, P = x0.copy(), np.array(C, dtype=float)
    L = np.linalg.cholesky(np.asarray(R, float))
    Hw = np.linalg.solve(L, np.asarray(H, float))
    vw = np.linalg.solve(L, np.asarray(nu, float))
    eye = np.eye(len(xk))
    for h, v in zip(Hw, vw, strict=True):
        ph = P @ h
        k = ph / (h @ ph + 1.0)
        xk = xk + k * (v - h @ (xk - x0))
        A = eye - np.outer(k, h)
        P = A @ P @ A.T + np.outer(k, k)
    return xk, P
