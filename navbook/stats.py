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

__all__ = ["chi2inv", "mahalanobis", "meanwm", "check_covariance", "merwe_weights",
           "sigma_points", "unscented_transform", "effective_sample_size",
           "normalize_log_weights", "systematic_resample"]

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



# ---------------------------------------------------------------- unscented transform
def merwe_weights(n: int, alpha: float = 1e-3, beta: float = 2.0, kappa: float = 0.0
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weights of the scaled (van der Merwe) sigma points.

    With ``λ = α²(n + κ) − n``: ``W_m[0] = λ/(n + λ)``, ``W_c[0] = W_m[0] + 1 − α² + β``,
    every other weight ``1/(2(n + λ))`` (filterpy's ``MerweScaledSigmaPoints``).

    Parameters
    ----------
    n : int
        State dimension.
    alpha, beta, kappa : float
        Spread (``0 < α <= 1``), prior knowledge of the distribution (2 for a Gaussian)
        and secondary scaling.

    Returns
    -------
    Wm, Wc : ndarray, shape (2n + 1,)
        Weights of the mean and of the covariance; ``Wm`` sums to 1.
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not (0 < alpha <= 1):
        raise ValueError(f"alpha must lie in (0, 1], got {alpha!r}")
    lam = alpha * alpha * (n + kappa) - n
    if not n + lam > 0:
        raise ValueError(f"n + lambda must be positive (n = {n}, kappa = {kappa!r})")
    c = 0.5 / (n + lam)
    Wm = np.full(2 * n + 1, c)
    Wc = np.full(2 * n + 1, c)
    Wm[0] = lam / (n + lam)
    Wc[0] = lam / (n + lam) + (1.0 - alpha * alpha + beta)
    return Wm, Wc


def sigma_points(x: ArrayLike, C: ArrayLike, alpha: float = 1e-3, kappa: float = 0.0
                 ) -> NDArray[np.float64]:
    """Scaled (van der Merwe) sigma points of the Gaussian ``N(x, C)``.

    ``χ_0 = x``, ``χ_k = x + U_k``, ``χ_{n+k} = x − U_k`` (``k = 1..n``), where ``U_k`` is
    row ``k`` of the upper Cholesky factor ``U`` with ``UᵀU = (n + λ) C``,
    ``λ = α²(n + κ) − n``: the order and the square root of filterpy's
    ``MerweScaledSigmaPoints.sigma_points`` (Julier & Uhlmann 2004; Wan & van der Merwe
    2000). Angles are not folded: the functions the points are passed through are.

    Parameters
    ----------
    x : array_like, shape (n,)
    C : array_like, shape (n, n)
        Symmetric positive (semi-)definite.
    alpha, kappa : float
        As for :func:`merwe_weights`.

    Returns
    -------
    ndarray, shape (2n + 1, n)

    Raises
    ------
    numpy.linalg.LinAlgError
        ``C`` is not positive semi-definite. A singular ``C`` (no Cholesky factor) gets
        the rows of its eigen-decomposition instead (the points then differ from
        filterpy's, which fails there).
    """
    xv = np.asarray(x, dtype=float).reshape(-1)
    n = xv.shape[0]
    Cm = np.asarray(C, dtype=float)
    if Cm.shape != (n, n):
        raise ValueError(f"C must have shape {(n, n)}, got {Cm.shape}")
    lam = alpha * alpha * (n + kappa) - n
    A = (lam + n) * Cm
    try:
        U = np.linalg.cholesky(A).T                 # upper: UᵀU = (n + λ) C
    except np.linalg.LinAlgError:
        # singular (e.g. a start pose known exactly, C = 0): rows √w_i v_iᵀ of the
        # eigen-decomposition, also with UᵀU = (n + λ) C; an indefinite C is an error
        w, V = np.linalg.eigh(0.5 * (A + A.T))
        if not np.isfinite(w).all() or w.min() < -1e-9 * max(1.0, float(np.abs(w).max())):
            raise
        U = (V * np.sqrt(np.maximum(w, 0.0))).T
    return np.concatenate([xv[None, :], xv[None, :] + U, xv[None, :] - U])


def unscented_transform(Y: ArrayLike, Wm: ArrayLike, Wc: ArrayLike,
                        noise: ArrayLike | None = None, *, mean_fn=None, residual_fn=None
                        ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mean and covariance of transformed sigma points.

    ``ȳ = mean_fn(Y, Wm)`` (default ``Σ W_m,i Y_i``) and
    ``C_y = Σ W_c,i r_i r_iᵀ + noise`` with ``r_i = residual_fn(Y_i, ȳ)`` (default
    ``Y_i − ȳ``). Angle-valued components need both hooks: a circular mean and a wrapped
    residual (e.g. :func:`navbook.geometry.circular_mean`, a feature's ``innovation``).

    Parameters
    ----------
    Y : array_like, shape (2n + 1, d)
        The sigma points after the (non-linear) function.
    Wm, Wc : array_like, shape (2n + 1,)
        From :func:`merwe_weights`.
    noise : array_like, shape (d, d), optional
        Additive noise covariance.
    mean_fn : callable ``(Y, Wm) -> (d,)``, optional
    residual_fn : callable ``(a (…, d), b (d,)) -> (…, d)``, optional
        Must broadcast over the leading axis of ``a``.

    Returns
    -------
    mean : ndarray, shape (d,)
    cov : ndarray, shape (d, d)
    """
    Ya = np.asarray(Y, dtype=float)
    wm = np.asarray(Wm, dtype=float)
    wc = np.asarray(Wc, dtype=float)
    mean = wm @ Ya if mean_fn is None else np.asarray(mean_fn(Ya, wm), dtype=float)
    R = Ya - mean if residual_fn is None else np.asarray(residual_fn(Ya, mean), dtype=float)
    cov = (R * wc[:, None]).T @ R
    if noise is not None:
        cov = cov + np.asarray(noise, dtype=float)
    return mean, cov


# ---------------------------------------------------------------- particle weights
def normalize_log_weights(logw: ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Normalised weights from log-weights, without underflow.

    Parameters
    ----------
    logw : array_like, shape (N,)
        Log-weights (``-inf`` allowed, not all of them).

    Returns
    -------
    w : ndarray, shape (N,)
        ``exp(logw − logsumexp(logw))``, summing to 1.
    log_total : float
        ``logsumexp(logw)`` (the log of the unnormalised total).
    """
    lw = np.asarray(logw, dtype=float)
    top = float(lw.max()) if lw.size else -math.inf
    if not math.isfinite(top):
        raise ValueError("log-weights must contain at least one finite value and no NaN "
                         "or +inf")
    e = np.exp(lw - top)
    tot = float(e.sum())
    return e / tot, top + math.log(tot)


def effective_sample_size(w: ArrayLike) -> float:
    """Effective sample size ``N_eff = (Σ w)² / Σ w²`` of a particle set.

    ``N_eff = N`` for equal weights, ``1`` when one particle holds all the weight (Kong,
    Liu & Wong 1994; Doucet et al. 2000). Unnormalised weights are accepted.

    Parameters
    ----------
    w : array_like, shape (N,)
        Non-negative weights, not all zero.
    """
    wa = np.asarray(w, dtype=float)
    s = float(wa.sum())
    if not (s > 0 and math.isfinite(s)) or (wa < 0).any():
        raise ValueError("weights must be non-negative, finite and not all zero")
    return s * s / float(wa @ wa)


def systematic_resample(w: ArrayLike, rng: np.random.Generator,
                        n: int | None = None) -> NDArray[np.intp]:
    """Low-variance (systematic) resampling: indexes of the particles to copy.

    One uniform ``u ~ U[0, 1/n)``; particle ``i`` is copied once for each of the ``n``
    pointers ``u + k/n`` (``k = 0..n−1``) that fall in its slice of the cumulative
    weights (Thrun, Burgard & Fox 2005, table 4.4 ``Low_variance_sampler``). Unbiased:
    the expected number of copies of particle ``i`` is ``n w_i``, and the count differs
    from it by less than one.

    Parameters
    ----------
    w : array_like, shape (N,)
        Normalised weights (they are renormalised).
    rng : numpy.random.Generator
        The only source of randomness.
    n : int, optional
        Number of draws (default ``N``).

    Returns
    -------
    ndarray of int, shape (n,)
        Non-decreasing indexes into the particle set.
    """
    wa = np.asarray(w, dtype=float)
    N = wa.shape[0]
    n = N if n is None else int(n)
    c = np.cumsum(wa)
    if not (c[-1] > 0 and math.isfinite(c[-1])) or (wa < 0).any():
        raise ValueError("weights must be non-negative, finite and not all zero")
    c /= c[-1]
    pointers = (rng.random() + np.arange(n)) / n
    idx = np.searchsorted(c, pointers, side="right")
    return np.minimum(idx, N - 1).astype(np.intp)
