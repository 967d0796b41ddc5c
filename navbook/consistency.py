"""Filter consistency against ground truth: NEES, NIS and their χ² bounds.

A filter is *consistent* when its errors are as large as its covariance says (Bar-Shalom,
Li & Kirubarajan 2001, ch. 5.4). With the pose error ``e_k = x̂_k − x_k`` (angle wrapped
into ``[−π, π)``) and covariance ``P_k``:

- **NEES** ``ε_k = e_kᵀ P_k⁻¹ e_k`` is χ² with 3 degrees of freedom. For one run, a step
  is inside the two-sided 95 % bounds when ``chi2inv(0.025, 3) ≤ ε_k ≤ chi2inv(0.975, 3)``.
  Over ``N`` Monte-Carlo runs the average ``ε̄_k`` is χ²(3N)/N: bounds
  ``chi2inv(0.025, 3N)/N … chi2inv(0.975, 3N)/N`` (:func:`chi2_bounds`).
- **NIS** ``ν_kᵀ S_k⁻¹ ν_k`` of the stacked innovation (``p_k`` rows) is χ²(p_k); no
  truth is needed (:func:`nis`, from :attr:`navbook.slam.StepResult.innovation`).

Verdicts. The errors of one run are correlated from step to step, so the time average of
one run's NEES has no χ² distribution and no bounds: a verdict on NEES uses the
**95 %-of-steps rule** (:func:`steps_verdict`): the number of steps outside their
per-step 95 % bounds may not exceed what a consistent filter produces (a binomial
quantile). Over ``N`` independent runs the same rule is applied to the per-step average
``ε̄_k`` with its ``N``-run bounds, and each run is also tested on its own. The
innovations of a consistent filter are *white* (uncorrelated in time), so the **time
average of one run's NIS** is valid: the sum of all NIS is χ²(Σ p_k)
(:func:`nis_test`), and :func:`whiteness` tests that assumption on the innovations.

:func:`check` compares a history CSV (``navbook slam --history``) with ``truth.csv``
(:mod:`navbook.sim`); :func:`monte_carlo` runs a simulated world for many seeds;
:func:`mode_table` does that in default and in compatibility mode (the book's table);
:func:`error_bands` gives the data of an error-with-±3σ plot
(:func:`navbook.plotting.draw_error_bands` draws it).
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.stats
from numpy.typing import ArrayLike, NDArray

from navbook.io.errors import NavbookInputError
from navbook.io.files import read_numeric_csv

__all__ = [
    "HistoryFileError",
    "nees",
    "nis",
    "pose_errors",
    "chi2_bounds",
    "allowed_outside",
    "steps_verdict",
    "NisReport",
    "nis_test",
    "Whiteness",
    "whiteness",
    "read_history",
    "History",
    "ConsistencyReport",
    "check",
    "check_arrays",
    "ErrorBands",
    "error_bands",
    "MonteCarloResult",
    "monte_carlo",
    "mode_table",
    "format_table",
    "heading_monte_carlo",
    "HeadingMonteCarlo",
    "INCONSISTENCY_CONFIG",
]


class HistoryFileError(NavbookInputError):
    """A history CSV (``navbook slam --history``) that cannot be used."""

    kind = "history file"


# ---------------------------------------------------------------------------- maths
def pose_errors(x_est: ArrayLike, x_true: ArrayLike) -> NDArray[np.float64]:
    """``x̂ − x`` per row, the angle wrapped into ``[−π, π)``; ``(n, 3)``."""
    a = np.asarray(x_est, dtype=float).reshape(-1, 3)
    b = np.asarray(x_true, dtype=float).reshape(-1, 3)
    if a.shape != b.shape:
        raise ValueError(f"x_est and x_true must have the same number of poses, got "
                         f"{len(a)} and {len(b)}")
    e = a - b
    e[:, 2] = np.mod(e[:, 2] + math.pi, 2 * math.pi) - math.pi
    return e


def nees(x_est: ArrayLike, C_est: ArrayLike, x_true: ArrayLike) -> NDArray[np.float64]:
    """Normalised estimation error squared per step.

    Parameters
    ----------
    x_est : array_like, shape (n, 3)
        Estimated poses.
    C_est : array_like, shape (n, 3, 3)
        Their covariances.
    x_true : array_like, shape (n, 3)
        True poses.

    Returns
    -------
    ndarray, shape (n,)
        ``eᵀ C⁻¹ e`` (``inf`` where ``C`` is singular).
    """
    e = pose_errors(x_est, x_true)
    C = np.asarray(C_est, dtype=float).reshape(-1, 3, 3)
    if len(C) != len(e):
        raise ValueError(f"C_est must hold one (3, 3) covariance per pose: {len(e)} poses, "
                         f"{len(C)} covariances")
    out = np.full(len(e), np.inf)
    for k in range(len(e)):
        try:
            out[k] = float(e[k] @ np.linalg.solve(C[k], e[k]))
        except np.linalg.LinAlgError:
            pass
    return out


def nis(history: Iterable[Any]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """NIS and its degrees of freedom per step with at least one pairing.

    Parameters
    ----------
    history : iterable of StepResult or LocalizationStep
        Steps with an ``innovation`` (:class:`navbook.slam.Innovation`).

    Returns
    -------
    values : ndarray, shape (m,)
    dof : ndarray of int, shape (m,)
    """
    vals, dofs = [], []
    for s in history:
        inn = getattr(s, "innovation", None)
        if inn is None or inn.dof == 0:
            continue
        vals.append(inn.nis())
        dofs.append(inn.dof)
    return np.array(vals, dtype=float), np.array(dofs, dtype=np.int64)


def chi2_bounds(dof: int | ArrayLike, runs: int = 1, p: float = 0.95
                ) -> tuple[Any, Any]:
    """Two-sided ``p`` acceptance bounds of the average of ``runs`` χ²(dof) variables.

    ``(chi2inv((1 − p)/2, dof·N)/N, chi2inv((1 + p)/2, dof·N)/N)``; ``dof`` may be an
    array (one bound pair per entry).
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    d = np.asarray(dof, dtype=float) * runs
    lo = scipy.stats.chi2.ppf((1 - p) / 2, d) / runs
    hi = scipy.stats.chi2.ppf((1 + p) / 2, d) / runs
    if np.ndim(lo) == 0:
        return float(lo), float(hi)
    return lo, hi


