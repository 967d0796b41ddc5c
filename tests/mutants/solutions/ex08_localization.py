"""Independent solution of exercise 8: S block by block, the gain by a Cholesky solve."""

import numpy as np
from scipy.linalg import cho_factor, cho_solve


def innovation_covariance(pairs, C_r, C_map, C_obs, H_r, H_m):
    b = len(pairs)
    S = np.zeros((2 * b, 2 * b))
    for a, (ia, ja) in enumerate(pairs):
        for c, (_, jc) in enumerate(pairs):
            blk = H_r[ja] @ C_r @ H_r[jc].T
            blk = blk + H_m[ja] @ C_map[2 * ja:2 * ja + 2, 2 * jc:2 * jc + 2] @ H_m[jc].T
            if a == c:
                blk = blk + C_obs[ia]
            S[2 * a:2 * a + 2, 2 * c:2 * c + 2] = blk
    return S


def pose_update(x_r, C_r, nu, S, H):
    x_r, C_r, H = np.asarray(x_r, float), np.asarray(C_r, float), np.asarray(H, float)
    f = cho_factor(np.asarray(S, float))
    HC = H @ C_r                          # (p, 3)
    x_new = x_r + HC.T @ cho_solve(f, np.asarray(nu, float))
    C_new = C_r - HC.T @ cho_solve(f, HC)
    return x_new, 0.5 * (C_new + C_new.T)
