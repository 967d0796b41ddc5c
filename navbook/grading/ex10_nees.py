"""Checks of exercise 10: NEES over a run and its χ² bounds (oracle: navbook.consistency)."""

from __future__ import annotations

import numpy as np

from navbook.consistency import chi2_bounds, nees, pose_errors
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    as_float,
    assert_close,
    call,
    fail,
    fmt,
    random_cov,
    value_gate,
)

EXERCISE = Exercise(
    key="ex10_nees",
    title="NEES over a run, and the χ² bounds of one run and of N runs",
    functions=("pose_errors", "nees", "chi2_bounds", "anees_test"),
    forbidden=("navbook.consistency.nees", "navbook.consistency.pose_errors",
               "navbook.consistency.chi2_bounds", "navbook.consistency.check_arrays",
               "navbook.consistency.check", "navbook.consistency.monte_carlo",
               "navbook.consistency.error_bands"),
    allowed_modules=("navbook.geometry",),
)
ex = EXERCISE

TWO_PI = 2 * np.pi

# Hand-built runs (estimated and true poses), run first by every check: zero error,
# heading errors that wrap from both sides (estimate just below π, truth just above −π and
# the reverse), estimate and truth either side of θ = 0 / 2π, angles outside [−π, π), a
# heading error in every quadrant, a single-step run.
EDGE_RUNS = [
    ([[1.0, 2.0, 0.5]], [[1.0, 2.0, 0.5]]),                                  # zero error
    ([[0.0, 0.0, 3.1], [0.0, 0.0, -3.1]], [[0.1, 0.0, -3.1], [0.0, -0.1, 3.1]]),
    ([[0.0, 0.0, 0.02], [0.0, 0.0, 2 * np.pi - 0.02]],
     [[0.0, 0.0, 2 * np.pi - 0.03], [0.0, 0.0, 0.01]]),
    ([[0.1, 0.2, 7.0], [-0.1, 0.0, -5.0]], [[0.0, 0.0, 0.75], [0.0, 0.1, 1.3]]),
    ([[0.0, 0.0, 0.3], [0.0, 0.0, 2.0], [0.0, 0.0, -2.5], [0.0, 0.0, -0.4]],
     [[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.0], [-0.05, 0.0, 0.0]]),
]
NE = len(EDGE_RUNS)


