"""An independent correct solution of exercise 5 (functions do not call each other)."""

import math

import numpy as np
from scipy.stats import chi2


def mahalanobis(nu, S):
    L = np.linalg.cholesky(np.asarray(S, dtype=float))
    y = np.linalg.solve(L, np.asarray(nu, dtype=float))
    return float(y @ y)


def line_innovation(z_obs, z_pred):
    da = math.remainder(float(z_obs[0]) - float(z_pred[0]), 2 * math.pi)
    return np.array([da, float(z_obs[1]) - float(z_pred[1])])


def match_nnsf(z_obs, C_obs, z_pred, C_pred, alpha):
    a, k = len(z_obs), len(z_pred)
    gate = chi2.ppf(alpha, 2)
    cand = np.zeros((a, k), dtype=bool)
    for i in range(a):
        for j in range(k):
            nu = z_obs[i] - z_pred[j]
            cand[i, j] = nu @ np.linalg.solve(C_obs[i] + C_pred[j], nu) < gate
    pairs, new, amb = [], [], []
    for i in range(a):
        js = np.flatnonzero(cand[i])
        if js.size == 0:
            new.append(i)
        elif js.size == 1 and cand[:, js[0]].sum() == 1:
            pairs.append((i, int(js[0])))
        else:
            amb.append(i)
    return pairs, new, amb
