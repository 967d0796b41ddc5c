"""Ambiguity tested per observation only, not per feature."""
import numpy as np
from scipy.stats import chi2

MUTANT = {"function": "match_nnsf", "expect": "feature* to have exactly one"}


def match_nnsf(z_obs, C_obs, z_pred, C_pred, alpha):
    gate = chi2.ppf(alpha, 2)
    pairs, new, amb = [], [], []
    for i in range(len(z_obs)):
        js = [j for j in range(len(z_pred))
              if (z_obs[i] - z_pred[j]) @ np.linalg.solve(C_obs[i] + C_pred[j],
                                                          z_obs[i] - z_pred[j]) < gate]
        if not js:
            new.append(i)
        elif len(js) == 1:
            pairs.append((i, js[0]))
        else:
            amb.append(i)
    return pairs, new, amb
