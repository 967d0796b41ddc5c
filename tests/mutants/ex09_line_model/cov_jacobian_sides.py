"""H_mᵀ C_f H_m: the Jacobian on the wrong side."""
import numpy as np

MUTANT = {"function": "predicted_line_covariance", "expect": "the Jacobian goes on the left"}


def predicted_line_covariance(x_f, C_f, x_r, C_r):
    a = x_f[0]
    x, y = x_r[0], x_r[1]
    Hr = np.array([[0.0, 0.0, -1.0], [-np.cos(a), -np.sin(a), 0.0]])
    Hm = np.array([[1.0, 0.0], [x * np.sin(a) - y * np.cos(a), 1.0]])
    return Hr @ np.asarray(C_r) @ Hr.T + Hm.T @ np.asarray(C_f) @ Hm
