"""Sign error in the last column of J⊖."""
import numpy as np

MUTANT = {"function": "jinv", "expect": "sign error in the last column"}


def jinv(xij):
    x, y, t = xij
    c, s = np.cos(t), np.sin(t)
    return np.array([[-c, -s, -(x * s - y * c)], [s, -c, -(x * c + y * s)], [0.0, 0.0, -1.0]])
