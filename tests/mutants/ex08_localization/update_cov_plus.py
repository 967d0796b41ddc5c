"""C_new = C_r + K H C_r."""
import numpy as np

MUTANT = {"function": "pose_update", "expect": "the update removes uncertainty"}


def pose_update(x_r, C_r, nu, S, H):
    K = C_r @ H.T @ np.linalg.inv(S)
    return x_r + K @ nu, C_r + K @ H @ C_r
