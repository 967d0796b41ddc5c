"""S = H C Hᵀ: the observations' covariance R forgotten."""
import numpy as np

MUTANT = {"function": "stack_update", "expect": "R is missing"}


def stack_update(x, C, nu, R, H):
    S = H @ C @ H.T
    K = C @ H.T @ np.linalg.inv(S)
    return x + K @ nu, C - K @ H @ C
