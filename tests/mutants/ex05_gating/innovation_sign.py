"""Sign error: predicted − observed."""
import math

import numpy as np

MUTANT = {"function": "line_innovation", "expect": "sign error"}


def line_innovation(z_obs, z_pred):
    return np.array([math.remainder(z_pred[0] - z_obs[0], 2 * math.pi), z_pred[1] - z_obs[1]])
