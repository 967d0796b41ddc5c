"""The map line taken as certain: only H_r C_r H_rᵀ."""
import numpy as np

MUTANT = {"function": "predicted_line_covariance", "expect": "map feature's own uncertainty"}


def predicted_line_covariance(x_f, C_f, x_r, C_r):
    a = x_f[0]
    Hr = np.array([[0.0, 0.0, -1.0], [-np.cos(a), -np.sin(a), 0.0]])
    return Hr @ np.asarray(C_r) @ Hr.T
