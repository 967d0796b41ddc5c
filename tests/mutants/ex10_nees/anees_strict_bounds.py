"""A value exactly at a bound counted as outside."""
import numpy as np
from scipy.stats import chi2

MUTANT = {"function": "anees_test", "expect": "exactly at a bound is inside"}


def anees_test(E, p=0.95):
    E = np.asarray(E, float)
    N = E.shape[0]
    a = E.mean(axis=0)
    lo, hi = chi2.ppf((1 - p) / 2, 3 * N) / N, chi2.ppf((1 + p) / 2, 3 * N) / N
    return a, (float(lo), float(hi)), float(np.mean((a > lo) & (a < hi)))
