"""The heading error not wrapped before the NEES."""
import numpy as np

MUTANT = {"function": "scale_k", "expect": "heading error must be wrapped"}


def scale_k(x_pred, C_pred, x_true, k0):
    e = np.asarray(x_pred, float) - np.asarray(x_true, float)
    eps = np.einsum("ki,kij,kj->k", e, np.linalg.inv(np.asarray(C_pred, float)), e)
    return float(k0 * eps.mean() / 3)
