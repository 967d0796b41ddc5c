"""C + K H C: the update adds uncertainty instead of removing it."""
import numpy as np

MUTANT = {"function": "stack_update", "expect": "removes uncertainty"}


def stack_update(x, C, nu, R, H):
    S = H @ C @ H.T + R
    K = C @ H.T @ np.linalg.inv(S)
    return x + K @ nu, C + K @ H @ C
