"""Ambiguous observations reported as new features."""
import numpy as np
from scipy.stats import chi2

MUTANT = {"function": "match_nnsf", "expect": "dropped, not new"}


def match_nnsf(z_obs, C_obs, z_pred, C_pred, alpha):
    a, k = len(z_obs), len(z_pred)
    gate = chi2.ppf(alpha, 2)
    cand = np.zeros((a, k), dtype=bool)
    for i in range(a):
        for j in range(k):
            nu = z_obs[i] - z_pred[j]
            cand[i, j] = nu @ np.linalg.solve(C_obs[i] + C_pred[j], nu) < gate
    pairs, new = [], []
    for i in range(a):
        js = np.flatnonzero(cand[i])
        if js.size == 1 and cand[:, js[0]].sum() == 1:
            pairs.append((i, int(js[0])))
        else:
            new.append(i)
    return pairs, new, []
