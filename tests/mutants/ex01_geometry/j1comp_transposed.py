"""Transposed Jacobian: the derivatives by θ_ij end up in the last row."""
import numpy as np

MUTANT = {"function": "j1comp", "expect": "transposed"}


def j1comp(xij, xjk):
    c, s = np.cos(xij[2]), np.sin(xij[2])
    J = np.eye(3)
    J[0, 2] = -xjk[0] * s - xjk[1] * c
    J[1, 2] = xjk[0] * c - xjk[1] * s
    return J.T
