"""Exercise 3: the weighted line fit in polar coordinates, with its covariance.

Write ``fit_line_polar`` with numpy only (do not call navbook.extraction's; the grader
flags that). The statement is in ``ex03_fitline.ipynb``; check your work with
``navbook grade ex03_fitline.py`` or the notebook's last cell.

Manual: 2.4.5 fitlinepolar (Arras 1997, Appendix; the line is ``x cos α + y sin α = r``).
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def fit_line_polar(phi, rho, sigma):
    """Fit a line ``x cos α + y sin α = r`` to points given in polar coordinates.

    Parameters
    ----------
    phi : ndarray, shape (n,)
        Bearings of the points, rad (n ≥ 3).
    rho : ndarray, shape (n,)
        Ranges, m.
    sigma : ndarray, shape (n,)
        Standard deviations of the ranges, m (weights ``1/σ_i²``; bearings are exact).

    Returns
    -------
    x : ndarray, shape (2,)
        ``(α, r)`` with ``r ≥ 0`` (so ``α`` is in ``(−π/2, 3π/2]``).
    C : ndarray, shape (2, 2)
        ``[[σ_αα, σ_αr], [σ_αr, σ_rr]]``, first-order propagation of the ``σ_i``.

    The values are returned as a tuple: ``return x, C`` (not a list).
    """
    raise NotImplementedError
