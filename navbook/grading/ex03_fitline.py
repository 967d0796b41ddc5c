"""Checks of exercise 3: fit_line_polar and its covariance (oracle: navbook.extraction)."""

from __future__ import annotations

import numpy as np

from navbook.extraction import fit_line_polar
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    angle_diff,
    as_array,
    as_tuple,
    assert_close,
    assert_covariance,
    call,
    fail,
    fmt,
    num_jacobian,
    value_gate,
)

EXERCISE = Exercise(
    key="ex03_fitline",
    title="Weighted line fit in polar coordinates, with its covariance",
    functions=("fit_line_polar",),
    forbidden=("navbook.extraction.fit_line_polar",),
)
ex = EXERCISE
AR = ["α", "r"]


# Hand-built lines every check fits before its random ones: α₀ in each quadrant, on the
# axes, next to the ends of (−π/2, 3π/2] (so that the r < 0 flip matters), outside the
# principal range, and bearings that cross ±π; noise-free but with unequal σ.
EDGE_LINES = [(0.0, 2.0), (np.pi / 2, 1.0), (np.pi, 3.0), (-np.pi / 2 + 0.05, 1.5),
              (3 * np.pi / 2 - 0.05, 2.5), (0.4, 4.0), (2.1, 0.8), (3.6, 1.2), (5.3, 2.2),
              (-3.0, 1.7), (7.0, 0.6)]
NE = len(EDGE_LINES)


def _edge_points(k: int):
    a0, r0 = EDGE_LINES[k]
    n = 5 + k % 4
    phi = a0 + np.linspace(-0.6, 0.6, n)
    sigma = 0.01 + 0.01 * (np.arange(n) % 3)
    rho = r0 / np.cos(phi - a0) + 0.3 * sigma * np.where(np.arange(n) % 2, 1.0, -1.0)
    return phi, rho, sigma


def _points(rng: np.random.Generator, n: int | None = None, k: int | None = None):
    """Noisy points of a random line, seen from the origin, with unequal σ; case ``k`` <
    ``NE`` is the hand-built ``EDGE_LINES[k]``."""
    if k is not None and k < NE and n is None:
        return _edge_points(k)
    n = int(rng.integers(4, 25)) if n is None else n
    a0 = rng.uniform(-np.pi, np.pi)
    r0 = rng.uniform(0.5, 5.0)
    half = rng.uniform(0.2, 1.0)
    phi = np.sort(a0 + rng.uniform(-half, half, n))
    sigma = rng.uniform(0.005, 0.05, n)
    rho = r0 / np.cos(phi - a0) + rng.normal(0.0, 1.0, n) * sigma
    return phi, rho, sigma


def _ctx(k, phi, rho, sigma):
    return (f"\n  (case {k}: {phi.size} points, phi = {fmt(phi[:5])}..., rho = {fmt(rho[:5])}..., "
            f"sigma = {fmt(sigma[:5])}...)")


def _variant(phi, rho, sigma, half=True, weighted=True, flip=True):
    w = 1 / sigma**2 if weighted else np.ones_like(sigma)
    x, y = rho * np.cos(phi), rho * np.sin(phi)
    xm, ym = np.sum(w * x) / w.sum(), np.sum(w * y) / w.sum()
    N = -2 * np.sum(w * (x - xm) * (y - ym))
    D = np.sum(w * ((y - ym) ** 2 - (x - xm) ** 2))
    a = np.arctan2(N, D) * (0.5 if half else 1.0)
    r = xm * np.cos(a) + ym * np.sin(a)
    if flip and r < 0:
        a, r = a + np.pi, -r
    return np.array([a, r])


def _unpack(out):
    out = as_tuple(out, 2, "fit_line_polar must return a pair (x, C) with x = (α, r) and C "
                   "its 2×2 covariance")
    return (as_array(out[0], (2,), "x = (α, r)"), as_array(out[1], (2, 2), "C"))


def _same_line(got, want):
    """(α, r) and (α + π, −r) are the same line; compare in the r ≥ 0 form."""
    a, r = got
    if r < 0:
        a, r = a + np.pi, -r
    return np.array([a, r])


@ex.check("fit_line_polar", "(α, r) of 30 noisy point sets with unequal σ (α modulo 2π)", 3)
def _values(fn, rng):
    for k in range(NE + 30):
        phi, rho, sigma = _points(rng, k=k)
        got, _ = _unpack(call(fn, phi, rho, sigma))
        want, _ = fit_line_polar(phi, rho, sigma)
        assert_close(_same_line(got, want), want, "x = (α, r)", angular=[0], labels=AR,
                     atol=1e-8, rtol=1e-7, context=_ctx(k, phi, rho, sigma), hints=[
                         ("α = ½ atan2(N, D): the factor ½ is missing.",
                          _variant(phi, rho, sigma, half=False)),
                         ("the points must be weighted by 1/σ_i² (means and sums).",
                          _variant(phi, rho, sigma, weighted=False)),
                     ])


