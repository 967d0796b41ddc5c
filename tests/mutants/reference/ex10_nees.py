"""Reference solution of exercise 10: navbook's own functions (graded with allow_navbook)."""

import numpy as np

from navbook.consistency import chi2_bounds as _chi2_bounds
from navbook.consistency import nees as _nees
from navbook.consistency import pose_errors as _pose_errors


def pose_errors(x_est, x_true):
    return _pose_errors(x_est, x_true)


def nees(x_est, C_est, x_true):
    return _nees(x_est, C_est, x_true)


def chi2_bounds(dof, runs=1, p=0.95):
    return _chi2_bounds(dof, runs=runs, p=p)


def anees_test(E, p=0.95):
    E = np.asarray(E, dtype=float)
    a = E.mean(axis=0)
    lo, hi = _chi2_bounds(3, runs=E.shape[0], p=p)
    return a, (lo, hi), float(np.mean((a >= lo) & (a <= hi)))
