"""R built from the observations' variances only (their α–r correlation dropped)."""
import numpy as np

MUTANT = {"function": "stack_measurements", "expect": "off-diagonal entries"}


def stack_measurements(pairs, z_obs, C_obs, z_pred, H_r, H_m, n):
    p = 2 * len(pairs)
    nu, H = np.zeros(p), np.zeros((p, n))
    var = []
    for b, (i, j) in enumerate(pairs):
        r = slice(2 * b, 2 * b + 2)
        d = z_obs[i] - z_pred[j]
        d[0] = (d[0] + np.pi) % (2 * np.pi) - np.pi
        nu[r] = d
        var.extend(np.diag(C_obs[i]))
        H[r, 0:3] = H_r[j]
        H[r, 3 + 2 * j:5 + 2 * j] = H_m[j]
    return nu, np.diag(var).reshape(p, p), H
