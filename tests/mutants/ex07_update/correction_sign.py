"""x − K ν: the correction applied with the wrong sign."""
import numpy as np

MUTANT = {"function": "stack_update", "expect": "sign error"}


def stack_update(x, C, nu, R, H):
    K = C @ H.T @ np.linalg.inv(H @ C @ H.T + R)
    return x - K @ nu, C - K @ H @ C
