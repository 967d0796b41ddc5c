"""x_new = x_r − K ν."""
import numpy as np

MUTANT = {"function": "pose_update", "expect": "sign error"}


def pose_update(x_r, C_r, nu, S, H):
    K = C_r @ H.T @ np.linalg.inv(S)
    return x_r - K @ nu, C_r - K @ H @ C_r
