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
    bounds : tuple of float
        Per-step two-sided 95 % bounds for 3 degrees of freedom.
    fraction_inside : float
        Fraction of steps with NEES inside ``bounds`` (0.95 expected).
    mean_bounds : tuple of float
        Two-sided 95 % bounds of the mean over the ``n`` steps as if independent (a
        single run's steps are correlated, so this is only indicative).
    verdict : str
        ``"consistent"``, ``"optimistic"`` (errors larger than the covariance says) or
        ``"pessimistic"`` (smaller), from ``mean_nees`` against ``mean_bounds``.
    """

    steps: NDArray[np.int64]
    nees: NDArray[np.float64]
    mean_nees: float
    bounds: tuple[float, float]
    fraction_inside: float
    mean_bounds: tuple[float, float]
    verdict: str

    def summary(self) -> str:
        lo, hi = self.bounds
        mlo, mhi = self.mean_bounds
        return (f"{len(self.steps)} steps: mean NEES {self.mean_nees:.3f} (3 dof; 95 % "
                f"bounds of the mean {mlo:.3f}..{mhi:.3f}); {100 * self.fraction_inside:.1f} % "
                f"of the steps inside the per-step 95 % bounds {lo:.3f}..{hi:.3f}; "
                f"verdict: {self.verdict}")


def _verdict(mean: float, lo: float, hi: float) -> str:
    if not math.isfinite(mean) or mean > hi:
        return "optimistic"
    if mean < lo:
        return "pessimistic"
    return "consistent"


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
    mb = chi2_bounds(3, runs=n)
    inside = float(np.mean((e >= b[0]) & (e <= b[1])))
    mean = float(np.mean(e))
    return ConsistencyReport(st.astype(np.int64), e, mean, b, inside, mb,
                             _verdict(mean, *mb))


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
    """NEES of ``runs`` simulated runs.

    Attributes
    ----------
    world : str
    mode : str
        ``"default"`` or ``"compat"``.
    runs, steps : int
    anees : ndarray, shape (steps,)
        Average NEES over the runs, per step.
    mean_anees : float
        Its mean over the steps.
    bounds : tuple of float
        Two-sided 95 % bounds of the per-step average over ``runs`` runs.
    fraction_inside : float
        Fraction of steps whose ANEES lies inside ``bounds``.
    mean_bounds : tuple of float
        Two-sided 95 % bounds of ``mean_anees`` as if all ``runs × steps`` NEES values
        were independent (indicative; steps of one run are correlated).
    mean_nis : float
        Average NIS per degree of freedom (1 expected).
    consistent : bool
        ``bounds[0] <= mean_anees <= bounds[1]``.
    """

    world: str
    mode: str
    runs: int
    steps: int
    anees: NDArray[np.float64]
    mean_anees: float
    bounds: tuple[float, float]
    fraction_inside: float
    mean_bounds: tuple[float, float]
    mean_nis: float
    consistent: bool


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
    mb = chi2_bounds(3, runs=n * k)
    mean = float(anees.mean())
    inside = float(np.mean((anees >= b[0]) & (anees <= b[1])))
    mnis = float(np.sum(nis_vals) / max(np.sum(nis_dofs), 1))
    return MonteCarloResult(w.name, "compat" if compat else "default", n, k, anees, mean,
                            b, inside, mb, mnis, bool(b[0] <= mean <= b[1]))


def mode_table(world: str = "beacons", seeds: Sequence[int] = tuple(range(20)),
               steps: int = 40, **kw: Any) -> list[MonteCarloResult]:
    """:func:`monte_carlo` in default and in compatibility mode, same seeds (the book's
    table; :func:`format_table` prints it)."""
    return [monte_carlo(world, seeds, steps, compat=c, **kw) for c in (False, True)]


def format_table(results: Sequence[MonteCarloResult]) -> str:
    """A plain-text table of Monte-Carlo results, one row each."""
    head = ("world", "mode", "runs", "steps", "mean ANEES", "95 % bounds (N runs)",
            "steps inside", "NIS/dof")
    rows = [(r.world, r.mode, str(r.runs), str(r.steps), f"{r.mean_anees:.3f}",
             f"{r.bounds[0]:.3f}..{r.bounds[1]:.3f}", f"{100 * r.fraction_inside:.0f} %",
             f"{r.mean_nis:.3f}") for r in results]
    widths = [max(len(x[i]) for x in (head, *rows)) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*("-" * w for w in widths)),
                      *(fmt.format(*r) for r in rows)])
