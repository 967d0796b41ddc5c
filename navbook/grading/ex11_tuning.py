"""Checks of exercise 11: tune the odometry noise of a simulated robot by experiment
(oracle: navbook.consistency.nees, and simulated localization runs with the answer).

The exercise's robot (:func:`write_mystery_experiment`) is simulated with wheels noisier
than its setup file says. The student measures the noise with one-step dead-reckoning
NEES from the true poses (:func:`scale_k`, graded on generated data) and returns the
value found (:func:`tuned_k`, graded against the simulated truth within a tolerance and
by running the filter with it on fresh simulated runs: its ANEES must pass the test).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from navbook.consistency import chi2_bounds, nees
from navbook.grading.core import Exercise
from navbook.grading.tools import as_float, call, fail, fmt, random_cov

__all__ = ["EXERCISE", "DATASHEET_K", "PUBLIC_KEY", "true_k", "write_mystery_experiment",
           "anees_with"]

EXERCISE = Exercise(
    key="ex11_tuning",
    title="Tuning the odometry noise by experiment",
    functions=("scale_k", "tuned_k"),
    forbidden=("navbook.consistency.nees", "navbook.consistency.check_arrays",
               "navbook.consistency.monte_carlo", "navbook.consistency.check"),
    allowed_modules=("navbook.geometry",),
)
ex = EXERCISE

#: What the mystery robot's setup file claims (kl = kr, m): the wheels' datasheet.
DATASHEET_K = 1e-5
#: The grading base seed of the public experiment (students' self-checks, the notebook).
PUBLIC_KEY = 2004
_TOLERANCE = 0.25          # relative, on tuned_k
WORLD = "corridor"
STEPS = 300
SEED = 16
# The wheels' true noise is not stored anywhere: it is drawn from the grading base seed
# (log-uniform in [4.5e-5, 4.5e-4] m), so under a private seed (the Gradescope bundle's)
# only the trusted side, which holds the seed, knows it. The salt only makes the public
# seed's value land where this exercise's public experiment always had it, which keeps
# the notebook's numbers; that one is public by design: anyone can run the public
# experiment and measure it.
_K_RANGE = (4.5e-5, 4.5e-4)
_K_SALT = 10241


def true_k(key: int = PUBLIC_KEY) -> float:
    """The mystery robot's true ``kl = kr`` (m) under grading base seed ``key``: a secret
    of the trusted side whenever ``key`` is (computed, never stored)."""
    u = float(np.random.default_rng([int(key), 0x6B11, _K_SALT]).random())
    lo, hi = _K_RANGE
    return float(lo * (hi / lo) ** u)


def _mystery(seed: int, steps: int, key: int = PUBLIC_KEY):
    """The mystery robot's simulation, its config relabelled with the datasheet value."""
    from navbook import sim

    k = true_k(key)
    cfg = sim.SimConfig(kl=k, kr=k)
    run = sim.simulate(sim.shipped_world(WORLD), steps=steps, seed=seed, config=cfg)
    return replace(run, config=replace(cfg, kl=DATASHEET_K, kr=DATASHEET_K))


def write_mystery_experiment(folder: str | os.PathLike[str], seed: int = SEED,
                             steps: int = STEPS, *, key: int = PUBLIC_KEY) -> Path:
    """Write the exercise's experiment into the empty (or new) ``folder``.

    A differential-drive robot driven through the shipped ``corridor`` world
    (:mod:`navbook.sim`, ``steps`` laser steps, ``seed``), with ``truth.csv`` and
    ``world.json``. Its setup file (and ``simconfig.json``) state the wheels' datasheet
    value ``kl = kr = 1e-5`` m; the wheels are noisier than that, by an amount that
    depends on the grading base seed ``key`` (the public one by default; the Gradescope
    bundle writes the experiment of its private seed for the instructor to hand out,
    see :func:`navbook.grading.gradescope.write_bundle`).

    Returns
    -------
    pathlib.Path
        The setup file (``simcorridorsetup.m``).
    """
    from navbook import sim

    return sim.write_experiment(_mystery(seed, steps, key), folder)


