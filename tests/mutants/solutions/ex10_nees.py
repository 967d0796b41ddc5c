"""Independent solution of exercise 10: arctan2 for the wrap, a linear solve per step,
scipy.special.chdtri for the quantiles."""

import numpy as np
from scipy.special import chdtri


def pose_errors(x_est, x_true):
    e = np.array(x_est, dtype=float) - np.array(x_true, dtype=float)
    e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
    e[e[:, 2] >= np.pi, 2] -= 2 * np.pi
    return e


def nees(x_est, C_est, x_true):
    e = np.array(x_est, dtype=float) - np.array(x_true, dtype=float)
    e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
    sol = np.linalg.solve(np.asarray(C_est, dtype=float), e[:, :, None])[:, :, 0]
    return np.einsum("ki,ki->k", e, sol)


def chi2_bounds(dof, runs=1, p=0.95):
    k = dof * runs
    return float(chdtri(k, (1 + p) / 2) / runs), float(chdtri(k, (1 - p) / 2) / runs)


def anees_test(E, p=0.95):
    E = np.asarray(E, dtype=float)
    N = E.shape[0]
    a = np.sum(E, axis=0) / N
    lo = float(chdtri(3 * N, (1 + p) / 2) / N)
    hi = float(chdtri(3 * N, (1 - p) / 2) / N)
    inside = [lo <= v <= hi for v in a]
    return a, (lo, hi), sum(inside) / len(inside)
