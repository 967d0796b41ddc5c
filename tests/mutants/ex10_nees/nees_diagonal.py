"""The correlations ignored: Σ e_i² / C_ii."""
import numpy as np

MUTANT = {"function": "nees", "expect": "off-diagonal entries"}


def nees(x_est, C_est, x_true):
    e = np.asarray(x_est, float) - np.asarray(x_true, float)
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return np.sum(e**2 / np.diagonal(np.asarray(C_est, float), axis1=1, axis2=2), axis=1)
