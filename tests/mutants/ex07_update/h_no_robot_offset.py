"""Feature j's columns taken as 2j:2j+2, forgetting the robot's three columns before it."""
import numpy as np

MUTANT = {"function": "stack_measurements", "expect": "robot's three columns come first"}


def stack_measurements(pairs, z_obs, C_obs, z_pred, H_r, H_m, n):
    p = 2 * len(pairs)
    nu, R, H = np.zeros(p), np.zeros((p, p)), np.zeros((p, n))
    for b, (i, j) in enumerate(pairs):
        r = slice(2 * b, 2 * b + 2)
        d = z_obs[i] - z_pred[j]
        d[0] = (d[0] + np.pi) % (2 * np.pi) - np.pi
        nu[r] = d
        R[r, r] = C_obs[i]
        H[r, 0:3] = H_r[j]
        H[r, 2 * j:2 * j + 2] = H_m[j]
    return nu, R, H
