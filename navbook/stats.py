"""Statistics helpers: chi-square gates, Mahalanobis distances, information-filter fusion.

Toolbox counterparts: ``chi2invtable``, ``mahalanobis``, ``meanwm`` (manual 2.1.1,
2.1.17, 2.1.18; exact rules in ``spec/ALGORITHMS.md`` section 2).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navbook.geometry import real_array

__all__ = ["chi2inv", "mahalanobis", "meanwm", "check_covariance"]

# scipy is imported inside the functions that use it: ``import scipy.stats`` alone costs
# about half a second, which ``import navbook`` (and every ``navbook`` command) would pay.
# After the first call the import is a dictionary lookup.


def chi2inv(p: float | ArrayLike, dof: int) -> float | NDArray[np.float64]:
    """Inverse of the chi-square cumulative distribution function.

    Toolbox name: ``chi2invtable``. The original interpolates a table sampled every
    1e-4 in ``p`` (plus 0.99999) for 1..10 degrees of freedom; every probability
    level used by the setup files is a sample point, so the exact inverse from
    :func:`scipy.stats.chi2.ppf` agrees with it there. Here any ``dof >= 1`` works.

    Parameters
    ----------
    p : float or array_like
        Probability level(s) in the open interval (0, 1), e.g. ``0.95``.
    dof : int
        Degrees of freedom, ``>= 1``.

    Returns
    -------
    float or ndarray
        The gate value ``chi2_{dof, p}``.

    Raises
    ------
    ValueError
        If ``p`` is outside (0, 1) or NaN, or ``dof`` is not a positive integer.
    """
    try:
        ok = not isinstance(dof, bool) and int(dof) == dof and dof >= 1
    except (TypeError, ValueError, OverflowError):   # inf, NaN, a string, an array
        ok = False
    if not ok:
        raise ValueError(f"dof must be a positive integer, got {' '.join(str(dof).split())[:40]}")
    if np.ndim(p) == 0:
        return _chi2inv_scalar(float(p), int(dof))
    arr = np.asarray(p, dtype=float)
    if np.isnan(arr).any() or (arr <= 0).any() or (arr >= 1).any():
        raise ValueError(f"probability p must lie in the open interval (0, 1), got {p!r}")
    from scipy.stats import chi2

    out = chi2.ppf(arr, int(dof))
    return float(out) if out.ndim == 0 else out


@functools.lru_cache(maxsize=256)
def _chi2inv_scalar(p: float, dof: int) -> float:
    # scipy's ppf costs ~0.4 ms; the SLAM loop asks for the same gate every step.
    if math.isnan(p) or p <= 0 or p >= 1:
        raise ValueError(f"probability p must lie in the open interval (0, 1), got {p!r}")
    from scipy.stats import chi2

    return float(chi2.ppf(p, dof))


def check_covariance(C: ArrayLike, n: int | None = None, name: str = "C",
                     *, tol: float = 1e-9) -> NDArray[np.float64]:
    """Return ``C`` as a float array after checking it is a covariance matrix.

    Parameters
    ----------
    C : array_like, shape (n, n)
    n : int, optional
        Required size; any square size if omitted.
    name : str
        Name used in error messages.
    tol : float
        Relative tolerance for symmetry and for negative eigenvalues.

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    ValueError
        If ``C`` is not square (of size ``n``), contains NaN or inf, is not symmetric
        or is not positive semi-definite.
    """
    a = real_array(C, name)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or (n is not None and a.shape[0] != n):
        want = f"({n}, {n})" if n is not None else "(n, n)"
        raise ValueError(f"{name} must be a covariance matrix of shape {want}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains NaN or inf")
    scale = max(float(np.abs(a).max(initial=0.0)), 1e-300)
    if not np.allclose(a, a.T, rtol=0.0, atol=tol * scale):
        d = np.abs(a - a.T)
        i, j = (int(k) for k in np.unravel_index(int(np.argmax(d)), d.shape))
        raise ValueError(f"{name} is not symmetric: {name}[{i}, {j}] = {a[i, j]:.6g} but "
                         f"{name}[{j}, {i}] = {a[j, i]:.6g}")
    if a.size:
        lam = float(np.linalg.eigvalsh(a).min())
        if lam < -tol * scale:
            raise ValueError(f"{name} ({a.shape[0]}x{a.shape[0]}) is not positive "
                             f"semi-definite: smallest eigenvalue {lam:.3g}")
    return a


def mahalanobis(nu: ArrayLike, S: ArrayLike) -> float:
    """Squared Mahalanobis distance ``d = nu^T S^-1 nu``.

    Toolbox name: ``mahalanobis``. **Erratum**: the manual prints ``nu^T S nu``.
    ``S^-1 nu`` is obtained by a Cholesky solve, never by inverting ``S``.

    Parameters
    ----------
    nu : array_like, shape (n,)
        Innovation (difference) vector.
    S : array_like, shape (n, n)
        Its covariance, symmetric positive definite.

    Returns
    -------
    float
        ``d >= 0``; compare it with ``chi2inv(alpha, n)``.

    Raises
    ------
    ValueError
        On mismatched shapes, NaN input, or an ``S`` that is not positive definite.
    """
    v = real_array(nu, "nu")
    M = real_array(S, "S")
    if v.ndim != 1 or M.shape != (v.size, v.size):
        raise ValueError(f"nu must have shape (n,) and S shape (n, n); got {v.shape} and {M.shape}")
    if np.isnan(v).any() or np.isnan(M).any():
        raise ValueError("nu or S contains NaN")
    from scipy.linalg import cho_factor, cho_solve

    try:
        cf = cho_factor(M, lower=True, check_finite=True)
    except np.linalg.LinAlgError as exc:
        lam = float(np.linalg.eigvalsh((M + M.T) / 2).min()) if np.isfinite(M).all() else None
        what = "holds inf" if lam is None else f"smallest eigenvalue {lam:.3g}"
        raise ValueError(f"S ({M.shape[0]}x{M.shape[0]}) is not positive definite: "
                         f"{what}") from exc
    return float(v @ cho_solve(cf, v))


def meanwm(x: ArrayLike, C: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted mean of ``n`` Gaussian estimates (information filter).

    Toolbox name: ``meanwm``. ``C_w = (sum C_i^-1)^-1``, ``x_w = C_w sum C_i^-1 x_i``.

    Parameters
    ----------
    x : array_like, shape (m, n)
        The ``n`` estimates as columns of dimension ``m`` (the manual's layout).
    C : array_like, shape (m, m, n)
        Their covariance matrices, stacked along the last axis; each positive definite.

    Returns
    -------
    xw : ndarray, shape (m,)
        The fused estimate.
    Cw : ndarray, shape (m, m)
        Its covariance.

    Raises
    ------
    ValueError
        On shape mismatch, NaN input or a covariance that is not positive definite.
    """
    xs = np.asarray(x, dtype=float)
    Cs = np.asarray(C, dtype=float)
    if xs.ndim == 1:
        xs = xs[:, None]
    if Cs.ndim == 2:
        Cs = Cs[:, :, None]
    m, n = xs.shape
    if Cs.shape != (m, m, n):
        raise ValueError(
            f"x has shape {xs.shape}, so C must have shape {(m, m, n)}; got {Cs.shape}"
        )
    if np.isnan(xs).any() or np.isnan(Cs).any():
        raise ValueError("x or C contains NaN")
    Ci = np.moveaxis(Cs, -1, 0)  # (n, m, m)
    try:
        np.linalg.cholesky(Ci)
    except np.linalg.LinAlgError as exc:
        raise ValueError("every C_i must be positive definite") from exc
    infos = np.linalg.inv(Ci)
    Cw = np.linalg.inv(infos.sum(axis=0))
    xw = Cw @ np.einsum("kij,jk->i", infos, xs)
    return xw, Cw