def allowed_outside(n: int, p: float = 0.95, level: float = 0.05) -> int:
    """Most of ``n`` steps a consistent filter leaves outside its two-sided ``p`` bounds.

    The ``1 − level`` quantile of Binomial(``n``, ``1 − p``): with ``n = 200`` steps
    and 95 % bounds, 15 steps outside (7.5 %) is still consistent, 16 is not.
    """
    if n <= 0:
        return 0
    return int(scipy.stats.binom.ppf(1 - level, n, 1 - p))


def steps_verdict(values: ArrayLike, lo: float | ArrayLike, hi: float | ArrayLike, *,
                  p: float = 0.95, level: float = 0.05) -> str:
    """The 95 %-of-steps rule: ``"consistent"``, ``"optimistic"`` or ``"pessimistic"``.

    Parameters
    ----------
    values : array_like, shape (n,)
        A NEES or NIS (or their average over runs) per step.
    lo, hi : float or array_like of shape (n,)
        Each step's two-sided ``p`` bounds (:func:`chi2_bounds`).
    p : float
        Coverage of the bounds.
    level : float
        The test's false-alarm probability for independent steps.

    Returns
    -------
    str
        ``"consistent"`` when at most :func:`allowed_outside` steps lie outside; else
        ``"optimistic"`` when more steps lie above ``hi`` than below ``lo`` (errors
        larger than the covariance says), ``"pessimistic"`` otherwise. A non-finite
        value counts as above.

    Notes
    -----
    Unlike the mean of one run's NEES, this rule needs no independence between steps to
    be meaningful; with correlated steps the count outside spreads more than the
    binomial says, so read a borderline verdict with care.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    above = int(np.sum(~(v <= hi)))
    below = int(np.sum(v < lo))
    if above + below <= allowed_outside(v.size, p, level):
        return "consistent"
    return "optimistic" if above >= below else "pessimistic"


def _verdict(value: float, lo: float, hi: float) -> str:
    if not math.isfinite(value) or value > hi:
        return "optimistic"
    if value < lo:
        return "pessimistic"
    return "consistent"


# ---------------------------------------------------------------------------- NIS, whiteness
def _innovation_steps(history: Iterable[Any]) -> list[tuple[int, Any]]:
    out = []
    for i, s in enumerate(history):
        inn = getattr(s, "innovation", None)
        if inn is not None and inn.dof > 0:
            out.append((int(getattr(s, "k", i + 1)), inn))
    return out


@dataclass(frozen=True)
class Whiteness:
    """Normalised autocorrelation of the whitened innovations at one lag.

    Attributes
    ----------
    lag : int
        Steps between the two innovations compared.
    rho : float
        ``Σ w_kᵀ w_{k+lag} / sqrt(Σ |w_k|² Σ |w_{k+lag}|²)`` over every map feature paired
        at both steps, ``w = L⁻¹ ν`` with ``L Lᵀ`` the feature's block of ``S``.
    pairs : int
        Scalar products in the sum (components × feature pairs).
    bound : float
        ``z_{(1+p)/2} / sqrt(pairs)``: white innovations give ``|rho| ≤ bound`` with
        probability ``p`` (``rho`` is about N(0, 1/pairs)).
    white : bool
        ``|rho| <= bound`` (``True`` when no pair exists: nothing to test).
    """

    lag: int
    rho: float
    pairs: int
    bound: float
    white: bool


def whiteness(history: Iterable[Any], lags: Sequence[int] = (1,), p: float = 0.95
              ) -> list[Whiteness]:
    """Test that the innovations of a run are white (Bar-Shalom et al. 2001, 5.4.2).

    A consistent filter's innovations are uncorrelated in time. Each pairing's
    innovation is whitened by the Cholesky factor of its own block of ``S``, and the
    whitened innovations of the same map feature ``lag`` steps apart are correlated
    (the map feature's id identifies the measurement channel).

    Parameters
    ----------
    history : iterable of StepResult or LocalizationStep
        Steps with an ``innovation`` (``keep="summary"`` keeps it).
    lags : sequence of int
        Lags to test (``>= 1``).
    p : float
        Coverage of the acceptance bound.

    Returns
    -------
    list of Whiteness
        One per lag.
    """
    import scipy.linalg

    channels: dict[int, dict[int, NDArray[np.float64]]] = {}
    for k, inn in _innovation_steps(history):
        out: dict[int, NDArray[np.float64]] = {}
        start = 0
        for pr, d in zip(inn.pairings, inn.dims, strict=True):
            sl = slice(start, start + d)
            start += d
            L = scipy.linalg.cholesky(inn.S[sl, sl], lower=True)
            out[int(pr.feature_id)] = scipy.linalg.solve_triangular(L, inn.nu[sl], lower=True)
        channels[k] = out
    z = float(scipy.stats.norm.ppf((1 + p) / 2))
    result = []
    for lag in lags:
        if int(lag) < 1:
            raise ValueError(f"lags must be >= 1, got {lag}")
        num = a2 = b2 = 0.0
        n = 0
        for k, now in channels.items():
            later = channels.get(k + int(lag))
            if not later:
                continue
            for fid, w in now.items():
                v = later.get(fid)
                if v is None or v.shape != w.shape:
                    continue
                num += float(w @ v)
                a2 += float(w @ w)
                b2 += float(v @ v)
                n += w.size
        rho = num / math.sqrt(a2 * b2) if n and a2 > 0 and b2 > 0 else 0.0
        bound = z / math.sqrt(n) if n else math.inf
        result.append(Whiteness(int(lag), rho, n, bound, bool(abs(rho) <= bound)))
    return result


@dataclass(frozen=True)
class NisReport:
    """NIS of one run (no truth needed).

    Attributes
    ----------
    steps : ndarray of int, shape (m,)
        Steps with at least one pairing.
    nis : ndarray, shape (m,)
    dof : ndarray of int, shape (m,)
    nis_per_dof : float
        ``Σ NIS / Σ p_k`` (1 expected).
    bounds : tuple of float
        Two-sided 95 % bounds of ``nis_per_dof``: the sum of white innovations' NIS is
        χ²(Σ p_k), so this time average of one run is valid (unlike the NEES's).
    verdict : str
        ``nis_per_dof`` against ``bounds``.
    fraction_inside : float
        Fraction of steps with NIS inside their own χ²(p_k) 95 % bounds.
    whiteness : list of Whiteness
        The test of the assumption that makes ``bounds`` valid.
    """

    steps: NDArray[np.int64]
    nis: NDArray[np.float64]
    dof: NDArray[np.int64]
    nis_per_dof: float
    bounds: tuple[float, float]
    verdict: str
    fraction_inside: float
    whiteness: list[Whiteness]

    @property
    def white(self) -> bool:
        return all(w.white for w in self.whiteness)

    def summary(self) -> str:
        lo, hi = self.bounds
        wt = "; ".join(f"lag {w.lag}: rho {w.rho:+.3f} (|rho| <= {w.bound:.3f} if white)"
                       for w in self.whiteness)
        return (f"{len(self.steps)} updates, {int(self.dof.sum())} dof: NIS per dof "
                f"{self.nis_per_dof:.3f} (95 % bounds {lo:.3f}..{hi:.3f}): {self.verdict}; "
                f"{100 * self.fraction_inside:.1f} % of the updates inside their own 95 % "
                f"bounds; whiteness {wt}: {'white' if self.white else 'NOT white'}")


def nis_test(history: Iterable[Any], p: float = 0.95, lags: Sequence[int] = (1,)
             ) -> NisReport:
    """The single-run NIS test: the time-average NIS against its χ² bounds, the steps
    inside their own bounds, and the whiteness of the innovations (:func:`whiteness`).

    Raises
    ------
    NavbookInputError
        No step of the history has a pairing.
    """
    hist = list(history)
    items = _innovation_steps(hist)
    if not items:
        raise NavbookInputError("no step with a pairing: no NIS to test")
    steps = np.array([k for k, _ in items], dtype=np.int64)
    vals = np.array([inn.nis() for _, inn in items])
    dof = np.array([inn.dof for _, inn in items], dtype=np.int64)
    total = int(dof.sum())
    per = float(vals.sum() / total)
    b = chi2_bounds(1, runs=total, p=p)
    lo, hi = chi2_bounds(dof, p=p)
    inside = float(np.mean((vals >= lo) & (vals <= hi)))
    return NisReport(steps, vals, dof, per, b, _verdict(per, *b), inside,
                     whiteness(hist, lags, p))


# ---------------------------------------------------------------------------- files
@dataclass
class History:
    """A history CSV's steps, poses ``(n, 3)`` and covariances ``(n, 3, 3)``."""

    steps: NDArray[np.int64]
    x: NDArray[np.float64]
    C: NDArray[np.float64]


def read_history(path: str | os.PathLike[str]) -> History:
    """Read a history CSV of ``navbook slam --history`` / ``navbook localize --history``.

    Raises
    ------
    HistoryFileError
        Wrong header, malformed rows, non-increasing steps.
    """
    from navbook.slam import HISTORY_HEADER

    a = read_numeric_csv(path, HISTORY_HEADER, HistoryFileError)
    C = a[:, [7, 8, 9, 8, 10, 11, 9, 11, 12]].reshape(-1, 3, 3)
    name = os.fspath(path)
    bad = _bad_poses(a[:, 4:7])
    if bad is not None:
        raise HistoryFileError(f"the pose must be finite, at most {MAX_POSE:g} m (rad) "
                               "from the origin", file=name, line=bad + 2, field="x, y, theta")
    bad, why = _bad_covariances(C)
    if bad is not None:
        raise HistoryFileError(f"the covariance {why}", file=name, line=bad + 2,
                               field="Cxx..Cthetatheta")
    return History(a[:, 0].astype(np.int64), a[:, 4:7].copy(), C)


#: Largest |x|, |y|, |θ| of a history or truth pose (m, rad): the setups' bound on
#: ``robot.x``; beyond it the NEES overflows.
MAX_POSE = 1e6
#: Largest variance of a history's covariance (m², rad²).
MAX_POSE_VARIANCE = 1e12


def _bad_poses(x: NDArray[np.float64]) -> int | None:
    """The first row of ``x (n, 3)`` not finite or beyond :data:`MAX_POSE`, or None."""
    bad = np.flatnonzero(~(np.isfinite(x) & (np.abs(x) <= MAX_POSE)).all(axis=1))
    return int(bad[0]) if bad.size else None


def _bad_covariances(C: NDArray[np.float64], tol: float = 1e-9
                     ) -> tuple[int | None, str]:
    """The first of the covariances ``C (n, 3, 3)`` that is not finite, not symmetric,
    larger than :data:`MAX_POSE_VARIANCE` or not positive semi-definite (relative
    tolerance ``tol``), and why; ``(None, "")`` when all are fine."""
    if not C.size:
        return None, ""
    fin = np.isfinite(C).all(axis=(1, 2))
    if not fin.all():
        return int(np.flatnonzero(~fin)[0]), "holds NaN or inf"
    big = (np.abs(C) > MAX_POSE_VARIANCE).any(axis=(1, 2))
    if big.any():
        return int(np.flatnonzero(big)[0]), f"holds an entry beyond {MAX_POSE_VARIANCE:g}"
    scale = np.maximum(np.abs(C).max(axis=(1, 2)), 1e-300)
    asym = np.abs(C - C.transpose(0, 2, 1)).max(axis=(1, 2)) > tol * scale
    if asym.any():
        return int(np.flatnonzero(asym)[0]), "is not symmetric"
    lam = np.linalg.eigvalsh((C + C.transpose(0, 2, 1)) / 2)[:, 0]
    neg = lam < -tol * scale
    if neg.any():
        i = int(np.flatnonzero(neg)[0])
        return i, (f"is not positive semi-definite (smallest eigenvalue "
                   f"{float(lam[i]):.3g})")
    return None, ""


# ---------------------------------------------------------------------------- one run
@dataclass(frozen=True)
class ConsistencyReport:
    """NEES of one run against truth.

    Attributes
    ----------
    steps : ndarray of int, shape (n,)
    nees : ndarray, shape (n,)
    mean_nees : float
        Descriptive only: one run's steps are correlated, so this mean has no χ²
        bounds.
    bounds : tuple of float
        Per-step two-sided 95 % bounds for 3 degrees of freedom.
    fraction_inside : float
        Fraction of steps with NEES inside ``bounds`` (0.95 expected).
    allowed_outside : int
        Most steps outside ``bounds`` that the 95 %-of-steps rule accepts.
    verdict : str
        ``"consistent"``, ``"optimistic"`` (errors larger than the covariance says) or
        ``"pessimistic"`` (smaller), by the 95 %-of-steps rule (:func:`steps_verdict`).
    """

    steps: NDArray[np.int64]
    nees: NDArray[np.float64]
    mean_nees: float
    bounds: tuple[float, float]
    fraction_inside: float
    allowed_outside: int
    verdict: str

    def summary(self) -> str:
        lo, hi = self.bounds
        n = len(self.steps)
        outside = n - int(round(self.fraction_inside * n))
        return (f"{n} steps: {100 * self.fraction_inside:.1f} % inside the per-step 95 % "
                f"bounds {lo:.3f}..{hi:.3f} of the NEES (3 dof), {outside} outside "
                f"(a consistent filter: at most {self.allowed_outside}); mean NEES "
                f"{self.mean_nees:.3f}; verdict: {self.verdict}")


def check_arrays(steps: ArrayLike, x_est: ArrayLike, C_est: ArrayLike,
                 x_true: ArrayLike) -> ConsistencyReport:
    """:class:`ConsistencyReport` from arrays (steps ``(n,)``, poses ``(n, 3)``,
    covariances ``(n, 3, 3)``, true poses ``(n, 3)``).

    Raises
    ------
    navbook.io.NavbookInputError
        Arrays of other shapes or of different lengths, a pose not finite or beyond
        :data:`MAX_POSE`, a covariance not finite or not symmetric positive
        semi-definite (naming its row, 0-based).
    """
    st = _real_array(steps, "steps", (-1,))
    xe = _real_array(x_est, "x_est", (-1, 3))
    Ce = _real_array(C_est, "C_est", (-1, 3, 3))
    xt = _real_array(x_true, "x_true", (-1, 3))
    lens = {"steps": len(st), "x_est": len(xe), "C_est": len(Ce), "x_true": len(xt)}
    if len(set(lens.values())) > 1:
        raise NavbookInputError("the arrays must have one row per step, got "
                                + ", ".join(f"{k}: {v}" for k, v in lens.items()))
    for what, a in (("x_est", xe), ("x_true", xt)):
        bad = _bad_poses(a)
        if bad is not None:
            raise NavbookInputError(f"row {bad}: the pose must be finite, at most "
                                    f"{MAX_POSE:g} from the origin", field=what)
    bad, why = _bad_covariances(Ce)
    if bad is not None:
        raise NavbookInputError(f"row {bad}: the covariance {why}", field="C_est")
    e = nees(xe, Ce, xt)
    n = len(e)
    if n == 0:
        raise NavbookInputError("no steps to compare")
    b = chi2_bounds(3)
    inside = float(np.mean((e >= b[0]) & (e <= b[1])))
    return ConsistencyReport(st.astype(np.int64), e, float(np.mean(e)), b, inside,
                             allowed_outside(n), steps_verdict(e, *b))


def _real_array(a: ArrayLike, name: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``a`` as a real float array of ``shape`` (``-1`` the number of steps), or a
    :class:`NavbookInputError` saying what it is instead."""
    from navbook.io.errors import excerpt

    try:
        arr = np.asarray(a)
        if np.iscomplexobj(arr):
            raise NavbookInputError("must be real numbers, got complex ones", field=name)
        arr = arr.astype(float)
    except (TypeError, ValueError, OverflowError) as exc:
        if isinstance(exc, NavbookInputError):
            raise
        raise NavbookInputError(f"must be an array of numbers of shape "
                                f"{_shape_text(shape)} ({excerpt(exc)})",
                                field=name) from None
    if arr.ndim != len(shape) or any(w != -1 and w != g
                                     for w, g in zip(shape, arr.shape, strict=True)):
        raise NavbookInputError(f"must have shape {_shape_text(shape)}, got "
                                f"{tuple(arr.shape)}", field=name)
    return arr


def _shape_text(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join("n" if w == -1 else str(w) for w in shape) + ")"


def check(history: str | os.PathLike[str] | History,
          truth: str | os.PathLike[str] | NDArray[np.float64]) -> ConsistencyReport:
    """NEES of a history CSV against a ``truth.csv`` (both by step number).

    Raises
    ------
    HistoryFileError, navbook.sim.TruthFileError
        Malformed files, or a history step that the truth file does not have (field
        ``step``, naming the first such step).
    """
    from navbook.sim import TruthFileError, read_truth

    h = history if isinstance(history, History) else read_history(history)
    tsrc = None if isinstance(truth, np.ndarray) else os.fspath(truth)
    t = truth if isinstance(truth, np.ndarray) else read_truth(truth)
    pos = {int(k): i for i, k in enumerate(t[:, 0])}
    missing = [int(k) for k in h.steps if int(k) not in pos]
    if missing:
        span = f"{int(t[0, 0])}..{int(t[-1, 0])}" if len(t) else "none"
        raise TruthFileError(f"has no step {missing[0]} of the history ({len(missing)} of "
                             f"{len(h.steps)} history steps missing; truth steps {span})",
                             file=tsrc, field="step")
    idx = [pos[int(k)] for k in h.steps]
    return check_arrays(h.steps, h.x, h.C, t[idx, 2:5])


@dataclass(frozen=True)
class ErrorBands:
    """Data of an error-with-±3σ plot: ``error (n, 3)`` and ``sigma3 (n, 3)`` per step
    (x [m], y [m], θ [rad]); an error outside ``±sigma3`` is a 3σ miss."""

    steps: NDArray[np.int64]
    error: NDArray[np.float64]
    sigma3: NDArray[np.float64]

    def fraction_inside(self) -> NDArray[np.float64]:
        """Per component, the fraction of steps with ``|error| <= sigma3``; (3,)."""
        return np.mean(np.abs(self.error) <= self.sigma3, axis=0)


def error_bands(steps: ArrayLike, x_est: ArrayLike, C_est: ArrayLike,
                x_true: ArrayLike) -> ErrorBands:
    """The pose error and ±3σ of each component per step (see :class:`ErrorBands`)."""
    st = _real_array(steps, "steps", (-1,))
    C = _real_array(C_est, "C_est", (-1, 3, 3))
    err = pose_errors(x_est, x_true)
    if not (len(st) == len(C) == len(err)) or not np.isfinite(st).all():
        raise NavbookInputError(f"the arrays must have one row per step, got steps: "
                                f"{len(st)}, C_est: {len(C)}, poses: {len(err)}")
    sd = np.sqrt(np.clip(np.diagonal(C, axis1=1, axis2=2), 0, None))
    return ErrorBands(st.astype(np.int64), err, 3 * sd)


# ---------------------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class MonteCarloResult:
    """NEES and NIS of ``runs`` simulated runs.

    Attributes
    ----------
    world : str
    mode : str
        ``"default"`` or ``"compat"``.
    runs, steps : int
    anees : ndarray, shape (steps,)
        Average NEES over the runs, per step.
    mean_anees : float
        Its mean over the steps (descriptive: the steps are correlated).
    bounds : tuple of float
        Two-sided 95 % bounds of the per-step average over ``runs`` independent runs.
    fraction_inside : float
        Fraction of steps whose ANEES lies inside ``bounds``.
    verdict : str
        The 95 %-of-steps rule on the ANEES (:func:`steps_verdict`).
    run_verdicts : tuple of str
        The same rule on each run's own NEES with the single-run bounds.
    mean_nis : float
        Average NIS per degree of freedom over all runs and steps (1 expected).
    nis_bounds : tuple of float
        Its two-sided 95 % bounds (white innovations: the sum of all NIS is χ²).
    nis_verdict : str
        ``mean_nis`` against ``nis_bounds``.
    """

    world: str
    mode: str
    runs: int
    steps: int
    anees: NDArray[np.float64]
    mean_anees: float
    bounds: tuple[float, float]
    fraction_inside: float
    verdict: str
    run_verdicts: tuple[str, ...]
    mean_nis: float
    nis_bounds: tuple[float, float]
    nis_verdict: str

    @property
    def consistent(self) -> bool:
        """The ANEES passes the 95 %-of-steps rule (``verdict == "consistent"``)."""
        return self.verdict == "consistent"

    @property
    def runs_consistent(self) -> int:
        """How many runs pass the rule on their own."""
        return sum(v == "consistent" for v in self.run_verdicts)


def monte_carlo(world: str = "beacons", seeds: Sequence[int] = tuple(range(20)),
                steps: int = 40, *, compat: bool = False, localize: bool = False,
                associate: str | None = None, config: Any = None) -> MonteCarloResult:
    """Simulate ``world`` for every seed, run SLAM (or localization against the true
    map) and average the NEES per step.

    Parameters
    ----------
    world : str or navbook.sim.World
        A shipped world name (``"beacons"``, ``"corridor"``) or a world.
    seeds : sequence of int
        One run per seed (``N = len(seeds)``).
    steps : int
        Steps per run.
    compat : bool
        Run the filter with the original's odometry quirks.
    localize : bool
        EKF localization against the true feature map instead of SLAM.
    associate : {None, "labels"}
        ``"labels"``: SLAM with the simulator's known data association.
    config : navbook.sim.SimConfig, optional
    """
    from navbook import sim as simmod
    from navbook.localization import run_localization
    from navbook.map import StochasticMap
    from navbook.slam import run_slam

    w = simmod.shipped_world(world) if isinstance(world, str) else world
    all_nees, nis_vals, nis_dofs = [], [], []
    with tempfile.TemporaryDirectory(prefix="navbook-mc-") as tmp:
        for s in seeds:
            run = simmod.simulate(w, steps=steps, seed=int(s), config=config)
            setup = simmod.write_experiment(run, Path(tmp) / f"seed{s}")
            if localize:
                truth_map = StochasticMap.load(setup.parent / "world.json")
                res: Any = run_localization(setup, truth_map, compat=compat)
            else:
                res = run_slam(setup, compat=compat, associate=associate)
            h = res.history_array()
            k = min(len(h), len(run.truth))
            C = h[:k, [7, 8, 9, 8, 10, 11, 9, 11, 12]].reshape(-1, 3, 3)
            all_nees.append(nees(h[:k, 4:7], C, run.truth[:k, 2:5]))
            v, d = nis(res.history)
            nis_vals.extend(v)
            nis_dofs.extend(d)
    k = min(len(a) for a in all_nees)
    E = np.array([a[:k] for a in all_nees])
    anees = E.mean(axis=0)
    n = len(seeds)
    b = chi2_bounds(3, runs=n)
    inside = float(np.mean((anees >= b[0]) & (anees <= b[1])))
    b1 = chi2_bounds(3)
    per_run = tuple(steps_verdict(e, *b1) for e in E)
    total = int(np.sum(nis_dofs))
    mnis = float(np.sum(nis_vals) / total) if total else math.nan
    nb = chi2_bounds(1, runs=total) if total else (math.nan, math.nan)
    return MonteCarloResult(w.name, "compat" if compat else "default", n, k, anees,
                            float(anees.mean()), b, inside, steps_verdict(anees, *b),
                            per_run, mnis, nb, _verdict(mnis, *nb) if total else "no NIS")


def mode_table(world: str = "beacons", seeds: Sequence[int] = tuple(range(20)),
               steps: int = 40, **kw: Any) -> list[MonteCarloResult]:
    """:func:`monte_carlo` in default and in compatibility mode, same seeds (the book's
    table; :func:`format_table` prints it)."""
    return [monte_carlo(world, seeds, steps, compat=c, **kw) for c in (False, True)]


def format_table(results: Sequence[MonteCarloResult]) -> str:
    """A plain-text table of Monte-Carlo results, one row each."""
    head = ("world", "mode", "runs", "steps", "mean ANEES", "95 % bounds (N runs)",
            "steps inside", "NEES verdict", "runs passing", "NIS/dof", "NIS verdict")
    rows = [(r.world, r.mode, str(r.runs), str(r.steps), f"{r.mean_anees:.3f}",
             f"{r.bounds[0]:.3f}..{r.bounds[1]:.3f}", f"{100 * r.fraction_inside:.0f} %",
             r.verdict, f"{r.runs_consistent}/{r.runs}", f"{r.mean_nis:.3f}",
             r.nis_verdict) for r in results]
    widths = [max(len(x[i]) for x in (head, *rows)) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)),
                      *(fmt.format(*r) for r in rows)])


# ---------------------------------------------------------------------------- heading
#: The setting where EKF-SLAM's inconsistency shows (issue 23): the range-bearing
#: sensor alone (:attr:`navbook.sim.SimConfig.rbsensor`), a large odometry error (the
#: heading's above all) and many laps of the beacons world.
INCONSISTENCY_CONFIG = {"rbsensor": 1, "kl": 1e-3, "kr": 1e-3, "rbstdrho": 0.05,
                        "rbstdphi": 0.02, "rs": 5.0}


@dataclass
class HeadingMonteCarlo:
    """The heading NEES of a Monte Carlo of SLAM runs (:func:`heading_monte_carlo`).

    Attributes
    ----------
    jacobians : str
        ``"current"`` (the standard EKF) or ``"first-estimates"`` (FEJ-EKF).
    runs, steps : int
    anees_heading : ndarray, shape (steps,)
        Heading NEES ``e_θ² / C_θθ`` averaged over the runs, per step (χ²(N)/N).
    anees_pose : ndarray, shape (steps,)
        Pose NEES (3 dof) averaged over the runs, per step (χ²(3N)/N).
    bounds_heading, bounds_pose : tuple of float
        Two-sided 95 % bounds of the two.
    outside_heading : float
        Fraction of steps whose heading ANEES is above the upper bound.
    mean_heading_last : float
        Mean heading ANEES over the last half of the steps.
    """

    jacobians: str
    runs: int
    steps: int
    anees_heading: NDArray[np.float64]
    anees_pose: NDArray[np.float64]
    bounds_heading: tuple[float, float]
    bounds_pose: tuple[float, float]
    outside_heading: float
    mean_heading_last: float


def heading_monte_carlo(runs: int = 20, steps: int = 1000, *,
                        jacobians: str = "current", config: Any = None,
                        world: str = "beacons", seed0: int = 0) -> HeadingMonteCarlo:
    """EKF-SLAM's heading NEES over ``runs`` simulated runs with known data association.

    Each run simulates ``world`` (seed ``seed0 + i``) with ``config`` (default:
    :data:`INCONSISTENCY_CONFIG`), switches every extractor but the range-bearing
    sensor's off, and runs SLAM with the simulator's labels (``associate="labels"``,
    so that data association plays no part) and the given ``jacobians``
    (:func:`navbook.slam.run_slam`). Julier & Uhlmann (2001), Bailey et al. (2006) and
    Huang & Dissanayake (2007) predict that the standard EKF's heading NEES leaves its
    bounds upwards (the filter is optimistic); the first-estimates Jacobian EKF
    (Huang, Mourikis & Roumeliotis 2008, :mod:`navbook.fej`) is their remedy.

    Measured (20 runs of 500 steps, seeds 0–19, :data:`INCONSISTENCY_CONFIG`; the 95 %
    bounds of the heading ANEES of 20 runs are 0.48 … 1.71): the standard EKF's heading
    ANEES is above the upper bound in 10.8 % of the steps (a consistent filter: 2.5 %),
    mean 1.36 over the last 250 steps (means of the five 100-step fifths: 1.39, 1.29,
    1.26, 1.41, 1.36); the FEJ-EKF's in 4.2 %, mean 0.88 (1.30, 1.10, 0.86, 0.92, 0.85).
    The pose ANEES (3 dof, bounds 2.02 … 4.16) over the
    last 250 steps: 3.48 and 2.88.
    """
    from navbook import io as nio
    from navbook import sim as simmod
    from navbook.geometry import diffangleunwrap
    from navbook.slam import run_slam

    cfg = config
    if cfg is None:
        cfg = simmod.SimConfig().with_fields(INCONSISTENCY_CONFIG)
    w = simmod.shipped_world(world)
    Eh, Ep = [], []
    with tempfile.TemporaryDirectory(prefix="navbook-mc-") as tmp:
        for r in range(runs):
            run = simmod.simulate(w, steps=steps, seed=seed0 + r, config=cfg)
            setup = simmod.write_experiment(run, Path(tmp) / f"seed{r}")
            exp = nio.read_setup(setup)
            off = {f"sensor{i}.extractionfnc": "" for i, s in exp.sensors.items()
                   if s.extractionfnc and s.extractionfnc != "extractrangebearing"}
            exp = exp.with_overrides(off)
            res = run_slam(exp, associate="labels", jacobians=jacobians)
            h = res.history_array()
            k = min(len(h), len(run.truth))
            C = h[:k, [7, 8, 9, 8, 10, 11, 9, 11, 12]].reshape(-1, 3, 3)
            Ep.append(nees(h[:k, 4:7], C, run.truth[:k, 2:5]))
            eth = diffangleunwrap(h[:k, 6], run.truth[:k, 4])
            Eh.append(eth ** 2 / h[:k, 12])
    k = min(len(a) for a in Eh)
    ah = np.mean([a[:k] for a in Eh], axis=0)
    ap = np.mean([a[:k] for a in Ep], axis=0)
    bh = chi2_bounds(1, runs=runs)
    bp = chi2_bounds(3, runs=runs)
    return HeadingMonteCarlo(jacobians, runs, k, ah, ap, bh, bp,
                             float(np.mean(ah > bh[1])), float(ah[k // 2:].mean()))
