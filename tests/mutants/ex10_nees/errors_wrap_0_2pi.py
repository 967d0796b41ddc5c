"""The heading error wrapped into [0, 2π)."""
import numpy as np

MUTANT = {"function": "pose_errors", "expect": "not into [0, 2π)"}


def pose_errors(x_est, x_true):
    e = np.asarray(x_est, float) - np.asarray(x_true, float)
    e[:, 2] = np.mod(e[:, 2], 2 * np.pi)
    return e