# ---------------------------------------------------------------- scale_k
def _data(rng: np.random.Generator, n: int, k0: float, k_true: float, wrap: bool = True):
    """One-step predictions: covariances ∝ ``k0``, errors drawn with ``k_true``."""
    x_true = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    A = np.array([random_cov(rng, 3, 0.1) for _ in range(n)])
    C = k0 * A / 1e-5
    e = np.array([rng.multivariate_normal(np.zeros(3), c * k_true / k0) for c in C])
    x_pred = x_true + e
    if wrap:   # headings near ±π and outside [−π, π): the error must be wrapped
        x_true[: n // 2, 2] = np.pi - 0.001
        x_pred[: n // 2, 2] = x_true[: n // 2, 2] + e[: n // 2, 2]
        x_pred[: n // 2, 2] = (x_pred[: n // 2, 2] + np.pi) % (2 * np.pi) - np.pi
        x_pred[n // 2:, 2] += 2 * np.pi
    return x_pred, C, x_true


# Hand-built cases (seed-independent): an exact answer (one step whose NEES is 6 with
# k0 = 1e-5, so k̂ = 2e-5), a heading error across ±π, and fixed-seed data sets.
def _edge_cases():
    C = np.diag([0.01, 0.01, 0.0025])
    one = (np.array([[0.1, 0.2, 0.05]]) + np.array([[0.2, 0.1, 0.05]]), np.array([C]),
           np.array([[0.1, 0.2, 0.05]]), 1e-5)           # e = (0.2, 0.1, 0.05): ε = 6
    across = (np.array([[0.0, 0.0, -np.pi + 0.02]]), np.array([C]),
              np.array([[0.0, 0.0, np.pi - 0.03]]), 2e-5)  # heading error +0.05
    g = np.random.default_rng(1100)
    fixed = [(*_data(g, 40, 1e-5, 6e-5), 1e-5), (*_data(g, 25, 3e-4, 1e-4), 3e-4)]
    return [one, across, *fixed]


def _want(x_pred, C, x_true, k0):
    return float(k0 * np.mean(nees(x_pred, C, x_true)) / 3.0)


@ex.check("scale_k", "k̂ = k0 · mean(NEES) / 3 from one-step predictions, hand-built and "
          "20 random data sets", 4)
def _scale(fn, rng):
    cases = _edge_cases()
    for _ in range(20):
        k0 = float(10 ** rng.uniform(-6, -3))
        kt = k0 * float(10 ** rng.uniform(-1, 1))
        cases.append((*_data(rng, int(rng.integers(1, 60)), k0, kt,
                             wrap=bool(rng.integers(0, 2))), k0))
    for c, (xp, C, xt, k0) in enumerate(cases):
        got = as_float(call(fn, xp, C, xt, k0), "scale_k(x_pred, C_pred, x_true, k0)")
        want = _want(xp, C, xt, k0)
        eps = nees(xp, C, xt)
        raw = np.einsum("ki,kij,kj->k", xp - xt, np.linalg.inv(C), xp - xt)
        hints = [
            ("the heading error must be wrapped into [−π, π) before the NEES.",
             k0 * raw.mean() / 3),
            ("multiply by k0: the covariances are proportional to the k the predictions "
             "were made with, so the NEES scales as k0 / k_true.", eps.mean() / 3),
            ("upside down: a NEES above 3 means the covariance was too small, so the true "
             "k is larger than k0: k̂ = k0 · mean(NEES) / 3.", 3 * k0 / eps.mean()
             if eps.mean() > 0 else None),
            ("a pose NEES has 3 degrees of freedom: divide by 3.", k0 * eps.mean() / 2),
            ("use the mean NEES, not the median.", k0 * np.median(eps) / 3),
        ]
        tol = 1e-9 * abs(want) + 1e-18
        if abs(got - want) <= tol:
            continue
        hint = next((t for t, w in hints if w is not None
                     and abs(got - w) <= 1e-9 * abs(w) + 1e-18), None)
        fail(f"scale_k is {got:.6g}, expected {want:.6g}.\n  (case {c}: {len(xp)} steps, "
             f"k0 = {k0:.3g}, mean NEES {eps.mean():.4g}; x_pred[:2] = {fmt(xp[:2])}, "
             f"x_true[:2] = {fmt(xt[:2])})" + (f"\n  Hint: {hint}" if hint else ""))


# ---------------------------------------------------------------- tuned_k
def _tuned(fn) -> float:
    k = as_float(call(fn), "tuned_k()")
    if not k > 0:
        fail(f"tuned_k() is {k:g}: kl = kr must be positive (a variance per metre, m)")
    return k


@ex.check("tuned_k", f"within ±{100 * _TOLERANCE:g} % of the mystery robot's wheel noise", 3)
def _tuned_value(fn, rng, seed=PUBLIC_KEY):
    k = _tuned(fn)
    truth = true_k(seed)
    if abs(k - truth) <= _TOLERANCE * truth:
        return
    # the hints say which way and which mistake, never by how much (two submissions with
    # a factor each would give the answer away)
    if abs(k - DATASHEET_K) <= 0.05 * DATASHEET_K:
        hint = ("that is the setup file's (datasheet) value: the experiment shows the "
                "wheels are noisier; measure k with scale_k on the one-step predictions.")
    elif abs(np.sqrt(k) - truth) <= _TOLERANCE * truth or \
            abs(k - np.sqrt(truth)) <= _TOLERANCE * np.sqrt(truth):
        hint = ("k is a variance per metre driven (var(s) = k·|s|, k in m), not a standard "
                "deviation: do not take a square root (or square it).")
    elif k < truth:
        hint = ("too small: with it the filter is overconfident, its NEES above 3. "
                "Measure k on the experiment's one-step predictions with scale_k.")
    else:
        hint = ("too large: with it the filter is pessimistic, its NEES below 3. "
                "Measure k on the experiment's one-step predictions with scale_k.")
    fail(f"tuned_k() = {k:.4g} m is not the wheels' noise (tolerance "
         f"±{100 * _TOLERANCE:g} %).\n  Hint: {hint}")


_CHECK_SEEDS = (101, 102, 103, 104)
_CHECK_STEPS = 30


def anees_with(k: float, key: int = PUBLIC_KEY) -> tuple[float, tuple[float, float]]:
    """Mean ANEES of EKF localization with ``kl = kr = k`` (m) on 4 fresh runs of the
    mystery robot (30 steps each, against the true map), and the 95 % bounds of 4 runs.
    ``key``: the grading base seed whose robot is simulated (the public one by default).

    Returns
    -------
    mean : float
        The ANEES per step, averaged over the steps.
    bounds : tuple of float
        ``navbook.consistency.chi2_bounds(3, runs=4)``.
    """
    from navbook import sim
    from navbook.localization import run_localization
    from navbook.map import StochasticMap

    E = []
    with tempfile.TemporaryDirectory(prefix="navbook-ex11-") as tmp:
        for s in _CHECK_SEEDS:
            run = _mystery(s, _CHECK_STEPS, key)
            setup = sim.write_experiment(run, Path(tmp) / f"seed{s}")
            truth_map = StochasticMap.load(setup.parent / "world.json")
            res = run_localization(setup, truth_map,
                                   overrides={"sensor1.kl": k, "sensor1.kr": k})
            h = res.history_array()
            n = min(len(h), len(run.truth))
            C = h[:n, [7, 8, 9, 8, 10, 11, 9, 11, 12]].reshape(-1, 3, 3)
            E.append(nees(h[:n, 4:7], C, run.truth[:n, 2:5]))
    n = min(len(e) for e in E)
    anees = np.mean([e[:n] for e in E], axis=0)
    return float(anees.mean()), chi2_bounds(3, runs=len(E))


@ex.check("tuned_k", "localization with kl = kr = tuned_k() is consistent: mean ANEES of 4 "
          "fresh simulated runs inside the 95 % bounds of 4 runs", 2, timeout=20.0)
def _tuned_consistent(fn, rng, seed=PUBLIC_KEY):
    k = _tuned(fn)
    if not 1e-8 <= k <= 1.0:
        fail(f"tuned_k() = {k:.4g} m is far outside any plausible wheel noise "
             "(1e-8 … 1 m); the filter was not run with it")
    mean, (lo, hi) = anees_with(k, seed)
    if lo <= mean <= hi:
        return
    # the side only: the ANEES itself would give k's true value (about k · ANEES / 3)
    side = ("above the upper bound: the filter is overconfident, k is too small"
            if mean > hi else "below the lower bound: the filter is pessimistic, k is too "
            "large")
    fail(f"with kl = kr = {k:.4g} m, the mean ANEES over {len(_CHECK_SEEDS)} runs of "
         f"{_CHECK_STEPS} steps is {side} of the 95 % interval of {len(_CHECK_SEEDS)} runs "
         f"({lo:.3f} … {hi:.3f}).")
