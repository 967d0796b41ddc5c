"""∂r_R/∂(x, y) with cos and sin swapped."""
import numpy as np

MUTANT = {"function": "line_jacobians", "expect": "cos and sin swapped in ∂r_R/∂(x, y)"}


def line_jacobians(x_f, x_r):
    a = x_f[0]
    x, y = x_r[0], x_r[1]
    H_r = np.array([[0.0, 0.0, -1.0], [-np.sin(a), -np.cos(a), 0.0]])
    H_m = np.array([[1.0, 0.0], [x * np.sin(a) - y * np.cos(a), 1.0]])
    return H_r, H_m
