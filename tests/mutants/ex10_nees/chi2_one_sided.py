"""The quantiles 1 − p and p instead of (1 ∓ p)/2."""
from scipy.stats import chi2

MUTANT = {"function": "chi2_bounds", "expect": "two-sided bounds"}


def chi2_bounds(dof, runs=1, p=0.95):
    return (float(chi2.ppf(1 - p, dof * runs) / runs), float(chi2.ppf(p, dof * runs) / runs))
