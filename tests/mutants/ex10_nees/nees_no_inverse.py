"""eᵀ C e instead of eᵀ C⁻¹ e."""
import numpy as np

MUTANT = {"function": "nees", "expect": "use the inverse of the covariance"}


def nees(x_est, C_est, x_true):
    e = np.asarray(x_est, float) - np.asarray(x_true, float)
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return np.einsum("ki,kij,kj->k", e, np.asarray(C_est, float), e)
