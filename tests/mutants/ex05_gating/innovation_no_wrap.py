"""Missing angle wrap of the α difference."""
import numpy as np

MUTANT = {"function": "line_innovation", "expect": "missing angle wrap"}


def line_innovation(z_obs, z_pred):
    return np.asarray(z_obs, dtype=float) - np.asarray(z_pred, dtype=float)
