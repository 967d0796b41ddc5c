"""Greedy nearest neighbour: every observation takes its nearest candidate."""
import numpy as np
from scipy.stats import chi2

MUTANT = {"function": "match_nnsf", "expect": "ambiguous"}


def match_nnsf(z_obs, C_obs, z_pred, C_pred, alpha):
    gate = chi2.ppf(alpha, 2)
    pairs, new = [], []
    for i in range(len(z_obs)):
        d = [(z_obs[i] - z_pred[j]) @ np.linalg.solve(C_obs[i] + C_pred[j], z_obs[i] - z_pred[j])
             for j in range(len(z_pred))]
        if d and min(d) < gate:
            pairs.append((i, int(np.argmin(d))))
        else:
            new.append(i)
    return pairs, new, []
