"""The manual's erratum: νᵀ S ν instead of νᵀ S⁻¹ ν."""
import numpy as np

MUTANT = {"function": "mahalanobis", "expect": "νᵀ S ν"}


def mahalanobis(nu, S):
    return float(np.asarray(nu) @ np.asarray(S) @ np.asarray(nu))
