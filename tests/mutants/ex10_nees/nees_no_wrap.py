"""The NEES of the unwrapped heading error."""
import numpy as np

MUTANT = {"function": "nees", "expect": "not wrapped into [−π, π) before"}


def nees(x_est, C_est, x_true):
    e = np.asarray(x_est, float) - np.asarray(x_true, float)
    return np.einsum("ki,kij,kj->k", e, np.linalg.inv(np.asarray(C_est, float)), e)
