"""The α difference taken as is, not unwrapped into [−π, π]."""
import numpy as np

MUTANT = {"function": "stack_measurements", "expect": "missing angle wrap"}


def stack_measurements(pairs, z_obs, C_obs, z_pred, H_r, H_m, n):
    p = 2 * len(pairs)
    nu, R, H = np.zeros(p), np.zeros((p, p)), np.zeros((p, n))
    for b, (i, j) in enumerate(pairs):
        r = slice(2 * b, 2 * b + 2)
        nu[r] = z_obs[i] - z_pred[j]
        R[r, r] = C_obs[i]
        H[r, 0:3] = H_r[j]
        H[r, 3 + 2 * j:5 + 2 * j] = H_m[j]
    return nu, R, H
