"""The ANEES tested against the bounds of one run."""
import numpy as np
from scipy.stats import chi2

MUTANT = {"function": "anees_test", "expect": "bounds of one run"}


def anees_test(E, p=0.95):
    E = np.asarray(E, float)
    a = E.mean(axis=0)
    lo, hi = chi2.ppf((1 - p) / 2, 3), chi2.ppf((1 + p) / 2, 3)
    return a, (float(lo), float(hi)), float(np.mean((a >= lo) & (a <= hi)))
