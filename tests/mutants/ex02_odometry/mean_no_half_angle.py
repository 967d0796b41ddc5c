"""The robot moved along θ instead of the mid-angle θ + Δθ/2."""
import numpy as np

MUTANT = {"function": "odometry_mean", "expect": "mid-angle"}


def odometry_mean(x, s_l, s_r, b):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    return np.array([x[0] + ds * np.cos(x[2]), x[1] + ds * np.sin(x[2]),
                     np.mod(x[2] + dth, 2 * np.pi)])
