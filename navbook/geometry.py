"""Spatial relationships in 2-D (Smith, Self & Cheeseman) and angle helpers.

A pose (or transform) is ``x = (x, y, theta)`` in metres and radians, stored as a
1-D array of shape ``(3,)``. Every function also accepts a stack of poses of shape
``(..., 3)`` and then returns the matching stack, so that whole trajectories can be
processed without a Python loop.

The functions reproduce the CAS toolbox's ``lib`` folder exactly (see
``spec/ALGORITHMS.md`` section 1): in particular, the orientation returned by
:func:`compound` and :func:`icompound` is folded *once* into ``[0, 2*pi)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "compound",
    "icompound",
    "j1comp",
    "j2comp",
    "jinv",
    "diffangleunwrap",
    "setangletorange",
    "wrap_angle",
    "circular_mean",
    "fold_once",
    "real_array",
]

TWO_PI = 2.0 * np.pi


def real_array(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float array, refusing what ``np.asarray(x, dtype=float)`` would cast
    silently (complex numbers lose their imaginary part) or report obscurely (a ragged
    list: "setting an array element with a sequence").

    Raises
    ------
    TypeError
        Complex numbers, or values that are not numbers (strings, objects).
    ValueError
        Rows of different lengths.
    """
    if isinstance(x, np.ndarray) and x.dtype == np.float64:
        return x
    try:
        a = np.asarray(x)
    except ValueError:
        raise ValueError(f"{name} must be a regular array of numbers (rows of equal "
                         "length), got a ragged sequence") from None
    if a.dtype.kind == "c":
        raise TypeError(f"{name} must be real numbers, got complex ones")
    if a.dtype.kind not in "biuf":
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be numbers, got an array of "
                            f"{a.dtype.name}") from None
        return a
    return a.astype(float, copy=False)


def _real_scalar(v: object, name: str) -> None:
    if isinstance(v, complex | np.complexfloating):
        raise TypeError(f"{name} must be a real number, got a complex one")
    if isinstance(v, str | bytes | np.str_ | np.bytes_):
        raise TypeError(f"{name} must be a number, got a string")


