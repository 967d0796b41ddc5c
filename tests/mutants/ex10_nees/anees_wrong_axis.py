"""The average taken over the steps instead of over the runs."""
import numpy as np
from scipy.stats import chi2

MUTANT = {"function": "anees_test", "expect": "average over the runs"}


def anees_test(E, p=0.95):
    E = np.asarray(E, float)
    N = E.shape[0]
    a = E.mean(axis=1)
    lo, hi = chi2.ppf((1 - p) / 2, 3 * N) / N, chi2.ppf((1 + p) / 2, 3 * N) / N
    return a, (float(lo), float(hi)), float(np.mean((a >= lo) & (a <= hi)))
