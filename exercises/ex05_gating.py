"""Exercise 5: Mahalanobis gating and the nearest-neighbour standard filter (NNSF).

Write the three functions below with numpy only (do not call navbook's mahalanobis,
diffangleunwrap, innovation or match_nnsf; the grader flags that). Use
``scipy.stats.chi2.ppf`` for the gate (navbook itself is hidden from your code while it is
graded). The statement is in
``ex05_gating.ipynb``; check your work with ``navbook grade ex05_gating.py``.

Manual: 2.1.17 mahalanobis, 2.1.3 diffangleunwrap, 2.8.3 calcinnovation, 2.5.4 matchnnsf.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def mahalanobis(nu, S):
    """Squared Mahalanobis distance ``d = νᵀ S⁻¹ ν``.

    Parameters
    ----------
    nu : ndarray, shape (n,)
    S : ndarray, shape (n, n)
        Symmetric positive definite.

    Returns
    -------
    float
    """
    raise NotImplementedError


def line_innovation(z_obs, z_pred):
    """Innovation ``observed − predicted`` of an (α, r)-line, α difference in ``[−π, π]``.

    Parameters
    ----------
    z_obs, z_pred : ndarray, shape (2,)
        ``(α, r)``, rad and m; the α may be in any range.

    Returns
    -------
    ndarray, shape (2,)
    """
    raise NotImplementedError


def match_nnsf(z_obs, C_obs, z_pred, C_pred, alpha):
    """Conservative NNSF for point features.

    The pair (observation i, prediction j) is a candidate when
    ``d_ij = ν_ijᵀ S_ij⁻¹ ν_ij < chi2inv(alpha, 2)`` with ``ν_ij = z_obs[i] − z_pred[j]`` and
    ``S_ij = C_obs[i] + C_pred[j]``. It is accepted only if observation i has exactly one
    candidate *and* prediction j has exactly one candidate.

    Parameters
    ----------
    z_obs : ndarray, shape (a, 2)
    C_obs : ndarray, shape (a, 2, 2)
    z_pred : ndarray, shape (k, 2)
    C_pred : ndarray, shape (k, 2, 2)
    alpha : float
        Significance level, e.g. 0.95.

    Returns
    -------
    pairs : list of tuple (int, int)
        Accepted ``(i, j)``.
    new : list of int
        Observations with no candidate at all (they become new features).
    ambiguous : list of int
        Observations with candidates but no accepted pairing (they are dropped).

    The values are returned as a tuple: ``return pairs, new, ambiguous`` (not a list).
    """
    raise NotImplementedError
