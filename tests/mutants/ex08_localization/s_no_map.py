"""The map taken as certain: S = H_r C_r H_rᵀ + R."""
import numpy as np
from scipy.linalg import block_diag

MUTANT = {"function": "innovation_covariance", "expect": "the map's uncertainty is missing"}


def innovation_covariance(pairs, C_r, C_map, C_obs, H_r, H_m):
    if not pairs:
        return np.zeros((0, 0))
    Hr = np.vstack([H_r[j] for _, j in pairs])
    return Hr @ C_r @ Hr.T + block_diag(*[C_obs[i] for i, _ in pairs])
