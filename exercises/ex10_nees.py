"""Exercise 10: NEES over a run, and the χ² bounds of one run and of N runs.

Write the four functions below with numpy (and ``scipy.stats.chi2`` for the quantiles);
you may use ``navbook.geometry`` but not ``navbook.consistency`` (the grader flags that).
The statement is in ``ex10_nees.ipynb``; check your work with ``navbook grade ex10_nees.py``
or the notebook's last cell.

Poses are ``(x, y, θ)`` (m, m, rad), one row per step; a covariance per step is ``(3, 3)``.
Reference: Bar-Shalom, Li & Kirubarajan (2001), ch. 5.4, the NEES test.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def pose_errors(x_est, x_true):
    """The estimation error of every step.

    Parameters
    ----------
    x_est : ndarray, shape (n, 3)
        Estimated poses; θ in any range.
    x_true : ndarray, shape (n, 3)
        True poses; θ in any range.

    Returns
    -------
    e : ndarray, shape (n, 3)
        ``x_est − x_true`` per row, the heading error wrapped into ``[−π, π)``.
    """
    raise NotImplementedError


def nees(x_est, C_est, x_true):
    """The normalised estimation error squared of every step.

    Parameters
    ----------
    x_est : ndarray, shape (n, 3)
        Estimated poses.
    C_est : ndarray, shape (n, 3, 3)
        Their covariances (symmetric positive definite).
    x_true : ndarray, shape (n, 3)
        True poses.

    Returns
    -------
    eps : ndarray, shape (n,)
        ``ε_k = e_kᵀ C_k⁻¹ e_k`` with the wrapped error ``e_k`` of step ``k``.
    """
    raise NotImplementedError


def chi2_bounds(dof, runs=1, p=0.95):
    """Two-sided acceptance bounds of the average of ``runs`` χ²(dof) variables.

    Parameters
    ----------
    dof : int
        Degrees of freedom of one variable (3 for a pose NEES).
    runs : int
        Number ``N`` of independent runs averaged (1: the bounds of one run).
    p : float
        Probability that a consistent filter's value lies inside, e.g. 0.95.

    Returns
    -------
    (lo, hi) : tuple of float
        The ``(1 − p)/2`` and ``(1 + p)/2`` quantiles of χ²(dof·N), divided by N.
    """
    raise NotImplementedError


def anees_test(E, p=0.95):
    """The Monte-Carlo consistency test of pose NEES values (3 degrees of freedom).

    Parameters
    ----------
    E : ndarray, shape (N, n)
        The NEES of ``N`` independent runs (rows) at each of ``n`` steps (columns).
    p : float
        Probability of the two-sided bounds.

    Returns
    -------
    anees : ndarray, shape (n,)
        The average NEES of each step over the ``N`` runs.
    bounds : tuple of float
        ``(lo, hi)``, the two-sided ``p`` bounds of an average of ``N`` χ²(3) values.
    fraction : float
        The fraction of steps whose ANEES lies in ``[lo, hi]`` (bounds included).
    """
    raise NotImplementedError
