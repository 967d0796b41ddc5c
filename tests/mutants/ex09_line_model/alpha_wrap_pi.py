"""α_R wrapped into [−π, π) instead of navbook's [0, 2π)."""
import numpy as np

MUTANT = {"function": "line_to_robot", "expect": "that is not the range asked for"}


def line_to_robot(x_f, x_r):
    a, r = x_f
    x, y, th = x_r
    return np.array([(a - th + np.pi) % (2 * np.pi) - np.pi, r - x * np.cos(a) - y * np.sin(a)])
