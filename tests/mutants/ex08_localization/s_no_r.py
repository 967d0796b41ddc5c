"""The observations' covariance left out of S."""
import numpy as np
from scipy.linalg import block_diag

MUTANT = {"function": "innovation_covariance", "expect": "R is missing"}


def innovation_covariance(pairs, C_r, C_map, C_obs, H_r, H_m):
    if not pairs:
        return np.zeros((0, 0))
    idx = np.concatenate([[2 * j, 2 * j + 1] for _, j in pairs])
    Hr = np.vstack([H_r[j] for _, j in pairs])
    Hm = block_diag(*[H_m[j] for _, j in pairs])
    return Hr @ C_r @ Hr.T + Hm @ C_map[np.ix_(idx, idx)] @ Hm.T
