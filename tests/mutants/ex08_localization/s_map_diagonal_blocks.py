"""Only each matched line's own covariance block: the lines' cross-covariances dropped."""
import numpy as np
from scipy.linalg import block_diag

MUTANT = {"function": "innovation_covariance",
          "expect": "cross-covariances between the matched map features"}


def innovation_covariance(pairs, C_r, C_map, C_obs, H_r, H_m):
    if not pairs:
        return np.zeros((0, 0))
    Hr = np.vstack([H_r[j] for _, j in pairs])
    Hm = block_diag(*[H_m[j] for _, j in pairs])
    Cm = block_diag(*[C_map[2 * j:2 * j + 2, 2 * j:2 * j + 2] for _, j in pairs])
    return Hr @ C_r @ Hr.T + Hm @ Cm @ Hm.T + block_diag(*[C_obs[i] for i, _ in pairs])
