"""Sign error: the rotation matrix of compound is transposed."""
import numpy as np

MUTANT = {"function": "compound", "expect": "transposed"}


def compound(xij, xjk):
    c, s = np.cos(xij[2]), np.sin(xij[2])
    t = (xij[2] + xjk[2]) % (2 * np.pi)
    return np.array([xjk[0] * c + xjk[1] * s + xij[0], -xjk[0] * s + xjk[1] * c + xij[1], t])
