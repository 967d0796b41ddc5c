"""r_R = r_W + x cos α_W + y sin α_W: the robot's offset added."""
import numpy as np

MUTANT = {"function": "line_to_robot", "expect": "sign error in r_R"}


def line_to_robot(x_f, x_r):
    a, r = x_f
    x, y, th = x_r
    return np.array([np.mod(a - th, 2 * np.pi), r + x * np.cos(a) + y * np.sin(a)])
