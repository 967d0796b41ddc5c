"""Sign error in the sin terms of J2⊕ (the rotation block transposed)."""
import numpy as np

MUTANT = {"function": "j2comp", "expect": "sign error in the sin"}


def j2comp(xij):
    c, s = np.cos(xij[2]), np.sin(xij[2])
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
