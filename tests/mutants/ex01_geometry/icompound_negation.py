"""The inverse taken as plain negation (-x, -y, -θ), folded."""
import numpy as np

MUTANT = {"function": "icompound", "expect": "rotated back"}


def icompound(xij):
    return np.array([-xij[0], -xij[1], (-xij[2]) % (2 * np.pi)])
