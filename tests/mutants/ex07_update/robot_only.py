"""Only the robot's part of the state and covariance updated."""
import numpy as np

MUTANT = {"function": "stack_update", "expect": "features are updated too"}


def stack_update(x, C, nu, R, H):
    S = H @ C @ H.T + R
    K = C @ H.T @ np.linalg.inv(S)
    x_new, C_new = np.array(x, float), np.array(C, float)
    x_new[:3] += (K @ nu)[:3]
    C_new[:3, :3] -= (K @ H @ C)[:3, :3]
    return x_new, C_new
