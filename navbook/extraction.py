"""Feature extraction: beacons and (α, r)-lines from one step's raw sensor readings.

Toolbox counterparts: ``featureextr/beaconextr/extractbeacons`` and
``featureextr/lineextr/{extractlines, fitlinepolar, calccompactness, findregions,
calcendpoint, isneighbour, mahalanobisar}`` (manual sections 2.3 and 2.4; the exact
procedure, reproduced here to rounding, is ``spec/ALGORITHMS.md`` sections 6 and 7).

An extraction function turns the raw readings of one sensor in one step into the *local
map*: a list of features (:class:`navbook.features.PointFeature` for beacons,
:class:`navbook.features.ArLineFeature` for lines) expressed in the **robot frame**, the
sensor offset ``xs`` already applied. The setup file selects the function by name
(``params.sensor2.extractionfnc = 'extractlines'``); :func:`get_extractor` resolves that
name and :func:`register_extractor` adds your own.

Two layers:

- :func:`extract_beacons` and :func:`extract_lines` take ``navbook.io`` readings and
  settings and return features;
- :func:`extract_beacons_xy` and :func:`extract_lines_xy` do the work on plain arrays of
  sensor-frame Cartesian points and return every intermediate result (window fits,
  compactness, regions, raw segments, clusters), which is what the book plots.

:func:`extract_lines_xy` runs the phases of the algorithm, each its own function:
:func:`fit_windows` (1. sliding-window line fits), :func:`window_compactness` (2. model
fidelity), :func:`homogeneous_regions` and :func:`fit_segments` (3. segmentation into raw
segments), :func:`fuse_segments` (4. agglomerative fusion), :func:`line_segments`
(5. joint segments and the minimum-length test).

Index conventions: point indices, begin and end indices of segments and regions are
**0-based** (Python); segment, cluster and line *identifiers* are 1-based like the
toolbox's. A segment whose end index is smaller than its begin index wraps around the end of
a cyclic scan. :func:`segments_matrix` and :func:`lines_matrix` give the tables in the
manual's matrix layout (``[L, segs, lines] = extractlines(...)``).

Degenerate input, as a user would expect it:

- no reading in the step, an empty scan, or too few points for one window (non-cyclic
  ``n < windowsize + 1``, cyclic ``n < windowsize``): an empty local map;
- windows whose points are all identical (the line direction is undefined): never
  homogeneous, so a scan of identical points gives an empty local map;
- NaN or inf coordinates, x and y of different lengths: :class:`ExtractionInputError`
  naming the data file, line and fields (remove invalid ranges before extraction; dropping
  them silently would change which points are neighbours);
- an even ``windowsize`` or one below 3, a ``fusealpha`` outside (0, 1), a negative
  ``stdrho`` / ``minlength`` / ``beaconthreshdist``, a ``Cb`` that is not positive
  definite, a missing parameter: :class:`ExtractionInputError` naming the setup field;
- :func:`fit_line_polar` itself raises ``ValueError`` for fewer than 3 points, identical
  points, NaN/inf or a non-positive σ.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray

from navbook.geometry import _diffangleunwrap_scalar, compound, diffangleunwrap
from navbook.io.errors import NavbookInputError, excerpt
from navbook.registry import Registry, UnknownNameError
from navbook.stats import chi2inv, meanwm

__all__ = [
    "ExtractionInputError",
    "fit_line_polar",
    "compactness",
    "find_regions",
    "mahalanobis_ar",
    "endpoint",
    "is_neighbour",
    "segments_overlap",
    "RawSegment",
    "LineSegment",
    "LineRecord",
    "BeaconExtraction",
    "LineExtraction",
    "segments_matrix",
    "lines_matrix",
    "extract_beacons_xy",
    "extract_lines_xy",
    "fit_windows",
    "window_compactness",
    "homogeneous_regions",
    "fit_segments",
    "fuse_segments",
    "line_segments",
    "extract_beacons",
    "extract_lines",
    "get_extractor",
    "register_extractor",
    "available_extractors",
    "extractor_problems",
    "LineTables",
    "extract_line_tables",
    "EXTRACTORS",
    "UnknownExtractorError",
]

TWO_PI = 2.0 * np.pi


class ExtractionInputError(NavbookInputError):
    """Raw data or parameters that an extraction method cannot work with.

    A subclass of :class:`navbook.io.errors.NavbookInputError` (hence of ``ValueError``)
    with its ``file``, ``line`` and ``field`` attributes; the message names the reading
    (file, line, field) or the setup parameter (``params.windowsize``) concerned.
    """


# --------------------------------------------------------------------------------------
# helpers (public, toolbox names in the docstrings)
# --------------------------------------------------------------------------------------


def _point_rows(phi: NDArray, rho: NDArray) -> NDArray:
    """Per-point quantities a line fit needs, computed once per scan: shape ``(6, ...)``.

    Rows ``x, y, sin φ, cos φ, ρ sin 2φ, ρ cos 2φ`` (in this order) of points given in
    polar coordinates ``phi, rho`` of any shape. Stacking them in one array lets a fit
    gather all six with a single fancy index (``rows[:, idx]``).
    """
    s, c = np.sin(phi), np.cos(phi)
    return np.stack([rho * c, rho * s, s, c, rho * np.sin(2.0 * phi), rho * np.cos(2.0 * phi)])


def _line_from_moments(xm, ym, sxx, sxy, syy, W, fn):
    """The scalar part of ``fitlinepolar``: the line and the linear forms of its derivatives.

    Works on floats (``fn = math``, one refit) and elementwise on arrays (``fn = numpy``,
    many fits at once); the same code for both keeps the two paths identical.

    ``xm, ym`` is the (weighted) centroid, ``sxx, sxy, syy`` the (weighted) second moments
    about it, ``W`` the sum of the weights. With ``N = −2 sxy``, ``D = syy − sxx`` the line
    is ``α = atan2(N, D)/2``, ``r = xm cos α + ym sin α`` (made non-negative by α += π).
    The derivative of α by the range of point i is (spec §7.1, the original's
    ``(D ∂N − N ∂D) / (2 (N² + D²))``) ``u_i · (a_s sin φ_i + a_c cos φ_i + a_p ρ_i sin 2φ_i
    + a_q ρ_i cos 2φ_i)`` with the point's weight ``u_i``, and that of r is
    ``K1 ∂α/∂ρ_i + u_i cos(φ_i − α) / W``. Returns
    ``(alpha, r, cos α, sin α, K1, a_s, a_c, a_p, a_q, ok)``, ``ok`` false where the
    direction is undefined: ``N = D = 0`` relative to the spread, or a spread below
    ``1e-24`` of the squared distance from the origin (identical points).
    """
    N = -2.0 * sxy
    D = syy - sxx
    alpha = 0.5 * fn.atan2(N, D)
    r = xm * fn.cos(alpha) + ym * fn.sin(alpha)
    alpha = alpha + math.pi * (r < 0)  # r < 0: the same line with α + π and −r
    r = abs(r)
    ca, sa = fn.cos(alpha), fn.sin(alpha)
    Q = N * N + D * D
    a_s = (D * xm + N * ym) / Q
    a_c = (D * ym - N * xm) / Q
    a_p = -D / Q
    a_q = N / Q
    K1 = ym * ca - xm * sa
    spread = sxx + syy
    # Isotropic scatter, or no scatter beyond the rounding of the centroid (identical
    # points: their offsets from the rounded mean are parallel and look like a line).
    ok = (fn.hypot(N, D) > 1e-12 * spread) & (spread > 1e-24 * W * (xm * xm + ym * ym))
    return alpha, r, ca, sa, K1, a_s, a_c, a_p, a_q, ok


def _fit_batch(G: NDArray, sig2: NDArray | float, u: NDArray | None = None):
    """``fitlinepolar`` of many point sets at once, from gathered point rows.

    Parameters
    ----------
    G : ndarray, shape (6, ..., k)
        :func:`_point_rows` of each point set along the last axis.
    sig2 : float or ndarray, shape (..., k)
        Range variances σ² (a float: one σ for every point).
    u : ndarray, shape (..., k), optional
        Point weights. ``None``: all points weigh the same (then the weights cancel out of
        the fit and are left away). Padding entries get weight 0 (and, with an array
        ``sig2``, variance 0); for per-point σ pass ``u = 1/σ²``.

    Returns
    -------
    x : ndarray, shape (..., 2)
    C : ndarray, shape (..., 2, 2)
    degenerate : ndarray of bool, shape (...)
        Sets whose direction is undefined (their x and C are meaningless).
    """
    x, y = G[0], G[1]
    # Sums over the points (the last axis) as products with ones: numpy's reductions
    # along a short last axis cost several times more.
    one = np.ones(x.shape[-1])
    if u is None:
        W = x.shape[-1]
        xm = (x @ one) / W
        ym = (y @ one) / W
    else:
        W = u @ one
        xm = ((u * x) @ one) / W
        ym = ((u * y) @ one) / W
    dx = x - xm[..., None]
    dy = y - ym[..., None]
    udx, udy = (dx, dy) if u is None else (u * dx, u * dy)
    sxx = (udx * dx) @ one
    sxy = (udx * dy) @ one
    syy = (udy * dy) @ one
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha, r, ca, sa, K1, a_s, a_c, a_p, a_q, ok = _line_from_moments(
            xm, ym, sxx, sxy, syy, W, np)
        e = (..., None)  # broadcast the per-set values over the points
        da = a_s[e] * G[2] + a_c[e] * G[3] + a_p[e] * G[4] + a_q[e] * G[5]
        proj = ca[e] * G[3] + sa[e] * G[2]  # cos(φ_i − α)
        if u is None:
            dr = K1[e] * da + proj / W
        else:
            da = u * da
            dr = K1[e] * da + proj * (u / np.asarray(W)[e])
    if np.ndim(sig2) == 0:
        saa = ((da * da) @ one) * sig2
        srr = ((dr * dr) @ one) * sig2
        sar = ((da * dr) @ one) * sig2
    else:
        saa = (da * da * sig2) @ one
        srr = (dr * dr * sig2) @ one
        sar = (da * dr * sig2) @ one
    xo = np.stack([alpha, r], axis=-1)
    C = np.stack([saa, sar, sar, srr], axis=-1).reshape(xo.shape[:-1] + (2, 2))
    return xo, C, ~ok


def _fit_one(G: NDArray, sig2: float) -> tuple[NDArray, NDArray]:
    """``fitlinepolar`` of one point set, one σ for all points (the refits during fusion).

    The same formulas as :func:`_fit_batch` with ``u=None``; the per-point sums are
    matrix products and the scalar work is done on floats, which is several times
    cheaper than array code for one set of some hundred points. ``G``: ``(6, k)`` point
    rows. An undefined direction gives NaN; the fusion's next distance then raises
    ``ValueError`` (C1 + C2 not positive definite), as it did with the array code.
    """
    k = G.shape[1]
    m = G[:2].sum(axis=1) / k
    d = G[:2] - m[:, None]
    (sxx, sxy), (_, syy) = (d @ d.T).tolist()
    if sxy == 0.0 and syy == sxx:
        return np.full(2, np.nan), np.full((2, 2), np.nan)
    xm, ym = m.tolist()
    alpha, r, ca, sa, K1, a_s, a_c, a_p, a_q, _ = _line_from_moments(
        xm, ym, sxx, sxy, syy, k, math)
    coef = np.array([[a_s, a_c, a_p, a_q],
                     [K1 * a_s + sa / k, K1 * a_c + ca / k, K1 * a_p, K1 * a_q]])
    J = coef @ G[2:]  # rows ∂α/∂ρ_i, ∂r/∂ρ_i
    return np.array([alpha, r]), (J @ J.T) * sig2


def fit_line_polar(phi: ArrayLike, rho: ArrayLike | None = None,
                   sigma: ArrayLike | float | None = None
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted least-squares (α, r)-line through points in polar coordinates.

    Toolbox name: ``fitlinepolar``. Minimises the weighted sum of squared perpendicular
    distances of the points to the line ``x cos α + y sin α = r`` (weights ``σ_i⁻²``);
    the covariance is the first-order propagation of the range uncertainties ``σ_i``
    through the closed-form solution (angles are taken as exact). ``r`` is made
    non-negative, so ``α`` lies in ``[−π/2, 3π/2]``: ``α = ½ atan2(N, D)`` is in
    ``[−π/2, π/2]``, and exactly ``−π/2`` when ``N`` is a negative zero and ``D < 0``
    (points on a horizontal line below the origin). IEEE arithmetic gives the original
    the same signed zero, so the value is kept for compatibility.

    Parameters
    ----------
    phi : array_like, shape (n,) or (m, n); or shape (n, 3) when ``rho`` is omitted
        Bearings of the points in rad. Called with one ``(n, 3)`` array, its columns are
        ``θ, ρ, σ_ρ`` as in the toolbox (``fitlinepolar(P)``).
    rho : array_like, shape like ``phi``
        Ranges in m.
    sigma : float or array_like, broadcastable to ``phi``
        Standard deviations of the ranges in m, all ``> 0``.

    Returns
    -------
    x : ndarray, shape (2,) or (m, 2)
        ``(α, r)`` in rad and m.
    C : ndarray, shape (2, 2) or (m, 2, 2)
        ``[[σ_αα, σ_αr], [σ_αr, σ_rr]]``.

    Raises
    ------
    ValueError
        With fewer than 3 points, NaN or inf input, a ``σ`` that is not positive, or a
        degenerate point set whose direction is undefined (all points identical, or an
        isotropic scatter).

    Examples
    --------
    The manual's example (section 2.4.5):

    >>> P = [[1.9, 1, 0.1], [1.6, 1.1, 0.1], [1.3, 1.1, 0.1], [1, 1.4, 0.1], [0.7, 1.5, 0.1]]
    >>> x, C = fit_line_polar(P)
    >>> x.round(4)
    array([1.5969, 1.04  ])
    """
    if rho is None:
        P = np.asarray(phi, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"a single argument must be an (n, 3) array [theta rho sigma]; "
                             f"got shape {P.shape}")
        phi_a, rho_a, sig_a = P[:, 0], P[:, 1], P[:, 2]
    else:
        if sigma is None:
            raise ValueError("sigma is required when rho is given")
        phi_a = np.asarray(phi, dtype=float)
        rho_a = np.asarray(rho, dtype=float)
        try:
            phi_a, rho_a, sig_a = np.broadcast_arrays(phi_a, rho_a,
                                                      np.asarray(sigma, dtype=float))
        except ValueError as exc:
            raise ValueError(f"phi, rho and sigma do not broadcast: {exc}") from None
    if phi_a.ndim not in (1, 2):
        raise ValueError(f"phi must have shape (n,) or (m, n); got {phi_a.shape}")
    n = phi_a.shape[-1]
    if n < 3:
        raise ValueError(f"fit_line_polar needs at least 3 points, got {n}")
    for name, a in (("phi", phi_a), ("rho", rho_a), ("sigma", sig_a)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains NaN or inf")
    if not (sig_a > 0).all():
        raise ValueError("every sigma must be > 0")
    sig2 = sig_a * sig_a
    x, C, degenerate = _fit_batch(_point_rows(phi_a, rho_a), sig2, 1.0 / sig2)
    if np.any(degenerate):
        raise ValueError("degenerate point set: the line direction is undefined "
                         "(all points identical or an isotropic scatter)")
    return x, C


def _ar_distance(na, nr, s00, s01, s10, s11):
    """``νᵀ S⁻¹ ν`` for ``ν = (na, nr)``, ``S = [[s00, s01], [s10, s11]]`` (the adjugate).

    Elementwise on floats or arrays; written out because numpy's per-call overhead on
    2×2 matrices costs far more than the arithmetic.
    """
    det = s00 * s11 - s01 * s10
    return (na * (s11 * na - s01 * nr) + nr * (s00 * nr - s10 * na)) / det


def mahalanobis_ar(x1: ArrayLike, C1: ArrayLike, x2: ArrayLike, C2: ArrayLike
                   ) -> float | NDArray[np.float64]:
    """Squared Mahalanobis distance of two (α, r)-lines, α unwrapped.

    Toolbox name: ``mahalanobisar`` (which takes ``[α r σ_αα σ_rr σ_αr]`` rows).
    ``d = νᵀ (C1 + C2)⁻¹ ν`` with ``ν = (diffangleunwrap(α1, α2), r1 − r2)``.

    Parameters
    ----------
    x1, x2 : array_like, shape (2,) or (..., 2)
        ``(α, r)`` in rad, m; stacks broadcast.
    C1, C2 : array_like, shape (2, 2) or (..., 2, 2)

    Returns
    -------
    float or ndarray, shape (...)

    Raises
    ------
    ValueError
        On bad shapes or a ``C1 + C2`` that is not positive definite.
    """
    a1 = np.asarray(x1, dtype=float)
    a2 = np.asarray(x2, dtype=float)
    S = np.asarray(C1, dtype=float) + np.asarray(C2, dtype=float)
    if a1.shape[-1:] != (2,) or a2.shape[-1:] != (2,) or S.shape[-2:] != (2, 2):
        raise ValueError("x1, x2 must have shape (..., 2) and C1, C2 shape (..., 2, 2)")
    s00, s01, s10, s11 = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    if not np.all((s00 * s11 - s01 * s10 > 0) & (s00 > 0)):
        raise ValueError("C1 + C2 must be positive definite")
    d = _ar_distance(diffangleunwrap(a1[..., 0], a2[..., 0]), a1[..., 1] - a2[..., 1],
                     s00, s01, s10, s11)
    return float(d) if np.ndim(d) == 0 else d


def _mahalanobis_ar_floats(l1: tuple[float, ...], l2: tuple[float, ...]) -> float:
    """:func:`mahalanobis_ar` of two lines given as ``(α, r, C00, C01, C10, C11)`` floats.

    The fusion loop updates one row of distances (a few lines) per merge; plain floats
    are several times cheaper there than a vectorised call.
    """
    s00, s01, s10, s11 = l1[2] + l2[2], l1[3] + l2[3], l1[4] + l2[4], l1[5] + l2[5]
    if not (s00 * s11 - s01 * s10 > 0 and s00 > 0):
        raise ValueError("C1 + C2 must be positive definite")
    # diffangleunwrap's float path, called directly (it is what the dispatch picks)
    return _ar_distance(_diffangleunwrap_scalar(float(l1[0]), float(l2[0])), l1[1] - l2[1],
                        s00, s01, s10, s11)


def _inverse_parts(C: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Entries ``(i00, i01, i10, i11)`` of the inverses of 2×2 matrices ``C`` (..., 2, 2)."""
    c00, c01, c10, c11 = C[..., 0, 0], C[..., 0, 1], C[..., 1, 0], C[..., 1, 1]
    det = c00 * c11 - c01 * c10
    return c11 / det, -c01 / det, -c10 / det, c00 / det


def _compactness_parts(a, r, i00, i01, i10, i11):
    """``calccompactness`` of lines given as arrays (..., n): α, r and ``C⁻¹``'s entries.

    The 2×2 algebra is written out elementwise (numpy's per-call overhead on 2×2
    matrices costs far more than the arithmetic); sums over the n lines are products
    with ones (see :func:`_fit_batch`).
    """
    a = a - a.min(axis=-1, keepdims=True)
    a = np.where(a > np.pi, a - TWO_PI, a)
    one = np.ones(a.shape[-1])
    p00, p01, p10, p11 = (v @ one for v in (i00, i01, i10, i11))  # Σ C_k⁻¹
    b0 = (i00 * a + i01 * r) @ one  # Σ C_k⁻¹ x_k
    b1 = (i10 * a + i11 * r) @ one
    pdet = p00 * p11 - p01 * p10
    aw = (p11 * b0 - p01 * b1) / pdet  # the information-filter mean (Σ C_k⁻¹)⁻¹ Σ C_k⁻¹ x_k
    rw = (p00 * b1 - p10 * b0) / pdet
    na = diffangleunwrap(a, aw[..., None])
    nr = r - rw[..., None]
    return (na * (i00 * na + i01 * nr) + nr * (i10 * na + i11 * nr)) @ one


def _compactness_batch(x: NDArray, C: NDArray) -> NDArray:
    """``calccompactness`` over stacks: x (..., n, 2), C (..., n, 2, 2) -> (...)."""
    return _compactness_parts(x[..., 0], x[..., 1], *_inverse_parts(C))


def compactness(x: ArrayLike, C: ArrayLike) -> float | NDArray[np.float64]:
    """Model-fidelity measure of n (α, r)-lines: distances from their weighted mean.

    Toolbox name: ``calccompactness``. The α values are shifted so the smallest is 0 (an
    α more than π above it gets −2π), the lines are fused by the information filter
    (:func:`navbook.stats.meanwm`) and the result is the sum of the n squared Mahalanobis
    distances ``ν_kᵀ C_k⁻¹ ν_k`` of the lines from that mean (the mean is treated as
    exact; α differences unwrapped). With identity covariances it is the sum of squared
    Euclidean distances from the arithmetic mean.

    Parameters
    ----------
    x : array_like, shape (n, 2) or (..., n, 2)
        The lines' ``(α, r)``.
    C : array_like, shape (n, 2, 2) or (..., n, 2, 2)
        Their covariances, positive definite.

    Returns
    -------
    float or ndarray, shape (...)
    """
    xa = np.asarray(x, dtype=float)
    Ca = np.asarray(C, dtype=float)
    if xa.ndim < 2 or xa.shape[-1] != 2 or Ca.shape != xa.shape[:-1] + (2, 2):
        raise ValueError(f"x must have shape (..., n, 2) and C shape (..., n, 2, 2); "
                         f"got {xa.shape} and {Ca.shape}")
    if not (np.isfinite(xa).all() and np.isfinite(Ca).all()):
        raise ValueError("x or C contains NaN or inf")
    out = _compactness_batch(xa, Ca)
    return float(out) if out.ndim == 0 else out


_OPS: dict[str, Callable[[NDArray, Any], NDArray]] = {
    "==": np.equal, "~=": np.not_equal, "!=": np.not_equal, "<": np.less,
    ">": np.greater, "<=": np.less_equal, ">=": np.greater_equal,
}


def find_regions(x: ArrayLike, value: float, op: str = "==", cyclic: bool = False
                 ) -> NDArray[np.int64]:
    """Maximal runs of an array whose elements satisfy ``x op value``.

    Toolbox name: ``findregions``. With ``cyclic`` true and more than one run, a run that
    starts at the first element and one that ends at the last are joined into one run
    that wraps (begin > end); it becomes the *first* run and the last run is dropped.

    Parameters
    ----------
    x : array_like, shape (n,)
    value : float
        The toolbox's ``id``.
    op : {'==', '~=', '!=', '<', '>', '<=', '>='}
    cyclic : bool

    Returns
    -------
    ndarray of int, shape (k, 3)
        Rows ``(region id, begin, end)``: id 1-based, begin and end **0-based inclusive**
        indices. ``k = 0`` (shape ``(0, 3)``) when no element satisfies the relation
        (the toolbox returns −1 then).

    Raises
    ------
    ValueError
        If ``x`` is not 1-D or ``op`` is unknown (the toolbox returns −2, −3).

    Examples
    --------
    The manual's examples (it prints 1-based indices):

    >>> find_regions([-2, 1, 0, 2, -9, -6, 1, 2, -5, -4, -3], 0, "<") + [0, 1, 1]
    array([[ 1,  1,  1],
           [ 2,  5,  6],
           [ 3,  9, 11]])
    >>> find_regions([5, 0, 1, 5, 5, 0, 5, 5], 5, "==", cyclic=True) + [0, 1, 1]
    array([[1, 7, 1],
           [2, 4, 5]])
    """
    a = np.asarray(x)
    if a.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {a.shape}")
    if op not in _OPS:
        raise ValueError(f"unknown relation {op!r}; use one of {sorted(_OPS)}")
    m = np.asarray(_OPS[op](a, value), dtype=bool)
    dm = np.diff(np.concatenate([[False], m, [False]]).astype(np.int8))
    begins = np.flatnonzero(dm == 1)
    ends = np.flatnonzero(dm == -1) - 1
    if cyclic and begins.size > 1 and begins[0] == 0 and ends[-1] == a.size - 1:
        begins = np.concatenate([[begins[-1]], begins[1:-1]])
        ends = ends[:-1]
    k = begins.size
    return np.column_stack([np.arange(1, k + 1), begins, ends]).astype(np.int64)


def endpoint(p: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
    """Perpendicular projection of Cartesian point(s) onto an (α, r)-line.

    Toolbox name: ``calcendpoint``; used to turn the first and last point of a segment
    into the endpoints of the finite segment on its fitted line.

    Parameters
    ----------
    p : array_like, shape (2,) or (..., 2)
        Point(s) ``(x, y)`` in m.
    x : array_like, shape (2,) or (..., 2)
        Line ``(α, r)`` (``x cos α + y sin α = r``); broadcasts against ``p``.

    Returns
    -------
    ndarray, shape of the broadcast (..., 2)
    """
    pa = np.asarray(p, dtype=float)
    la = np.asarray(x, dtype=float)
    if pa.shape[-1:] != (2,) or la.shape[-1:] != (2,):
        raise ValueError("p and x must have a last axis of length 2")
    n = np.stack([np.cos(la[..., 0]), np.sin(la[..., 0])], axis=-1)
    dist = (pa * n).sum(axis=-1) - la[..., 1]
    return pa - dist[..., None] * n


def segments_overlap(b1: int, e1: int, b2: int, e2: int) -> bool:
    """Whether two scan segments ``(b1, e1)`` and ``(b2, e2)`` overlap.

    The rule of the toolbox's ``isneighbour`` (``spec/ALGORITHMS.md`` §7.5); a segment with
    ``e < b`` wraps around the end of a cyclic scan. With ``c11 = e1≥b1, c22 = e2≥b2,
    c12 = e1≥b2, c21 = e2≥b1`` they overlap iff
    ``(c11∧c22∧c12∧c21) ∨ (¬c11∧c22∧c12∧¬c21) ∨ (c11∧c22∧¬c12∧¬c21) ∨ (c11∧¬c22∧c12∧¬c21)``
    (the third term can never hold; it mirrors the original).
    """
    c11, c22, c12, c21 = e1 >= b1, e2 >= b2, e1 >= b2, e2 >= b1
    return bool((c11 and c22 and c12 and c21)
                or (not c11 and c22 and c12 and not c21)
                or (c11 and c22 and not c12 and not c21)
                or (c11 and not c22 and c12 and not c21))


def is_neighbour(segments: ArrayLike, i: int, j: int, *, overlap: bool = False,
                 cyclic: bool = False) -> bool:
    """Whether clusters ``i`` and ``j`` hold adjacent (and, optionally, overlapping) raw segments.

    Toolbox name: ``isneighbour``. True when some consecutive raw segments ``p, p+1``
    (also the last and the first when ``cyclic``) carry the cluster labels ``{i, j}`` and,
    with ``overlap`` true, those two segments also overlap (:func:`segments_overlap`).

    Parameters
    ----------
    segments : array_like of int, shape (m, 3)
        One row per raw segment in scan order: ``(cluster label, begin, end)``, begin and
        end 0-based inclusive indices (end < begin wraps).
    i, j : int
        Cluster labels.
    overlap : bool
    cyclic : bool

    Returns
    -------
    bool
    """
    s = np.asarray(segments, dtype=np.int64)
    if s.ndim != 2 or s.shape[1] != 3:
        raise ValueError(f"segments must have shape (m, 3); got {s.shape}")
    return _labels_adjacent(s[:, 0].tolist(), s[:, 1:].tolist(), int(i), int(j), overlap,
                            cyclic)


def _labels_adjacent(labels: list[int], bounds: Sequence[Sequence[int]], i: int, j: int,
                     overlap: bool, cyclic: bool) -> bool:
    """:func:`is_neighbour` on plain lists: ``labels[p]`` and ``bounds[p] = (begin, end)``."""
    if i == j:
        return False
    m = len(labels)
    for p in range(m if cyclic and m > 1 else m - 1):
        q = p + 1 if p + 1 < m else 0
        if (labels[p], labels[q]) in ((i, j), (j, i)) and (
                not overlap or segments_overlap(*bounds[p], *bounds[q])):
            return True
    return False


# --------------------------------------------------------------------------------------
# beacons
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BeaconExtraction:
    """Result of :func:`extract_beacons_xy`.

    Attributes
    ----------
    points : ndarray, shape (n, 2)
        The raw points in the robot frame.
    clusters : list of ndarray of int
        Point indices of every cluster in scan order (before the ``minnpoints`` test).
    accepted : ndarray of bool, shape (len(clusters),)
    x : ndarray, shape (k, 2)
        Beacon positions (information-filter means), robot frame, m.
    C : ndarray, shape (k, 2, 2)
        Their covariances.
    ids : ndarray of int, shape (k,)
        1, 2, … over the accepted clusters.
    """

    points: NDArray[np.float64]
    clusters: list[NDArray[np.int64]]
    accepted: NDArray[np.bool_]
    x: NDArray[np.float64]
    C: NDArray[np.float64]
    ids: NDArray[np.int64]


def _to_robot(x: ArrayLike, y: ArrayLike, xs: ArrayLike, what: str = "points"
              ) -> NDArray[np.float64]:
    xa = np.asarray(x, dtype=float).reshape(-1)
    ya = np.asarray(y, dtype=float).reshape(-1)
    if xa.shape != ya.shape:
        raise ExtractionInputError(f"{what}: x and y have different lengths "
                                   f"({xa.size} and {ya.size})")
    bad = ~(np.isfinite(xa) & np.isfinite(ya))
    if bad.any():
        raise ExtractionInputError(
            f"{what}: NaN or inf coordinates at point indices {np.flatnonzero(bad)[:10].tolist()}"
            " (remove invalid ranges before extraction)")
    xsa = np.asarray(xs, dtype=float).reshape(-1)
    if xsa.size == 1:
        xsa = np.repeat(xsa, 3)
    if xsa.shape != (3,) or not np.isfinite(xsa).all():
        raise ExtractionInputError(f"must be 3 finite numbers, got {xs!r}",
                                   field="params.sensor<i>.xs")
    if xa.size == 0:
        return np.zeros((0, 2))
    P = compound(xsa, np.column_stack([xa, ya, np.zeros_like(xa)]))
    return P[:, :2]


@functools.lru_cache(maxsize=32)
def _check_Cb(values: tuple[float, ...]) -> None:
    """Raise unless the 2×2 ``Cb`` (row-major ``values``) is symmetric positive definite.

    Cached: a run checks the same setup value at every step (failures are not cached).
    """
    Cba = np.array(values).reshape(2, 2)
    if not np.isfinite(Cba).all() or not np.allclose(Cba, Cba.T):
        raise ExtractionInputError(f"must be a symmetric 2x2 matrix, got {Cba.tolist()}",
                                   field="params.Cb")
    try:
        np.linalg.cholesky(Cba)
    except np.linalg.LinAlgError:
        raise ExtractionInputError(f"must be positive definite, got {Cba.tolist()}",
                                   field="params.Cb") from None


def extract_beacons_xy(x: ArrayLike, y: ArrayLike, *, beaconthreshdist: float,
                       minnpoints: int, Cb: ArrayLike, xs: ArrayLike = (0.0, 0.0, 0.0)
                       ) -> BeaconExtraction:
    """Beacon extraction on arrays of sensor-frame points (``extractbeacons``' core).

    1. ``p_R = xs ⊕ p_S``;
    2. walking the points in order, a gap larger than ``beaconthreshdist`` from point i to
       point i+1 (the last point compares with the first) closes a cluster at i;
    3. if the last gap closes no cluster, the last cluster is merged into the first
       (cyclic scan);
    4. clusters with at least ``minnpoints`` points become beacons: information-filter
       mean of their points, each with covariance ``Cb`` (so ``C = Cb / n``), numbered 1, 2,
       … in scan order (rejected clusters take no number).

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Beacon reflections in the sensor frame, m. ``n = 0`` gives an empty result.
    beaconthreshdist : float
        Jump distance for segmentation, m, ``> 0``.
    minnpoints : int
        Minimal number of points of a cluster, ``>= 1``.
    Cb : array_like, shape (2, 2)
        Covariance of one raw point, positive definite.
    xs : array_like, shape (3,)
        Robot-to-sensor transform ``(x, y, θ)``.

    Returns
    -------
    BeaconExtraction

    Raises
    ------
    ExtractionInputError
        On NaN/inf points, mismatched x and y, or invalid parameters.
    """
    thr = _check_pos_float(beaconthreshdist, "beaconthreshdist", allow_zero=True)
    nmin = _check_int(minnpoints, "minnpoints", lo=1)
    Cba = np.asarray(Cb, dtype=float)
    if Cba.shape != (2, 2):
        raise ExtractionInputError(f"must be a symmetric 2x2 matrix, got {Cb!r}",
                                   field="params.Cb")
    _check_Cb(tuple(Cba.ravel().tolist()))
    P = _to_robot(x, y, xs, "beacon points")
    n = P.shape[0]
    if n == 0:
        return BeaconExtraction(P, [], np.zeros(0, bool), np.zeros((0, 2)),
                                np.zeros((0, 2, 2)), np.zeros(0, np.int64))
    gaps = np.hypot(*(np.roll(P, -1, axis=0) - P).T)  # gap i -> i+1, last -> first
    closes = np.flatnonzero(gaps > thr)
    starts = np.concatenate([[0], closes + 1])
    bounds = [(int(b), int(e)) for b, e in zip(starts, np.append(closes, n - 1), strict=True)
              if b <= e]
    clusters = [np.arange(b, e + 1) for b, e in bounds]
    if not gaps[-1] > thr and len(clusters) > 1:
        clusters[0] = np.concatenate([clusters[-1], clusters[0]])
        clusters.pop()
    accepted = np.array([c.size >= nmin for c in clusters], dtype=bool)
    xs_out, Cs_out = [], []
    for c in (c for c, ok in zip(clusters, accepted, strict=True) if ok):
        xw, Cw = meanwm(P[c].T, np.repeat(Cba[:, :, None], c.size, axis=2))
        xs_out.append(xw)
        Cs_out.append(Cw)
    k = len(xs_out)
    return BeaconExtraction(
        P, clusters, accepted,
        np.array(xs_out).reshape(k, 2), np.array(Cs_out).reshape(k, 2, 2),
        np.arange(1, k + 1, dtype=np.int64))


# --------------------------------------------------------------------------------------
# lines
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RawSegment:
    """One raw segment: a homogeneous region widened by half a window (before fusion).

    Attributes
    ----------
    id : int
        1-based position in scan order (= its initial cluster id).
    cluster : int
        Cluster (line) label after fusion.
    begin, end : int
        0-based inclusive point indices (end < begin wraps around a cyclic scan).
    npoints : int
    x : ndarray, shape (2,)
        Its own fit ``(α, r)``.
    C : ndarray, shape (2, 2)
    """

    id: int
    cluster: int
    begin: int
    end: int
    npoints: int
    x: NDArray[np.float64]
    C: NDArray[np.float64]


@dataclass(frozen=True)
class LineSegment:
    """A finite segment: a connected run of a line's points (the manual's ``segs``).

    Attributes
    ----------
    id : int
        1-based, in order of lines then scan order.
    line : int
        Id of the line (cluster) it belongs to.
    nraw : int
        Number of raw segments it is made of.
    npoints : int
    x : ndarray, shape (2,)
        The ``(α, r)`` of the line it belongs to (the line is fitted to all its
        segments' points jointly).
    C : ndarray, shape (2, 2)
        That line's fit covariance (without the compensation terms).
    begin, end : int
        0-based inclusive point indices (end < begin wraps).
    start, stop : ndarray, shape (2,)
        The first and last point projected onto the line (robot frame, m).
    length : float
        ``|stop − start|`` in m.
    """

    id: int
    line: int
    nraw: int
    npoints: int
    x: NDArray[np.float64]
    C: NDArray[np.float64]
    begin: int
    end: int
    start: NDArray[np.float64]
    stop: NDArray[np.float64]
    length: float

    @property
    def trace(self) -> float:
        """Trace of the covariance."""
        return float(np.trace(self.C))


@dataclass(frozen=True)
class LineRecord:
    """A cluster's supporting infinite line (the manual's ``lines`` table).

    Attributes
    ----------
    id : int
        Cluster id (the id of the first raw segment fused into it).
    nraw, npoints : int
    x : ndarray, shape (2,)
        ``(α, r)``, α in ``[−π/2, 3π/2]`` (see :func:`fit_line_polar`).
    C : ndarray, shape (2, 2)
        Fit covariance plus the compensation terms (as in the local map).
    segments : tuple of int
        Ids of its :class:`LineSegment` s.
    length : float
        Length of its longest segment, m.
    accepted : bool
        Whether it passed the ``minlength`` test (only accepted lines enter the local map).
    """

    id: int
    nraw: int
    npoints: int
    x: NDArray[np.float64]
    C: NDArray[np.float64]
    segments: tuple[int, ...]
    length: float
    accepted: bool

    @property
    def nsegments(self) -> int:
        return len(self.segments)

    @property
    def trace(self) -> float:
        return float(np.trace(self.C))


@dataclass(frozen=True)
class LineExtraction:
    """Result of :func:`extract_lines_xy`, every stage of the algorithm.

    Attributes
    ----------
    points : ndarray, shape (n, 2)
        Points in the robot frame (m).
    phi, rho : ndarray, shape (n,)
        Their polar coordinates in the robot frame.
    centres : ndarray of int, shape (m,)
        Point indices at which a window line was fitted.
    window_x, window_C : ndarray, shape (m, 2) and (m, 2, 2)
        The window fits, in the order of ``centres``.
    compactness : ndarray, shape (n,)
        Model fidelity at every point; 0 where not computed.
    regions : ndarray of int, shape (k, 3)
        Homogeneous regions ``(id, begin, end)`` as point indices (before widening).
    raw_segments, segments, lines : lists
        :class:`RawSegment`, :class:`LineSegment`, :class:`LineRecord`.
    x, C, ids : ndarray, shape (k, 2), (k, 2, 2), (k,)
        The local map: accepted lines (compensated covariances), increasing id.
    endpoints : list of ndarray, shape (s, 2, 2)
        For each accepted line, start and stop of each of its segments.
    """

    points: NDArray[np.float64]
    phi: NDArray[np.float64]
    rho: NDArray[np.float64]
    centres: NDArray[np.int64]
    window_x: NDArray[np.float64]
    window_C: NDArray[np.float64]
    compactness: NDArray[np.float64]
    regions: NDArray[np.int64]
    raw_segments: list[RawSegment] = field(default_factory=list)
    segments: list[LineSegment] = field(default_factory=list)
    lines: list[LineRecord] = field(default_factory=list)
    x: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    C: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2, 2)))
    ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    endpoints: list[NDArray[np.float64]] = field(default_factory=list)


@functools.lru_cache(maxsize=64)
def _gate(p: float) -> float:
    return chi2inv(p, 2)


def segments_matrix(segments: Sequence[LineSegment]) -> NDArray[np.float64]:
    """The segment table in the manual's layout: one column per segment, 16 rows.

    Rows: 1 segment id, 2 line id, 3 number of raw segments, 4 number of points,
    5–6 α, r, 7–9 σ_αα, σ_rr, σ_αr, 10 trace, 11–12 begin and end index (0-based here),
    13–14 start point x, y, 15–16 end point x, y (robot frame).

    Returns
    -------
    ndarray, shape (16, k)
    """
    cols = [[s.id, s.line, s.nraw, s.npoints, s.x[0], s.x[1], s.C[0, 0], s.C[1, 1], s.C[0, 1],
             s.trace, s.begin, s.end, s.start[0], s.start[1], s.stop[0], s.stop[1]]
            for s in segments]
    return np.array(cols, dtype=float).reshape(len(cols), 16).T


def lines_matrix(lines: Sequence[LineRecord]) -> NDArray[np.float64]:
    """The line table in the manual's layout: one column per line.

    Rows: 1 line id, 2 number of segments, 3 number of raw segments, 4 number of points,
    5–6 α, r, 7–9 σ_αα, σ_rr, σ_αr (compensation terms included), 10 trace, 11… ids of
    its segments (padded with 0 up to the longest list).

    Returns
    -------
    ndarray, shape (10 + max segments, k)
    """
    width = max((len(rec.segments) for rec in lines), default=0)
    cols = [[rec.id, rec.nsegments, rec.nraw, rec.npoints, rec.x[0], rec.x[1], rec.C[0, 0],
             rec.C[1, 1], rec.C[0, 1], rec.trace]
            + list(rec.segments) + [0] * (width - len(rec.segments)) for rec in lines]
    return np.array(cols, dtype=float).reshape(len(cols), 10 + width).T


def _seg_indices(b: int, e: int, n: int) -> NDArray[np.int64]:
    if b <= e:
        return np.arange(b, e + 1)
    return np.concatenate([np.arange(b, n), np.arange(0, e + 1)])


def _union_runs(bounds: Sequence[tuple[int, int]], n: int, cyclic: bool
                ) -> list[tuple[int, int]]:
    """Connected runs of the union of index ranges ``(b, e)`` (``e < b`` wraps), in order.

    The runs :func:`find_regions` finds in the union's ``n``-point mask (with ``cyclic``
    the run through the end of the scan is joined to the one from its start and put
    first), computed from the few ranges rather than from the mask.
    """
    pieces = []
    for b, e in bounds:
        pieces.extend([(b, e)] if b <= e else [(b, n - 1), (0, e)])
    pieces.sort()
    runs = [list(pieces[0])]
    for b, e in pieces[1:]:
        if b <= runs[-1][1] + 1:  # overlapping or adjacent: one run
            runs[-1][1] = max(runs[-1][1], e)
        else:
            runs.append([b, e])
    if cyclic and len(runs) > 1 and runs[0][0] == 0 and runs[-1][1] == n - 1:
        runs = [[runs[-1][0], runs[0][1]]] + runs[1:-1]
    return [(b, e) for b, e in runs]


def _field(name: str) -> str:
    return name if "." in name else f"params.{name}"


def _check_pos_float(v: Any, name: str, *, allow_zero: bool = False) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ExtractionInputError(f"must be a number, got {v!r}", field=_field(name)) from None
    if not math.isfinite(f) or f < 0 or (f == 0 and not allow_zero):
        raise ExtractionInputError(f"must be a finite number {'>=' if allow_zero else '>'} 0, "
                                   f"got {v!r}", field=_field(name))
    return f


def _check_int(v: Any, name: str, *, lo: int) -> int:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ExtractionInputError(f"must be an integer, got {v!r}", field=_field(name)) from None
    if not math.isfinite(f) or f != int(f) or f < lo:
        raise ExtractionInputError(f"must be an integer >= {lo}, got {v!r}", field=_field(name))
    return int(f)


def _check_windowsize(v: Any) -> int:
    w = _check_int(v, "windowsize", lo=3)
    if w % 2 == 0:
        raise ExtractionInputError(f"must be odd (and >= 3), got {v!r}",
                                   field=_field("windowsize"))
    return w


def _check_prob(v: Any, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ExtractionInputError(f"must be a number, got {v!r}", field=_field(name)) from None
    if not 0.0 < f < 1.0:
        raise ExtractionInputError(f"must lie in (0, 1), got {v!r}", field=_field(name))
    return f


def extract_lines_xy(x: ArrayLike, y: ArrayLike, *, stdrho: float, windowsize: int,
                     threshfidel: float, fusealpha: float, minlength: float,
                     compensa: float = 0.0, compensr: float = 0.0, cyclic: bool = False,
                     xs: ArrayLike = (0.0, 0.0, 0.0)) -> LineExtraction:
    """Line extraction on arrays of sensor-frame points (``extractlines``' core).

    The algorithm of Arras (2003) exactly as the toolbox runs it (``spec/ALGORITHMS.md``
    §7): sliding-window fits (:func:`fit_line_polar`), compactness over three consecutive
    windows (:func:`compactness`), homogeneous regions under ``threshfidel``
    (:func:`find_regions`) widened by half a window into raw segments, agglomerative
    fusion of collinear segments at significance ``fusealpha`` (neighbours that overlap
    first, then neighbours, then any pair), the ``minlength`` test on each line's longest
    segment, and the compensation terms added to the variances.

    Parameters
    ----------
    x, y : array_like, shape (n,)
        Scan points in the sensor frame (m), in scan order.
    stdrho : float
        Range standard deviation σ_ρ of every point, m.
    windowsize : int
        Odd, ``>= 3``.
    threshfidel : float
        Compactness threshold.
    fusealpha : float
        Confidence level in (0, 1) of the fusion test (gate ``chi2inv(fusealpha, 2)``).
    minlength : float
        Minimal length of a line's longest segment, m.
    compensa, compensr : float
        Added to σ_αα (rad²) and σ_rr (m²) of every output line (the toolbox adds the
        values as they are, not squared).
    cyclic : bool
        Whether the scan is cyclic (360°; the last point neighbours the first).
    xs : array_like, shape (3,)
        Robot-to-sensor transform.

    Returns
    -------
    LineExtraction
        Empty local map when the scan has too few points for the window (non-cyclic:
        ``n < windowsize + 1``; cyclic: ``n < windowsize``) or no homogeneous region.

    Raises
    ------
    ExtractionInputError
        On NaN/inf coordinates or invalid parameters (e.g. an even ``windowsize``).

    Notes
    -----
    A window whose points are degenerate (all identical, direction undefined) gets
    compactness ``inf``, so it never seeds a region. In a cyclic scan a region so long
    that widening it by ``h`` on both sides would reach around onto itself (``length + 2h
    >= n``) gives a raw segment of the whole scan ``(0, n-1)``: the original's widening
    modulo n is not meaningful there (it would keep only part of the points). No scan of
    the datasets comes close (at most 44% of a scan).
    """
    w = _check_windowsize(windowsize)
    sig = _check_pos_float(stdrho, "params.sensor<i>.stdrho")
    tf = _check_pos_float(threshfidel, "threshfidel", allow_zero=True)
    fa = _check_prob(fusealpha, "fusealpha")
    ml = _check_pos_float(minlength, "minlength", allow_zero=True)
    ca = _check_pos_float(compensa, "compensa", allow_zero=True)
    cr = _check_pos_float(compensr, "compensr", allow_zero=True)
    cyc = bool(cyclic)

    P = _to_robot(x, y, xs, "scan points")
    n = P.shape[0]
    phi = np.arctan2(P[:, 1], P[:, 0])
    rho = np.hypot(P[:, 0], P[:, 1])
    comp = np.zeros(n)
    if (cyc and n < max(w, 3)) or (not cyc and n < w + 1):
        return LineExtraction(P, phi, rho, np.zeros(0, np.int64), np.zeros((0, 2)),
                              np.zeros((0, 2, 2)), comp, np.zeros((0, 3), np.int64))
    rows = _point_rows(phi, rho)  # (6, n), gathered by every fit below
    sig2 = sig * sig

    centres, wx, wC, wdeg = fit_windows(rows, w, sig2, cyc)                 # 1.
    ci, cval = window_compactness(wx, wC, wdeg, w, cyc)                       # 2.
    comp[ci] = cval
    regions, bounds = homogeneous_regions(cval, tf, n, w, cyc)                # 3.
    if not bounds:
        return LineExtraction(P, phi, rho, centres, wx, wC, comp, regions)
    raw_x, raw_C, npts, members = fit_segments(rows, bounds, sig2)
    labels, lx, lC = fuse_segments(rows, bounds, raw_x, raw_C, members, sig2,  # 4.
                                   _gate(fa), cyc)
    raw_segments = [RawSegment(k + 1, int(labels[k]) + 1, b, e, int(npts[k]), raw_x[k],
                               raw_C[k]) for k, (b, e) in enumerate(bounds)]
    segments, lines = line_segments(P, bounds, labels, lx, lC, ml, ca, cr, cyc)  # 5.
    acc = [rec for rec in lines if rec.accepted]
    k = len(acc)
    return LineExtraction(
        P, phi, rho, centres, wx, wC, comp, regions, raw_segments, segments, lines,
        np.array([rec.x for rec in acc]).reshape(k, 2),
        np.array([rec.C for rec in acc]).reshape(k, 2, 2),
        np.array([rec.id for rec in acc], dtype=np.int64),
        [np.array([[segments[i - 1].start, segments[i - 1].stop] for i in rec.segments])
         for rec in acc])


# The phases of extract_lines_xy, in the order of the algorithm (spec §7). Each takes and
# returns plain arrays; `rows` is _point_rows(phi, rho) of the whole scan, shape (6, n).
def fit_windows(rows: NDArray[np.float64], w: int, sig2: float, cyclic: bool
                ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64],
                           NDArray[np.bool_]]:
    """Phase 1: a line (:func:`fit_line_polar`) through every window of ``w`` points.

    The window at centre ``c`` holds the points ``c − h … c + h`` (``h = (w − 1)/2``);
    in a cyclic scan every point is a centre (indices modulo ``n``), otherwise the
    centres are ``h … n − 1 − h``. All windows are fitted at once, on strided views of
    the point rows (no copy).

    Parameters
    ----------
    rows : ndarray, shape (6, n)
        Point rows of the scan (:func:`_point_rows`).
    w : int
        Window size, odd.
    sig2 : float
        Range variance σ_ρ² of every point [m²].
    cyclic : bool

    Returns
    -------
    centres : ndarray of int, shape (m,)
    x : ndarray, shape (m, 2)
        ``(α, r)`` of each window's line.
    C : ndarray, shape (m, 2, 2)
    degenerate : ndarray of bool, shape (m,)
        Windows whose line direction is undefined (all points identical).
    """
    n = rows.shape[1]
    h = (w - 1) // 2
    centres = np.arange(n) if cyclic else np.arange(h, n - h)
    ext = np.concatenate([rows[:, n - h:], rows, rows[:, :h]], axis=1) if cyclic else rows
    x, C, degenerate = _fit_batch(sliding_window_view(ext, w, axis=1), sig2)
    return centres, x, C, degenerate


def window_compactness(x: NDArray[np.float64], C: NDArray[np.float64],
                       degenerate: NDArray[np.bool_], w: int, cyclic: bool
                       ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Phase 2: the model fidelity at each point: :func:`compactness` of three windows.

    Point ``i`` gets the compactness of the lines of the windows centred at ``i − 1``,
    ``i`` and ``i + 1`` (modulo ``n`` when cyclic; otherwise only the points that have
    all three). A triplet with a degenerate window gets ``inf``, so it never seeds a
    region.

    Parameters
    ----------
    x, C, degenerate
        The window fits of :func:`fit_windows`, ``m`` of them.
    w : int
        Window size.
    cyclic : bool

    Returns
    -------
    points : ndarray of int, shape (k,)
        The point indices that get a value (all ``m`` when cyclic, else ``m − 2``).
    values : ndarray, shape (k,)
    """
    m = x.shape[0]
    h = (w - 1) // 2
    if cyclic:
        points = np.arange(m)
        trip = (points[:, None] + np.arange(-1, 2)[None, :]) % m  # positions in centres
    else:
        points = np.arange(h + 1, m + h - 1)
        trip = (points - h)[:, None] + np.arange(-1, 2)[None, :]
    bad = degenerate[trip].any(axis=1)
    cx, cC = x, C
    if bad.any():  # placeholders for degenerate windows; their triplets get inf below
        cx, cC = x.copy(), C.copy()
        cx[degenerate], cC[degenerate] = 0.0, np.eye(2)
    # α, r and the inverse covariance of every window once, then gathered by triplet
    parts = np.stack([cx[:, 0], cx[:, 1], *_inverse_parts(cC)])[:, trip]  # (6, k, 3)
    with np.errstate(all="ignore"):
        values = _compactness_parts(*parts)
    values[bad] = np.inf
    return points, values


def homogeneous_regions(values: NDArray[np.float64], threshfidel: float, n: int, w: int,
                        cyclic: bool) -> tuple[NDArray[np.int64], list[tuple[int, int]]]:
    """Phase 3: segmentation into homogeneous regions, widened into raw segments.

    The runs of points with compactness below ``threshfidel`` (:func:`find_regions`,
    joined across the scan end when cyclic) are the regions; each widened by ``h`` points
    on both sides is a raw segment. In a cyclic scan a region so long that the widening
    would reach around onto itself becomes the whole scan ``(0, n − 1)``.

    Parameters
    ----------
    values : ndarray, shape (k,)
        The compactness of :func:`window_compactness`, in point order.
    threshfidel : float
    n : int
        Number of scan points.
    w : int
        Window size.
    cyclic : bool

    Returns
    -------
    regions : ndarray of int, shape (s, 3)
        ``(id, begin, end)`` as point indices (before widening).
    bounds : list of (begin, end)
        The raw segments, 0-based inclusive point indices (``end < begin`` wraps).
    """
    h = (w - 1) // 2
    reg = find_regions(values, threshfidel, "<", cyclic)
    if not cyclic:
        reg[:, 1:] += h + 1  # positions in `values` -> point indices
    bounds = []
    for _, b, e in reg.tolist():
        if cyclic and (e - b) % n + 1 + 2 * h >= n:
            bounds.append((0, n - 1))  # widening would wrap onto itself: the whole scan
        else:
            bounds.append(((b - h) % n, (e + h) % n))
    return reg, bounds


def fit_segments(rows: NDArray[np.float64], bounds: Sequence[tuple[int, int]], sig2: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64],
                            NDArray[np.bool_]]:
    """A line through the points of each raw segment (all at once, padded).

    Parameters
    ----------
    rows : ndarray, shape (6, n)
    bounds : list of (begin, end)
        Segments of :func:`homogeneous_regions`; a segment's points are ``b, b + 1, …``
        modulo ``n``.
    sig2 : float

    Returns
    -------
    x : ndarray, shape (s, 2)
    C : ndarray, shape (s, 2, 2)
    npoints : ndarray of int, shape (s,)
    members : ndarray of bool, shape (s, n)
        ``members[k, i]``: point ``i`` belongs to segment ``k``.
    """
    n = rows.shape[1]
    npts = np.array([(e - b) % n + 1 for b, e in bounds])
    # padded to the longest segment; padding has weight 0
    offs = np.arange(npts.max())
    valid = offs[None, :] < npts[:, None]
    pidx = np.where(valid, (np.array([b for b, _ in bounds])[:, None] + offs) % n, 0)
    x, C, _ = _fit_batch(rows[:, pidx], sig2, valid.astype(float))
    members = np.zeros((len(bounds), n), dtype=bool)
    members[np.nonzero(valid)[0], pidx[valid]] = True
    return x, C, npts, members


def fuse_segments(rows: NDArray[np.float64], bounds: Sequence[tuple[int, int]],
                  x: NDArray[np.float64], C: NDArray[np.float64], members: NDArray[np.bool_],
                  sig2: float, gate: float, cyclic: bool
                  ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Phase 4: agglomerative fusion of collinear raw segments (spec §7.4).

    Every raw segment starts as its own cluster. Repeatedly, the pair of clusters ``i <
    j`` with the smallest :func:`mahalanobis_ar` distance below ``gate`` is fused — in
    mode 2 only if they hold adjacent raw segments that overlap, in mode 1 only if
    adjacent (:func:`is_neighbour`), in mode 0 always; a pair that fails its mode's test
    is marked and skipped until a fusion changes it. When no candidate is left the mode
    drops (2 → 1 → 0); the fusion ends after mode 0. Fusing ``j`` into ``i`` relabels
    ``j``'s segments, refits one line to the union of their points and recomputes ``i``'s
    distances.

    Parameters
    ----------
    rows : ndarray, shape (6, n)
    bounds : list of (begin, end)
        The raw segments, in scan order.
    x, C : ndarray, shape (s, 2) and (s, 2, 2)
        Their lines (:func:`fit_segments`); not changed.
    members : ndarray of bool, shape (s, n)
        Their points; not changed.
    sig2 : float
    gate : float
        ``chi2inv(fusealpha, 2)``.
    cyclic : bool

    Returns
    -------
    labels : ndarray of int, shape (s,)
        0-based cluster of every raw segment: the lowest segment index fused into it.
    x, C : ndarray, shape (s, 2) and (s, 2, 2)
        The line of each cluster at its label's row (other rows are stale).
    """
    nseg = len(bounds)
    labels = np.arange(nseg)
    members = members.copy()
    lx, lC = x.copy(), C.copy()  # current line of every cluster id, and as a list of
    # (α, r, C00, C01, C10, C11) floats for the float distances (_mahalanobis_ar_floats)
    flat_lines = np.concatenate([lx, lC.reshape(nseg, 4)], axis=1).tolist()
    # D and marks are kept symmetric (a cluster's distances are one row). Its first
    # minimum in row-major order is then the upper-triangle pair (i < j) with the lowest
    # i, then j, as in the original. inf marks a pair that is gone (and the diagonal).
    D = mahalanobis_ar(lx[:, None], lC[:, None], lx[None, :], lC[None, :])  # (nseg, nseg)
    np.fill_diagonal(D, np.inf)
    marks = np.zeros((nseg, nseg), dtype=np.int8)

    def fuse(i: int, j: int) -> None:
        labels[labels == j] = i
        members[i] |= members[j]
        fx, fC = _fit_one(rows[:, members[i]], sig2)
        lx[i], lC[i], lx[j], lC[j] = fx, fC, fx, fC
        flat_lines[i] = flat_lines[j] = [*fx.tolist(), *fC.ravel().tolist()]
        # only pairs with a positive distance are recomputed (as in the original)
        row = D[i]
        sel = (row > 0) & (row < np.inf)
        sel[j] = False  # j's row and column are dropped below
        li = flat_lines[i]
        d = [_mahalanobis_ar_floats(li, flat_lines[k]) for k in np.flatnonzero(sel).tolist()]
        D[i, sel] = d
        D[sel, i] = d
        marks[i, sel] = 0
        marks[sel, i] = 0
        D[j, :] = np.inf
        D[:, j] = np.inf
        marks[j, :] = 0
        marks[:, j] = 0

    mode = 2
    while True:
        Dm = np.where(marks == mode, np.inf, D) if mode else D
        i, j = divmod(int(Dm.argmin()), nseg)
        if not Dm[i, j] < gate:  # also when no candidate is left (all inf)
            if mode == 0:
                break
            mode -= 1
            continue
        if mode == 0 or _labels_adjacent(labels.tolist(), bounds, i, j, mode == 2, cyclic):
            fuse(i, j)
        else:
            marks[i, j] = marks[j, i] = mode
    return labels, lx, lC


def line_segments(P: NDArray[np.float64], bounds: Sequence[tuple[int, int]],
                  labels: NDArray[np.int64], x: NDArray[np.float64], C: NDArray[np.float64],
                  minlength: float, compensa: float = 0.0, compensr: float = 0.0,
                  cyclic: bool = False) -> tuple[list[LineSegment], list[LineRecord]]:
    """Phase 5: each cluster's joint segments and the minimum-length test (spec §7.6).

    For every cluster in increasing id, the connected runs of the union of its raw
    segments are its segments; their first and last points projected onto the cluster's
    line (:func:`endpoint`) give their length. The line is accepted when its longest
    segment is at least ``minlength`` long; ``compensa``, ``compensr`` are added to its
    σ_αα, σ_rr.

    Parameters
    ----------
    P : ndarray, shape (n, 2)
        The scan points (robot frame).
    bounds : list of (begin, end)
        The raw segments.
    labels, x, C
        The clusters of :func:`fuse_segments`.
    minlength, compensa, compensr : float
    cyclic : bool

    Returns
    -------
    segments : list of LineSegment
    lines : list of LineRecord
        One per cluster, with its ``accepted`` flag.
    """
    n = P.shape[0]
    lab = labels.tolist()
    segments: list[LineSegment] = []
    lines: list[LineRecord] = []
    comp_add = np.array([[compensa, 0.0], [0.0, compensr]])
    Px, Py = P[:, 0].tolist(), P[:, 1].tolist()
    for cid in sorted(set(lab)):
        mine = [k for k in range(len(lab)) if lab[k] == cid]
        xl, Cl = x[cid], C[cid]
        a, r = xl.tolist()
        na, nb = math.cos(a), math.sin(a)
        runs = _union_runs([bounds[k] for k in mine], n, cyclic)
        seg_ids = []
        best = 0.0
        for b, e in runs:
            # calcendpoint of the run's first and last point (see endpoint())
            pe = []
            for p in (b, e):
                dist = Px[p] * na + Py[p] * nb - r
                pe.append((Px[p] - dist * na, Py[p] - dist * nb))
            length = math.hypot(pe[1][0] - pe[0][0], pe[1][1] - pe[0][1])
            best = max(best, length)
            # raw segments whose first point lies in this run
            nraw = sum(1 for k in mine if (bounds[k][0] - b) % n <= (e - b) % n)
            sid = len(segments) + 1
            pe_arr = np.array(pe)
            segments.append(LineSegment(sid, cid + 1, nraw, (e - b) % n + 1, xl, Cl, b, e,
                                        pe_arr[0], pe_arr[1], length))
            seg_ids.append(sid)
        npoints = sum((e - b) % n + 1 for b, e in runs)
        lines.append(LineRecord(cid + 1, len(mine), npoints, xl, Cl + comp_add,
                                tuple(seg_ids), best, bool(best >= minlength)))
    return segments, lines


# --------------------------------------------------------------------------------------
# the Reading / Feature layer
# --------------------------------------------------------------------------------------


def _reading_error(msg: str, reading: Any, sensor: Any, field: str) -> ExtractionInputError:
    """An input error located at the reading's data file and line."""
    file = getattr(sensor, "datafile", None)
    line = getattr(reading, "line", None) or None
    t = getattr(reading, "time", None)
    if t is not None:
        msg = f"{msg} (reading at time {t})"
    return ExtractionInputError(msg, file=file, line=line, field=field, kind="data file")


def _last_xy(readings: Sequence[Any], sensor: Any, what: str
             ) -> tuple[NDArray, NDArray, Any] | None:
    if readings is None or len(readings) == 0:
        return None
    r = readings[-1]
    try:
        xv, yv = r["data2"], r["data3"]
    except (KeyError, IndexError, TypeError) as exc:
        raise _reading_error(
            f"{what} needs fields data2 (x) and data3 (y) in the sensor frame (an index "
            f"string like '1,2,3,4:2:end,5:2:end'): {exc}", r, sensor, "data2, data3") from None
    xa = np.atleast_1d(np.asarray(xv, dtype=float))
    ya = np.atleast_1d(np.asarray(yv, dtype=float))
    if xa.shape != ya.shape:
        raise _reading_error(f"data2 and data3 differ in length ({xa.size} and {ya.size})",
                             r, sensor, "data2, data3")
    bad = ~(np.isfinite(xa) & np.isfinite(ya))
    if bad.any():
        raise _reading_error(f"NaN or inf coordinates at point indices "
                             f"{np.flatnonzero(bad)[:10].tolist()}", r, sensor, "data2, data3")
    return xa, ya, r


def _param(params: Any, name: str) -> Any:
    v = getattr(params, name, None)
    if v is None:
        extra = getattr(params, "extra", None) or {}
        v = extra.get(name) if isinstance(extra, dict) else None
    if v is None:
        raise ExtractionInputError("not defined in the setup file, but the extraction "
                                   "needs it", field=f"params.{name}")
    return v


def _sensor_xs(sensor: Any) -> NDArray[np.float64]:
    xs = getattr(sensor, "xs", None)
    return np.zeros(3) if xs is None else np.asarray(xs, dtype=float).reshape(-1)


def extract_beacons(readings: Sequence[Any], sensor: Any, params: Any) -> list:
    """Extract beacons (point features) from one step's readings of a beacon sensor.

    Toolbox name: ``extractbeacons``. Uses the *last* reading of the step (the one
    nearest the master time; the datasets have exactly one), its fields ``data2`` (x) and
    ``data3`` (y) in the sensor frame, ``sensor.xs``, and ``params.beaconthreshdist``,
    ``params.minnpoints``, ``params.Cb``. See :func:`extract_beacons_xy` for the method.
    ``params.ignoredist`` is not used (neither by the original).

    Parameters
    ----------
    readings : list of navbook.io.Reading
        The step's readings of the sensor; empty gives an empty local map.
    sensor : navbook.io.SensorSettings
    params : navbook.io.AlgorithmParams

    Returns
    -------
    list of navbook.features.PointFeature
        Robot frame, ids 1, 2, …, in scan order.

    Raises
    ------
    ExtractionInputError
        NaN/inf coordinates (naming the reading), missing or invalid parameters.
    """
    from navbook.features import PointFeature

    thr = _param(params, "beaconthreshdist")
    nmin = _param(params, "minnpoints")
    Cb = _param(params, "Cb")
    got = _last_xy(readings, sensor, "extractbeacons")
    if got is None:
        return []
    xa, ya, _ = got
    res = extract_beacons_xy(xa, ya, beaconthreshdist=thr, minnpoints=nmin, Cb=Cb,
                             xs=_sensor_xs(sensor))
    return [PointFeature(int(i), x, C) for i, x, C in zip(res.ids, res.x, res.C, strict=True)]


def extract_range_bearing(readings: Sequence[Any], sensor: Any, params: Any) -> list:
    """Range–bearing observations of point features from one step's readings.

    Toolbox counterpart: none (navbook's range–bearing sensor, :mod:`navbook.sim`). Uses
    the *last* reading of the step, its fields ``data2`` (ranges ρ, m) and ``data3``
    (bearings φ, rad) in the sensor frame, each measurement with the covariance
    ``diag(stdrho², stdphi²)`` (``params.sensorN.stdrho``, ``params.sensorN.stdphi``).
    With a sensor offset ``xs``, the measurement is moved into the robot frame:
    ``p_R = xs ⊕ (ρ cos φ, ρ sin φ)``, ``(ρ_R, φ_R)`` its polar form, covariance by the
    Jacobian of that map.

    Returns
    -------
    list of navbook.features.RangeBearingFeature
        Robot frame, ids 1, 2, … in reading order.
    """
    from navbook.features import RangeBearingFeature

    got = _last_xy(readings, sensor, "extractrangebearing")
    if got is None:
        return []
    rho, phi, _ = got
    sr = getattr(sensor, "stdrho", None)
    sp = (getattr(sensor, "extra", None) or {}).get("stdphi")
    if sr is None or sp is None or not (float(sr) > 0 and float(sp) > 0):
        raise ExtractionInputError("extractrangebearing needs sensor stdrho > 0 [m] and "
                                   "stdphi > 0 [rad]", field="params.sensorN.stdphi")
    Cs = np.diag([float(sr) ** 2, float(sp) ** 2])
    xs = _sensor_xs(sensor)
    out = []
    for k, (r, f) in enumerate(zip(rho, phi, strict=True)):
        z, C = np.array([r, f]), Cs
        if np.any(xs != 0):
            c, s_ = math.cos(xs[2]), math.sin(xs[2])
            cf, sf = math.cos(f), math.sin(f)
            ps = np.array([r * cf, r * sf])
            R = np.array([[c, -s_], [s_, c]])
            p = R @ ps + xs[:2]
            rr = math.hypot(p[0], p[1])
            Jp = np.array([[p[0] / rr, p[1] / rr], [-p[1] / rr ** 2, p[0] / rr ** 2]])
            J = Jp @ R @ np.array([[cf, -r * sf], [sf, r * cf]])
            z, C = np.array([rr, math.atan2(p[1], p[0])]), J @ Cs @ J.T
        out.append(RangeBearingFeature(k + 1, z, C))
    return out


def extract_lines(readings: Sequence[Any], sensor: Any, params: Any) -> list[Any]:
    """Extract (α, r)-lines from one step's readings of a range sensor.

    Toolbox name: ``extractlines``. Uses the last reading of the step, its fields
    ``data2`` (x) and ``data3`` (y) in the sensor frame (in the order the index string
    produces; it matters), ``sensor.xs``, ``sensor.stdrho`` and ``params.windowsize``,
    ``threshfidel``, ``fusealpha``, ``minlength``, ``compensa``, ``compensr``, ``cyclic``.
    See :func:`extract_lines_xy` for the method.

    Parameters
    ----------
    readings : list of navbook.io.Reading
        Empty gives an empty local map.
    sensor : navbook.io.SensorSettings
    params : navbook.io.AlgorithmParams

    Returns
    -------
    list of navbook.features.ArLineFeature
        Robot frame, increasing cluster id (the feature's id); ``endpoints`` of shape
        ``(k, 2, 2)`` hold the start and stop point of each of the line's segments.
        :func:`extract_line_tables` also gives the segment and line tables.

    Raises
    ------
    ExtractionInputError
        NaN/inf coordinates (naming the reading), missing or invalid parameters (e.g. an
        even or too small ``windowsize``).
    """
    return _extract_lines(readings, sensor, params).features


def _extract_lines(readings: Sequence[Any], sensor: Any, params: Any) -> LineTables:
    from navbook.features import ArLineFeature

    kw = dict(
        stdrho=getattr(sensor, "stdrho", None),
        windowsize=_param(params, "windowsize"),
        threshfidel=_param(params, "threshfidel"),
        fusealpha=_param(params, "fusealpha"),
        minlength=_param(params, "minlength"),
        compensa=_param(params, "compensa"),
        compensr=_param(params, "compensr"),
        cyclic=bool(_param(params, "cyclic")),
    )
    if kw["stdrho"] is None:
        raise ExtractionInputError(f"sensor {getattr(sensor, 'name', '')!r} has no stdrho, "
                                   "which extractlines needs", field="params.sensor<i>.stdrho")
    got = _last_xy(readings, sensor, "extractlines")
    if got is None:
        xa = ya = np.zeros(0)
    else:
        xa, ya, _ = got
    res = extract_lines_xy(xa, ya, xs=_sensor_xs(sensor), **kw)
    feats = [ArLineFeature(int(i), x, C, endpoints=e)
             for i, x, C, e in zip(res.ids, res.x, res.C, res.endpoints, strict=True)]
    return LineTables(feats, res.segments, res.lines)


@dataclass(frozen=True)
class LineTables:
    """What :func:`extract_line_tables` returns: the manual's ``[L, segs, lines]``.

    Attributes
    ----------
    features : list of navbook.features.ArLineFeature
        The local map, as :func:`extract_lines` returns it.
    segments : list of LineSegment
        Every raw segment.
    lines : list of LineRecord
        Every cluster, with its ``accepted`` flag (minimum length).
    """

    features: list[Any]
    segments: list[LineSegment]
    lines: list[LineRecord]


def extract_line_tables(readings: Sequence[Any], sensor: Any, params: Any) -> LineTables:
    """:func:`extract_lines` with its segment and line tables (toolbox ``[L, segs, lines]
    = extractlines(...)``).

    Returns
    -------
    LineTables
        ``features`` (what :func:`extract_lines` returns), ``segments``, ``lines``.
    """
    return _extract_lines(readings, sensor, params)


# --------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------

Extractor = Callable[..., list]


class UnknownExtractorError(ExtractionInputError, UnknownNameError):
    """An ``extractionfnc`` no extraction function is registered under.

    Both an :class:`ExtractionInputError` (bad setup input, naming the field) and the
    registries' common :class:`navbook.registry.UnknownNameError`.
    """

    def __init__(self, message: str, *, name: str = "", known: list[str] | None = None
                 ) -> None:
        ExtractionInputError.__init__(self, message,
                                      field="params.sensor<i>.extractionfnc")
        self.name = name
        self.known = list(known or [])


#: The extraction functions by setup name (a :class:`navbook.registry.Registry`: one case
#: rule, an error on a duplicate name, :class:`UnknownExtractorError` on lookup).
EXTRACTORS: Registry[Extractor] = Registry("extraction function",
                                           lookup_error=UnknownExtractorError)
_REGISTRY = EXTRACTORS  # the name tests and older code use


# The setup parameters each built-in extractor reads ("sensor.X" is the sensor's own
# params.sensorN.X). extractor_problems() reports missing ones before a run, naming
# the setup file and the field; a user's extractor may declare ``requires`` the same way.
extract_beacons.requires = ("beaconthreshdist", "minnpoints", "Cb")  # type: ignore[attr-defined]
extract_range_bearing.requires = ("sensor.stdrho",)  # type: ignore[attr-defined]
extract_lines.requires = ("windowsize", "threshfidel", "fusealpha",  # type: ignore[attr-defined]
                          "minlength", "compensa", "compensr", "cyclic", "sensor.stdrho")


def register_extractor(name: str, fn: Extractor, *, replace: bool = False,
                       overwrite: bool | None = None) -> None:
    """Make an extraction function selectable by name (``params.sensor<i>.extractionfnc``).

    Parameters
    ----------
    name : str
        Looked up case-insensitively (the rule of :mod:`navbook.registry`).
    fn : callable
        ``fn(readings, sensor, params) -> list[Feature]`` (robot frame).
    replace : bool
        Allow replacing an existing name (also a built-in one). Registering the same
        function again, or a re-definition of it (a re-run notebook cell), needs none.
    overwrite : bool, optional
        The former name of ``replace``.

    Raises
    ------
    ValueError
        Empty name or a non-callable ``fn``;
        :class:`navbook.registry.DuplicateNameError` (a ``ValueError``) for a name taken
        by another function without ``replace``.
    """
    if not callable(fn):
        raise ValueError(f"extractor {name!r} must be callable, got {fn!r}")
    EXTRACTORS.register(name, fn, replace=replace or bool(overwrite))


def get_extractor(name: str) -> Extractor:
    """The extraction function registered under ``name``.

    Accepts the setup files' names ``'extractlines'`` and ``'extractbeacons'`` (and
    ``'extract_lines'``, ``'lines'``, ``'extract_beacons'``, ``'beacons'``), plus any
    name given to :func:`register_extractor`; case-insensitive.

    Raises
    ------
    UnknownExtractorError
        (an :class:`ExtractionInputError` and a :class:`navbook.registry.UnknownNameError`)
        for an unknown or empty name, suggesting the closest one (an empty
        ``extractionfnc`` means the sensor gives no observations; check that before
        calling).
    """
    return EXTRACTORS.get(name)


def extractor_problems(experiment: Any) -> list[NavbookInputError]:
    """What the extraction functions of an experiment's sensors need that it lacks.

    For every sensor with an ``extractionfnc``, in sensor order: the name is registered
    (:func:`get_extractor`), and the parameters the function declares in its optional
    attribute ``requires`` (a tuple of names: ``"windowsize"`` for ``params.windowsize``
    or a user field of that name, ``"sensor.stdrho"`` for the sensor's own
    ``params.sensorN.stdrho``) are present. An extractor without ``requires`` is not
    checked. Reading a setup file does not check any of this (the extractors registered
    are not the setup file's business); :func:`navbook.slam.slam_problems` does.

    Parameters
    ----------
    experiment : navbook.io.Experiment

    Returns
    -------
    list of navbook.io.SetupFileError
        Each naming the setup file, the field and (when known) its line.
    """
    out: list[NavbookInputError] = []
    for i, s in sorted(experiment.sensors.items()):
        if not s.extractionfnc:
            continue
        try:
            fn = get_extractor(s.extractionfnc)
        except UnknownExtractorError as e:
            out.append(experiment.field_error(
                f"sensor{i}.extractionfnc",
                f"{e.reason}; register others with navbook.extraction.register_extractor"))
            continue
        for name in getattr(fn, "requires", None) or ():
            name = str(name)
            if name.startswith("sensor."):
                key = name[len("sensor."):]
                present = getattr(s, key, None) is not None or s.extra.get(key) is not None
                path = f"sensor{i}.{key}"
            else:
                key = name
                present = (getattr(experiment.params, key, None) is not None
                           or experiment.params.extra.get(key) is not None)
                path = key
            if not present:
                out.append(experiment.field_error(
                    path, f"is missing: the extraction function "
                    f"{excerpt(s.extractionfnc, 40)!r} of sensor {i} needs it"))
    return out


def available_extractors() -> list[str]:
    """Names :func:`get_extractor` accepts, sorted."""
    return EXTRACTORS.names()


for _n in ("extractlines", "extract_lines", "lines"):
    register_extractor(_n, extract_lines)
for _n in ("extractbeacons", "extract_beacons", "beacons"):
    register_extractor(_n, extract_beacons)
for _n in ("extractrangebearing", "extract_range_bearing", "rangebearing"):
    register_extractor(_n, extract_range_bearing)
del _n
