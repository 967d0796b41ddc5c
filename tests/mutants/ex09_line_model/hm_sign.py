"""∂r_R/∂α_W with the wrong sign."""
import numpy as np

MUTANT = {"function": "line_jacobians", "expect": "sign error in ∂r_R/∂α_W"}


def line_jacobians(x_f, x_r):
    a = x_f[0]
    x, y = x_r[0], x_r[1]
    H_r = np.array([[0.0, 0.0, -1.0], [-np.cos(a), -np.sin(a), 0.0]])
    H_m = np.array([[1.0, 0.0], [y * np.cos(a) - x * np.sin(a), 1.0]])
    return H_r, H_m
