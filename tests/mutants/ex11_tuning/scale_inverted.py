"""k0 · 3 / mean(NEES): the scaling upside down."""
import numpy as np

MUTANT = {"function": "scale_k", "expect": "upside down"}


def scale_k(x_pred, C_pred, x_true, k0):
    e = np.asarray(x_pred, float) - np.asarray(x_true, float)
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    eps = np.einsum("ki,kij,kj->k", e, np.linalg.inv(np.asarray(C_pred, float)), e)
    return float(3 * k0 / eps.mean())
