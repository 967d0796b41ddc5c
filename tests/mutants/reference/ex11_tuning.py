"""Reference solution of exercise 11: navbook's NEES (graded with allow_navbook) and the
value the notebook's experiment measures (seed 16, 300 steps)."""

import numpy as np

from navbook.consistency import nees


def scale_k(x_pred, C_pred, x_true, k0):
    return float(k0 * np.mean(nees(x_pred, C_pred, x_true)) / 3.0)


def tuned_k():
    return 6.70e-5
