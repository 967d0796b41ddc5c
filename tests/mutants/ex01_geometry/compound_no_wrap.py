"""Missing angle wrap: θ_ij + θ_jk is returned as is."""
import numpy as np

MUTANT = {"function": "compound", "expect": "did not fold"}


def compound(xij, xjk):
    c, s = np.cos(xij[2]), np.sin(xij[2])
    return np.array([xjk[0] * c - xjk[1] * s + xij[0], xjk[0] * s + xjk[1] * c + xij[1],
                     xij[2] + xjk[2]])