@ex.check("fit_line_polar", "r ≥ 0 and α in (−π/2, 3π/2]", 1)
def _range(fn, rng):
    for k in range(NE + 30):
        phi, rho, sigma = _points(rng, k=k)
        got, _ = _unpack(call(fn, phi, rho, sigma))
        want = fit_line_polar(phi, rho, sigma)[0]
        value_gate(_same_line(got, want), want, "x = (α, r)", angular=[0],
                   context=_ctx(k, phi, rho, sigma))
        a, r = got
        if r < 0:
            fail(f"r = {r:.6g} is negative{_ctx(k, phi, rho, sigma)}\n  Hint: if r < 0, "
                 "use the same line as (α + π, −r): α += π, r = −r.")
        if not (-np.pi / 2 - 1e-12 < a <= 3 * np.pi / 2 + 1e-12):
            fail(f"α = {a:.6f} is outside (−π/2, 3π/2]{_ctx(k, phi, rho, sigma)}\n  Hint: "
                 "½ atan2(N, D) is in (−π/2, π/2]; the flip for r < 0 adds π once.")


@ex.check("fit_line_polar", "invariance: rotating and reordering the points", 1)
def _invariance(fn, rng):
    for k in range(NE + 15):
        phi, rho, sigma = _points(rng, k=k)
        x0, C0 = _unpack(call(fn, phi, rho, sigma))
        d = rng.uniform(-np.pi, np.pi)
        x1, C1 = _unpack(call(fn, phi + d, rho, sigma))
        if abs(angle_diff(x1[0], x0[0] + d)) > 1e-7 or abs(x1[1] - x0[1]) > 1e-8:
            fail(f"rotating all points by δ = {d:.4f} rad should turn α by δ and keep r: "
                 f"got (α, r) = {fmt(x0)} before and {fmt(x1)} after{_ctx(k, phi, rho, sigma)}")
        assert_close(C1, C0, "C of the rotated points (should not change)", atol=1e-12,
                     rtol=1e-6, context=_ctx(k, phi, rho, sigma))
        p = rng.permutation(phi.size)
        x2, C2 = _unpack(call(fn, phi[p], rho[p], sigma[p]))
        assert_close(x2, x0, "x of the reordered points (the order must not matter)",
                     angular=[0], atol=1e-9, context=_ctx(k, phi, rho, sigma))
        assert_close(C2, C0, "C of the reordered points (the order must not matter)",
                     atol=1e-12, rtol=1e-6, context=_ctx(k, phi, rho, sigma))


@ex.check("fit_line_polar", "C = J diag(σ²) Jᵀ with J = ∂(α, r)/∂ρ by finite differences", 3)
def _cov(fn, rng):
    for k in range(NE + 20):
        phi, rho, sigma = _points(rng, k=k)
        _, C = _unpack(call(fn, phi, rho, sigma))
        J = num_jacobian(lambda rr, phi=phi, sigma=sigma: fit_line_polar(phi, rr, sigma)[0],
                         rho, eps=1e-7, angular_out=[0])
        want = J @ np.diag(sigma**2) @ J.T
        Jn = J.copy()
        # ∂r/∂ρ without the direct term w_i cos(φ_i − α)/Σw
        a = fit_line_polar(phi, rho, sigma)[0][0]
        w = sigma**-2
        Jn[1] -= w * np.cos(phi - a) / w.sum()
        assert_close(C, want, "C", atol=1e-12, rtol=1e-4, context=_ctx(k, phi, rho, sigma),
                     hints=[
                         ("the covariance is Σ_i (∂/∂ρ_i)(∂/∂ρ_i)ᵀ σ_i²: use the variances "
                          "σ_i², not σ_i.", J @ np.diag(sigma) @ J.T),
                         ("∂r/∂ρ_i misses its direct term w_i cos(φ_i − α)/Σw.",
                          Jn @ np.diag(sigma**2) @ Jn.T),
                         ("σ_αr has the wrong sign.", want * np.array([[1, -1], [-1, 1]])),
                     ])


@ex.check("fit_line_polar", "C is symmetric positive semi-definite", 1)
def _psd(fn, rng):
    for k in range(NE + 20):
        phi, rho, sigma = _points(rng, k=k)
        _, C = _unpack(call(fn, phi, rho, sigma))
        value_gate(C, fit_line_polar(phi, rho, sigma)[1], "C", atol=1e-12, rtol=1e-3,
                   context=_ctx(k, phi, rho, sigma))
        assert_covariance(C, "C", _ctx(k, phi, rho, sigma))
