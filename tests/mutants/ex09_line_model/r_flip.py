"""A line the robot is beyond is flipped to (α_R + π, −r_R)."""
import numpy as np

MUTANT = {"function": "line_to_robot", "expect": "do not flip the line"}


def line_to_robot(x_f, x_r):
    a, r = x_f
    x, y, th = x_r
    ar, rr = a - th, r - x * np.cos(a) - y * np.sin(a)
    if rr < 0:
        ar, rr = ar + np.pi, -rr
    return np.array([np.mod(ar, 2 * np.pi), rr])
