"""α_R = α_W − θ left unwrapped."""
import numpy as np

MUTANT = {"function": "line_to_robot", "expect": "missing angle wrap"}


def line_to_robot(x_f, x_r):
    a, r = x_f
    x, y, th = x_r
    return np.array([a - th, r - x * np.cos(a) - y * np.sin(a)])
