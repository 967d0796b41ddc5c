"""The heading error left unwrapped."""
import numpy as np

MUTANT = {"function": "pose_errors", "expect": "missing angle wrap"}


def pose_errors(x_est, x_true):
    return np.asarray(x_est, float) - np.asarray(x_true, float)
