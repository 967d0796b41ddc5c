"""chi2inv(q, dof)/N: the degrees of freedom of the sum not multiplied by N."""
from scipy.stats import chi2

MUTANT = {"function": "chi2_bounds", "expect": "dof·N degrees of freedom"}


def chi2_bounds(dof, runs=1, p=0.95):
    return (float(chi2.ppf((1 - p) / 2, dof) / runs), float(chi2.ppf((1 + p) / 2, dof) / runs))