def _as_poses(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a float array of shape ``(..., 3)``, or raise ``ValueError``."""
    a = real_array(x, name)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(
            f"{name} must be a pose of shape (3,) or a stack of shape (..., 3), "
            f"got shape {a.shape}"
        )
    if np.isnan(a).any():
        raise ValueError(f"{name} contains NaN")
    return a


def _as_angles(a: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = real_array(a, name)
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN")
    return arr


def fold_once(theta: ArrayLike, *, half_open: bool = True) -> NDArray[np.float64] | float:
    """Fold an angle into ``[0, 2*pi)`` by adding or subtracting ``2*pi`` at most once.

    This is how the original toolbox normalises the orientation in ``compound``,
    ``icompound`` and ``robotdd/predict``: the input is assumed to lie within
    ``[-2*pi, 4*pi)``, which holds whenever two angles in ``[0, 2*pi)`` are added.
    (Angle folding lives here only: :func:`fold_once` is the original's one-shot rule,
    :func:`setangletorange` the full one; the rest of navbook calls these two.)

    Parameters
    ----------
    theta : float or array_like
        Angle(s) in radians.
    half_open : bool
        A tiny negative angle plus ``2*pi`` rounds to exactly ``2*pi``: ``True`` (the
        default, as :func:`compound` and :func:`icompound` use it) makes that 0, so the
        range is half-open; ``False`` keeps ``2*pi`` as the original's ``robotdd/predict``
        does (navbook's odometry, to reproduce it bit for bit).

    Returns
    -------
    float or ndarray
        The folded angle(s), same shape as ``theta``.
    """
    if isinstance(theta, float):  # the odometry calls this once per encoder reading
        return _fold_once_scalar(theta, half_open)
    t = real_array(theta, "theta")
    up = t + TWO_PI
    if half_open:
        up = np.where(up >= TWO_PI, 0.0, up)
    out = np.where(t >= TWO_PI, t - TWO_PI, np.where(t < 0.0, up, t))
    return out if out.ndim else float(out)


def compound(xij: ArrayLike, xjk: ArrayLike) -> NDArray[np.float64]:
    """Compound two transforms arranged head to tail: ``x_ik = x_ij ⊕ x_jk``.

    Toolbox name: ``compound``.

    Parameters
    ----------
    xij, xjk : array_like, shape (3,) or (..., 3)
        Poses ``(x, y, theta)`` in [m, m, rad]; stacks broadcast against each other.

    Returns
    -------
    ndarray, shape (3,) or (..., 3)
        ``x_ik``, with the orientation folded once into ``[0, 2*pi)``.

    Examples
    --------
    >>> compound([1.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0]).round(12)
    array([1.        , 1.        , 1.57079633])
    """
    a = _as_poses(xij, "xij")
    b = _as_poses(xjk, "xjk")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = b[..., 0] * c - b[..., 1] * s + a[..., 0]
    y = b[..., 0] * s + b[..., 1] * c + a[..., 1]
    t = fold_once(a[..., 2] + b[..., 2])
    return np.stack(np.broadcast_arrays(x, y, t), axis=-1)


def icompound(xij: ArrayLike) -> NDArray[np.float64]:
    """Inverse transform ``x_ji = ⊖x_ij``.

    Toolbox name: ``icompound``.

    Parameters
    ----------
    xij : array_like, shape (3,) or (..., 3)
        Pose ``(x, y, theta)`` in [m, m, rad].

    Returns
    -------
    ndarray, shape (3,) or (..., 3)
        ``x_ji``, with the orientation folded once into ``[0, 2*pi)``, so that
        ``compound(x, icompound(x))`` is the zero pose (up to the fold of theta).
    """
    a = _as_poses(xij, "xij")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -a[..., 0] * c - a[..., 1] * s
    y = a[..., 0] * s - a[..., 1] * c
    t = fold_once(-a[..., 2])
    return np.stack(np.broadcast_arrays(x, y, t), axis=-1)


def j1comp(xij: ArrayLike, xjk: ArrayLike) -> NDArray[np.float64]:
    """Jacobian of ``xij ⊕ xjk`` with respect to ``xij``.

    Toolbox name: ``j1comp``.

    Parameters
    ----------
    xij, xjk : array_like, shape (3,) or (..., 3)

    Returns
    -------
    ndarray, shape (3, 3) or (..., 3, 3)
    """
    a = _as_poses(xij, "xij")
    b = _as_poses(xjk, "xjk")
    a, b = np.broadcast_arrays(a, b)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    J = np.zeros(a.shape[:-1] + (3, 3))
    J[..., 0, 0] = 1.0
    J[..., 1, 1] = 1.0
    J[..., 2, 2] = 1.0
    J[..., 0, 2] = -b[..., 0] * s - b[..., 1] * c
    J[..., 1, 2] = b[..., 0] * c - b[..., 1] * s
    return J


def j2comp(xij: ArrayLike) -> NDArray[np.float64]:
    """Jacobian of ``xij ⊕ xjk`` with respect to ``xjk``.

    Toolbox name: ``j2comp``. It depends on ``xij`` only: a rotation by
    ``theta_ij`` in the upper-left 2x2 block and 1 at (3, 3).

    Parameters
    ----------
    xij : array_like, shape (3,) or (..., 3)

    Returns
    -------
    ndarray, shape (3, 3) or (..., 3, 3)
    """
    a = _as_poses(xij, "xij")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    J = np.zeros(a.shape[:-1] + (3, 3))
    J[..., 0, 0] = c
    J[..., 0, 1] = -s
    J[..., 1, 0] = s
    J[..., 1, 1] = c
    J[..., 2, 2] = 1.0
    return J


def jinv(xij: ArrayLike) -> NDArray[np.float64]:
    """Jacobian of the inverse transform ``⊖xij`` with respect to ``xij``.

    Toolbox name: ``jinv``.

    Parameters
    ----------
    xij : array_like, shape (3,) or (..., 3)

    Returns
    -------
    ndarray, shape (3, 3) or (..., 3, 3)
    """
    a = _as_poses(xij, "xij")
    x, y = a[..., 0], a[..., 1]
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    J = np.zeros(a.shape[:-1] + (3, 3))
    J[..., 0, 0] = -c
    J[..., 0, 1] = -s
    J[..., 0, 2] = x * s - y * c
    J[..., 1, 0] = s
    J[..., 1, 1] = -c
    J[..., 1, 2] = x * c + y * s
    J[..., 2, 2] = -1.0
    return J


def setangletorange(a: ArrayLike, m: float = 0.0) -> NDArray[np.float64] | float:
    """Put angle(s) into the interval ``[m, m + 2*pi)``.

    Toolbox name: ``setangletorange``. ``inf`` in gives ``inf`` out.

    Parameters
    ----------
    a : float or array_like
        Angle(s) in radians.
    m : float, optional
        Lower bound of the interval in radians (default 0).

    Returns
    -------
    float or ndarray
        Same shape as ``a``.
    """
    if (isinstance(a, float) and isinstance(m, float | int)) or (np.ndim(a) == 0
                                                                  and np.ndim(m) == 0):
        _real_scalar(a, "a")
        _real_scalar(m, "m")
        return _setangletorange_scalar(float(a), float(m))
    arr = _as_angles(a, "a")
    out = np.where(np.isinf(arr), arr, _wrap_array(arr, m))
    return out if out.ndim else float(out)


def wrap_angle(a: ArrayLike) -> NDArray[np.float64] | float:
    """Wrap angle(s) into ``[-pi, pi)``, the usual symmetric range.

    Not in the original toolbox; equivalent to ``setangletorange(a, -pi)``.
    """
    return setangletorange(a, -np.pi)


def diffangleunwrap(a1: ArrayLike, a2: ArrayLike) -> NDArray[np.float64] | float:
    """Smallest signed difference ``a1 - a2`` of two angles, in ``[-pi, pi]``.

    Toolbox name: ``diffangleunwrap``. Both angles are first put into ``[0, 2*pi)``;
    the difference is then unwrapped by one multiple of ``2*pi``. If either angle is
    infinite, ``inf`` is returned.

    Parameters
    ----------
    a1, a2 : float or array_like
        Angles in radians; they broadcast against each other.

    Returns
    -------
    float or ndarray

    Examples
    --------
    The manual's example: 107.5391 deg minus -115.9741 deg is -136.4867 deg.

    >>> round(float(np.degrees(diffangleunwrap(np.radians(107.5391),
    ...                                        np.radians(-115.9741)))), 4)
    -136.4868
    """
    if (isinstance(a1, float) and isinstance(a2, float)) or (np.ndim(a1) == 0
                                                              and np.ndim(a2) == 0):
        _real_scalar(a1, "a1")
        _real_scalar(a2, "a2")
        return _diffangleunwrap_scalar(float(a1), float(a2))
    x1 = _as_angles(a1, "a1")
    x2 = _as_angles(a2, "a2")
    with np.errstate(invalid="ignore"):
        d = np.atleast_1d(np.subtract(_wrap_array(x1, 0.0), _wrap_array(x2, 0.0), dtype=float))
    d[d > np.pi] -= TWO_PI
    d[d < -np.pi] += TWO_PI
    d = d.reshape(np.broadcast_shapes(x1.shape, x2.shape))
    inf = np.isinf(x1) | np.isinf(x2)
    if inf.any():
        d = np.where(inf, np.inf, d)
    return d if d.ndim else float(d)


# The two folding rules, each once for arrays and once for floats: the extraction and the
# SLAM loop call them thousands of times per run with plain floats, where numpy's per-call
# overhead dominates. Python's float % and np.mod round alike (fmod, then + 2*pi for a
# negative remainder), so the two paths give the same numbers (tests/test_geometry.py).
def _wrap_array(arr: NDArray[np.float64], m: float) -> NDArray[np.float64]:
    """``setangletorange`` of finite angles: into ``[m, m + 2*pi)`` (inf gives NaN)."""
    with np.errstate(invalid="ignore"):
        out = np.mod(arr, TWO_PI) if m == 0.0 else m + np.mod(arr - m, TWO_PI)
    # np.mod can round a tiny negative offset up to exactly 2*pi.
    return np.where(out >= m + TWO_PI, out - TWO_PI, out)


def _setangletorange_scalar(a: float, m: float) -> float:
    if math.isnan(a) or math.isnan(m):
        raise ValueError("a contains NaN")
    if math.isinf(a):
        return a
    out = m + (a - m) % TWO_PI
    return out - TWO_PI if out >= m + TWO_PI else out


def _fold_once_scalar(t: float, half_open: bool = True) -> float:
    if t >= TWO_PI:
        return t - TWO_PI
    if t < 0.0:
        up = t + TWO_PI
        return 0.0 if half_open and up >= TWO_PI else up
    return t


def _diffangleunwrap_scalar(a1: float, a2: float) -> float:
    if math.isnan(a1) or math.isnan(a2):
        raise ValueError("a1 or a2 contains NaN")
    if math.isinf(a1) or math.isinf(a2):
        return math.inf
    d = _setangletorange_scalar(a1, 0.0) - _setangletorange_scalar(a2, 0.0)
    if d > math.pi:
        return d - TWO_PI
    if d < -math.pi:
        return d + TWO_PI
    return d



def circular_mean(a: ArrayLike, w: ArrayLike | None = None, *,
                  about: float | None = None) -> float:
    """Weighted mean of angles [rad], immune to the 2π fold.

    Without ``about``: ``atan2(Σ w sin a, Σ w cos a)`` in ``[0, 2π)``, the direction of
    the weighted resultant (the particle filter's heading). With ``about = a_0``:
    ``a_0 + Σ w_i diffangleunwrap(a_i, a_0)`` for weights summing to 1, which equals the
    ordinary weighted mean whenever the angles lie within π of ``a_0``, also with
    negative weights (the unscented transform's).

    Parameters
    ----------
    a : array_like, shape (N,)
        Angles [rad].
    w : array_like, shape (N,), optional
        Weights (default equal); for ``about``, they should sum to 1.
    about : float, optional
        The reference angle (e.g. the central sigma point).

    Returns
    -------
    float
        [rad]; ``[0, 2π)`` without ``about``, unfolded with it.
    """
    av = np.asarray(a, dtype=float).reshape(-1)
    wv = np.full(av.shape, 1.0 / max(av.size, 1)) if w is None else np.asarray(w, float)
    if about is not None:
        d = diffangleunwrap(av, np.full(av.shape, float(about)))
        return float(about) + float(wv @ np.asarray(d, dtype=float))
    m = math.atan2(float(wv @ np.sin(av)), float(wv @ np.cos(av)))
    return float(setangletorange(m))
