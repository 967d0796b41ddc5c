"""Sign error in Δθ: (s_l - s_r)/b."""
import numpy as np

MUTANT = {"function": "odometry_mean", "expect": "sign error in Δθ"}


def odometry_mean(x, s_l, s_r, b):
    ds, dth = (s_l + s_r) / 2, (s_l - s_r) / b
    phi = x[2] + dth / 2
    return np.array([x[0] + ds * np.cos(phi), x[1] + ds * np.sin(phi),
                     np.mod(x[2] + dth, 2 * np.pi)])
