"""The (unsquared) distance sqrt(νᵀ S⁻¹ ν)."""
import numpy as np

MUTANT = {"function": "mahalanobis", "expect": "squared"}


def mahalanobis(nu, S):
    return float(np.sqrt(nu @ np.linalg.solve(S, nu)))
