"""Missing angle wrap of θ + Δθ."""
import numpy as np

MUTANT = {"function": "odometry_mean", "expect": "missing angle wrap"}


def odometry_mean(x, s_l, s_r, b):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    return np.array([x[0] + ds * np.cos(phi), x[1] + ds * np.sin(phi), x[2] + dth])