def _run(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run ``k``: estimated poses, covariances, true poses. Hand-built runs for ``k < NE``
    (their covariances from a fixed seed, correlated), else random ones whose errors are
    drawn from the covariances, with headings anywhere in [−2π, 4π)."""
    g = np.random.default_rng(300 + k) if k < NE else rng
    if k < NE:
        est, true = (np.array(v, dtype=float) for v in EDGE_RUNS[k])
        C = np.array([random_cov(g, 3, 0.1) for _ in est])
        return est, C, true
    n = int(rng.integers(1, 40))
    true = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    C = np.array([random_cov(rng, 3, float(rng.uniform(0.02, 0.3))) for _ in range(n)])
    e = np.array([rng.multivariate_normal(np.zeros(3), c) for c in C])
    e[:, 2] += rng.choice([0.0, 1.0], n) * rng.uniform(2.0, 3.0, n) * rng.choice([-1, 1], n)
    est = true + e
    est[:, 2] += TWO_PI * rng.integers(-1, 2, n)
    return est, C, true


def _ctx(k: int, est, true) -> str:
    kind = "hand-built" if k < NE else "random"
    return (f"\n  (run {k}, {kind}, {len(est)} steps;\n   x_est[:3] = {fmt(est[:3])},"
            f"\n   x_true[:3] = {fmt(true[:3])})")


# ---------------------------------------------------------------- pose_errors
@ex.check("pose_errors", "x_est − x_true per step, θ wrapped into [−π, π), shape (n, 3), "
          "5 hand-built + 30 random runs", 2)
def _errors(fn, rng):
    for k in range(NE + 30):
        est, _, true = _run(rng, k)
        n = len(est)
        e = as_array(call(fn, est, true), (n, 3), "pose_errors(x_est, x_true)")
        want = pose_errors(est, true)
        ctx = _ctx(k, est, true)
        raw = est - true
        wrap0 = raw.copy()
        wrap0[:, 2] = np.mod(raw[:, 2], TWO_PI)
        assert_close(e, want, "pose_errors", atol=1e-12, labels=["x", "y", "θ"], context=ctx,
                     hints=[
            ("missing angle wrap: the heading error must be wrapped into [−π, π) (a "
             "heading of 3.1 rad and one of −3.1 rad are 0.08 rad apart, not 6.2).", raw),
            ("wrap the heading error into [−π, π), e.g. (d + π) % (2π) − π, not into "
             "[0, 2π): an error of −0.05 rad is not 6.23 rad.", wrap0),
            ("sign: the error is estimated − true, x_est − x_true.", -want),
        ])


# ---------------------------------------------------------------- nees
@ex.check("nees", "eᵀ C⁻¹ e per step with the wrapped error, shape (n,), 5 hand-built + "
          "30 random runs", 3)
def _nees(fn, rng):
    for k in range(NE + 30):
        est, C, true = _run(rng, k)
        n = len(est)
        v = as_array(call(fn, est, C, true), (n,), "nees(x_est, C_est, x_true)")
        want = nees(est, C, true)
        e = pose_errors(est, true)
        raw = est - true
        ctx = _ctx(k, est, true) + f"\n   C_est[0] = {fmt(C[0])}"
        assert_close(v, want, "nees", atol=1e-9, rtol=1e-7, context=ctx, hints=[
            ("the heading error is not wrapped into [−π, π) before the quadratic form.",
             np.einsum("ki,kij,kj->k", raw, np.linalg.inv(C), raw)),
            ("use the inverse of the covariance: ε = eᵀ C⁻¹ e, not eᵀ C e.",
             np.einsum("ki,kij,kj->k", e, C, e)),
            ("the covariance's off-diagonal entries (the correlations) matter: ε = eᵀ C⁻¹ e "
             "with the full C⁻¹, not Σ e_i² / C_ii.",
             np.sum(e**2 / np.diagonal(C, axis1=1, axis2=2), axis=1)),
            ("NEES is the squared Mahalanobis distance: do not take the square root.",
             np.sqrt(want)),
        ])


# ---------------------------------------------------------------- chi2_bounds
BOUND_CASES = [(3, 1, 0.95), (3, 20, 0.95), (3, 50, 0.95), (1, 1, 0.95), (2, 5, 0.99),
               (3, 10, 0.5), (6, 3, 0.9)]


def _bounds(fn, dof, runs, p):
    out = call(fn, dof, runs, p)
    if not isinstance(out, tuple) or len(out) != 2:
        fail(f"chi2_bounds({dof}, {runs}, {p}) must return a tuple (lo, hi) of two floats, "
             f"got {type(out).__name__}")
    return (as_float(out[0], f"lo of chi2_bounds({dof}, {runs}, {p})"),
            as_float(out[1], f"hi of chi2_bounds({dof}, {runs}, {p})"))


def _bound_hints(dof, runs, p):
    from scipy.stats import chi2

    q = ((1 - p) / 2, (1 + p) / 2)
    return [
        ("two-sided bounds: the quantiles (1 − p)/2 and (1 + p)/2, not 1 − p and p.",
         np.array([chi2.ppf(1 - p, dof * runs), chi2.ppf(p, dof * runs)]) / runs),
        ("the average of N runs: χ²(dof·N) divided by N; you did not divide by N.",
         np.array([chi2.ppf(q[0], dof * runs), chi2.ppf(q[1], dof * runs)])),
        ("the sum of N runs has dof·N degrees of freedom: chi2inv(q, dof·N)/N, "
         "not chi2inv(q, dof)/N.",
         np.array([chi2.ppf(q[0], dof), chi2.ppf(q[1], dof)]) / runs),
        ("these are the bounds of one run: the average of N runs has the narrower "
         "chi2inv(q, dof·N)/N.", np.array([chi2.ppf(q[0], dof), chi2.ppf(q[1], dof)])),
    ]


@ex.check("chi2_bounds", "two-sided bounds of the average of N χ²(dof): hand-built "
          "(dof, N, p) and 20 random", 3)
def _chi2(fn, rng):
    cases = list(BOUND_CASES)
    for _ in range(20):
        cases.append((int(rng.integers(1, 7)), int(rng.integers(1, 60)),
                      float(rng.choice([0.9, 0.95, 0.99]))))
    for dof, runs, p in cases:
        lo, hi = _bounds(fn, dof, runs, p)
        want = np.array(chi2_bounds(dof, runs=runs, p=p))
        assert_close(np.array([lo, hi]), want, f"chi2_bounds(dof={dof}, runs={runs}, p={p})",
                     atol=1e-9, rtol=1e-7, labels=["lo", "hi"],
                     hints=_bound_hints(dof, runs, p))


# ---------------------------------------------------------------- anees_test
def _anees_out(fn, E, p, n):
    out = call(fn, E, p)
    if not isinstance(out, tuple) or len(out) != 3:
        fail("anees_test must return a tuple (anees (n,), (lo, hi), fraction)")
    a, b, f = out
    N = E.shape[0]
    if isinstance(a, np.ndarray) and a.shape == (N,) and N != n:
        fail(f"anees has shape {a.shape}, expected ({n},): average over the runs "
             f"(axis 0 of E, shape (N, n) = {E.shape}), one value per step.")
    a = as_array(a, (n,), "anees")
    if not isinstance(b, tuple) or len(b) != 2:
        fail(f"the second output of anees_test must be the bounds, a tuple (lo, hi) of two "
             f"floats, got {type(b).__name__}")
    lo, hi = as_float(b[0], "lo"), as_float(b[1], "hi")
    return a, lo, hi, as_float(f, "fraction")


def _edge_E():
    """N = 4 identical runs (their mean is exact) whose values sit exactly at the 95 %
    bounds of 4 runs, just either side of them, and well inside; then a run of mixed
    values."""
    lo, hi = chi2_bounds(3, runs=4, p=0.95)
    row = np.array([lo, hi, np.nextafter(lo, 0), np.nextafter(hi, np.inf), 3.0,
                    lo * (1 + 1e-7), hi * (1 - 1e-7), 0.0, 40.0])
    E1 = np.tile(row, (4, 1))
    E2 = np.random.default_rng(77).chisquare(3, (4, 11))
    return [E1, E2]


def _anees_cases(rng):
    cases = [(E, 0.95) for E in _edge_E()]
    for _ in range(20):
        N, n = int(rng.integers(1, 30)), int(rng.integers(1, 50))
        if N == n:
            n += 1
        scale = float(rng.choice([0.5, 1.0, 1.0, 2.0]))
        cases.append((scale * rng.chisquare(3, (N, n)), float(rng.choice([0.95, 0.99]))))
    return cases


def _anees_want(E, p):
    a = E.mean(axis=0)
    lo, hi = chi2_bounds(3, runs=E.shape[0], p=p)
    return a, lo, hi, float(np.mean((a >= lo) & (a <= hi)))


@ex.check("anees_test", "ANEES per step = mean over the N runs, and the bounds of N runs",
          2)
def _anees(fn, rng):
    for c, (E, p) in enumerate(_anees_cases(rng)):
        a, lo, hi, _ = _anees_out(fn, E, p, E.shape[1])
        wa, wlo, whi, _ = _anees_want(E, p)
        ctx = f"\n  (case {c}: E of shape (N, n) = {E.shape}, p = {p})"
        assert_close(a, wa, "anees", atol=1e-12, rtol=1e-10, context=ctx, hints=[
            ("average over the runs: ANEES is the mean, not the sum, of the N values.",
             E.sum(axis=0)),
        ])
        N = E.shape[0]
        assert_close(np.array([lo, hi]), np.array([wlo, whi]), "the bounds (lo, hi)",
                     atol=1e-9, rtol=1e-7, labels=["lo", "hi"], context=ctx,
                     hints=_bound_hints(3, N, p))


@ex.check("anees_test", "fraction of steps whose ANEES lies in [lo, hi] (bounds "
          "included), values exactly at and either side of the bounds", 2)
def _fraction(fn, rng):
    for c, (E, p) in enumerate(_anees_cases(rng)):
        a, lo, hi, f = _anees_out(fn, E, p, E.shape[1])
        wa, wlo, whi, wf = _anees_want(E, p)
        ctx = f"\n  (case {c}: E of shape (N, n) = {E.shape}, p = {p}, ANEES = {fmt(wa)})"
        value_gate(a, wa, "anees", context=ctx)
        value_gate(np.array([lo, hi]), np.array([wlo, whi]), "the bounds (lo, hi)", context=ctx)
        if not (np.array_equal(a, wa) and lo == wlo and hi == whi):
            # the student's ANEES or bounds differ in the last digits: grade the fraction
            # with their own values, so that a value at a bound is judged by their bound
            wf = float(np.mean((a >= lo) & (a <= hi)))
        lo1, hi1 = chi2_bounds(3, runs=1, p=p)
        assert_close(f, wf, "fraction", atol=1e-12, context=ctx, hints=[
            ("a value exactly at a bound is inside: lo ≤ ANEES ≤ hi (bounds included).",
             float(np.mean((a > lo) & (a < hi)))),
            ("test the ANEES against the bounds of N runs, not of one run.",
             float(np.mean((a >= lo1) & (a <= hi1)))),
            ("the fraction of steps *inside* the bounds, not outside.", 1.0 - wf),
        ])
