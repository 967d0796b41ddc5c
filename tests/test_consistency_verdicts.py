"""The verdicts of navbook.consistency mean what they say (issue 26 item 1): the
95 %-of-steps rule, the single-run time-average NIS and the whiteness test."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from navbook import consistency as nc
from navbook.io import NavbookInputError
from navbook.slam import Innovation, Pairing


def test_allowed_outside_is_the_binomial_quantile():
    assert nc.allowed_outside(200) == int(scipy.stats.binom.ppf(0.95, 200, 0.05)) == 15
    assert nc.allowed_outside(40) == 4
    assert nc.allowed_outside(0) == 0
    # a consistent filter passes the rule in about 95 % of independent trials
    rng = np.random.default_rng(1)
    lo, hi = nc.chi2_bounds(3)
    passed = [nc.steps_verdict(rng.chisquare(3, 200), lo, hi) == "consistent"
              for _ in range(2000)]
    assert 0.93 < np.mean(passed) < 0.99


@pytest.mark.parametrize(("scale", "verdict"), [(1.0, "consistent"), (1.3 ** 2, "optimistic"),
                                                (1 / 1.3 ** 2, "consistent"),
                                                (1 / 2 ** 2, "pessimistic")])
def test_a_filter_thirty_percent_optimistic_is_caught(scale, verdict):
    """NEES of one run of 500 steps whose errors are 1.3 × what the filter's σ says: 14 %
    of its steps leave the per-step bounds, and the rule says "optimistic". The rule has
    little power against pessimism with one run's bounds (a σ 30 % too large leaves
    5.4 % of the steps outside, as many as a consistent filter; twice too large, 17 %):
    that is what the NIS time average and the N-run bounds are for."""
    rng = np.random.default_rng(7)
    e = scale * rng.chisquare(3, 500)
    lo, hi = nc.chi2_bounds(3)
    assert nc.steps_verdict(e, lo, hi) == verdict


def test_more_than_five_percent_outside_is_never_consistent():
    """The issue's table: 55 % of the steps inside the bounds was called consistent."""
    lo, hi = nc.chi2_bounds(3, runs=8)
    a = np.full(40, 3.0)
    a[:18] = 1.2                                  # 45 % below the lower bound
    assert nc.steps_verdict(a, lo, hi) == "pessimistic"
    a[:18] = 6.0
    assert nc.steps_verdict(a, lo, hi) == "optimistic"
    a[:4] = 6.0
    a[4:18] = 3.0
    assert nc.steps_verdict(a, lo, hi) == "consistent"         # 4 of 40 outside: allowed
    a[4] = np.nan
    assert nc.steps_verdict(a, lo, hi) == "optimistic"         # a NaN counts as above


def test_check_arrays_uses_the_steps_rule():
    steps = np.arange(1, 101)
    x = np.zeros((100, 3))
    C = np.repeat(np.eye(3)[None] * 1e-2, 100, 0)
    rng = np.random.default_rng(3)
    e = rng.standard_normal((100, 3)) * 0.1
    rep = nc.check_arrays(steps, x + e, C, x)
    assert rep.verdict == "consistent" and rep.allowed_outside == nc.allowed_outside(100)
    assert "at most" in rep.summary() and "verdict: consistent" in rep.summary()
    # a constant error whose NEES (0.75) lies inside the per-step bounds but whose mean
    # is far from 3: every step inside, so the steps rule accepts it (the NIS and the
    # Monte-Carlo average are what catch a bias like this one)
    rep = nc.check_arrays(steps, x + 0.05, C, x)
    assert rep.fraction_inside == 1 and rep.verdict == "consistent"


# ---------------------------------------------------------------------------- whiteness
class _Step:
    def __init__(self, k, innovation):
        self.k = k
        self.innovation = innovation


def _history(nu_per_step, S):
    """Steps with two paired features (ids 7 and 9), each a 2-d innovation."""
    out = []
    for k, nu in enumerate(nu_per_step, start=1):
        Sk = np.kron(np.eye(2), S)
        out.append(_Step(k, Innovation(nu.reshape(-1), Sk,
                                       [Pairing(0, 0, 7, 0.0), Pairing(1, 1, 9, 0.0)], [2, 2])))
    return out


S = np.array([[4e-4, 1e-4], [1e-4, 1e-4]])


def test_white_innovations_pass_and_correlated_ones_fail():
    rng = np.random.default_rng(11)
    L = np.linalg.cholesky(S)
    white = [(L @ rng.standard_normal((2, 2))).T for _ in range(400)]
    w = nc.whiteness(_history(white, S), lags=(1, 2))
    assert [x.lag for x in w] == [1, 2] and all(x.white for x in w)
    assert w[0].pairs == 399 * 4
    assert np.isclose(w[0].bound, scipy.stats.norm.ppf(0.975) / np.sqrt(399 * 4))
    # AR(1): ν_k = 0.5 ν_{k-1} + noise, the signature of a filter that lags behind
    prev = np.zeros((2, 2))
    ar = []
    for _ in range(400):
        prev = 0.5 * prev + (L @ rng.standard_normal((2, 2))).T
        ar.append(prev.copy())
    w = nc.whiteness(_history(ar, S))
    assert not w[0].white and w[0].rho > 0.3


def test_whiteness_is_invariant_to_the_units_of_S():
    rng = np.random.default_rng(2)
    L = np.linalg.cholesky(S)
    nus = [(L @ rng.standard_normal((2, 2))).T for _ in range(50)]
    a = nc.whiteness(_history(nus, S))[0].rho
    b = nc.whiteness(_history([100 * n for n in nus], 1e4 * S))[0].rho
    assert np.isclose(a, b, rtol=1e-12)


def test_whiteness_needs_lags_of_at_least_one():
    with pytest.raises(ValueError, match="lags"):
        nc.whiteness([], lags=(0,))


def test_nis_test_time_average_bounds_and_verdicts():
    rng = np.random.default_rng(5)
    L = np.linalg.cholesky(S)
    nus = [(L @ rng.standard_normal((2, 2))).T for _ in range(300)]
    rep = nc.nis_test(_history(nus, S))
    assert rep.verdict == "consistent" and rep.white
    assert rep.bounds == nc.chi2_bounds(1, runs=1200)
    assert np.isclose(rep.nis_per_dof, rep.nis.sum() / 1200)
    assert "NIS per dof" in rep.summary()
    assert nc.nis_test(_history([1.3 * n for n in nus], S)).verdict == "optimistic"
    assert nc.nis_test(_history([n / 1.3 for n in nus], S)).verdict == "pessimistic"
    with pytest.raises(NavbookInputError, match="no step with a pairing"):
        nc.nis_test([])


def test_nis_of_localization_on_simulated_data_is_white_and_consistent(tmp_path):
    """One simulated run, EKF localization against the true map: the single-run
    time-average NIS lies inside its bounds and the innovations are white."""
    from navbook import sim
    from navbook.localization import run_localization
    from navbook.map import StochasticMap

    run = sim.simulate(sim.shipped_world("beacons"), steps=150, seed=2)
    setup = sim.write_experiment(run, tmp_path / "exp")
    res = run_localization(setup, StochasticMap.load(setup.parent / "world.json"))
    rep = nc.nis_test(res.history)
    assert rep.verdict == "consistent", rep.summary()
    assert rep.white, rep.summary()


def test_monte_carlo_verdicts_per_run_and_nis_bounds():
    r = nc.monte_carlo("beacons", seeds=range(4), steps=15, associate="labels")
    assert len(r.run_verdicts) == 4 and 0 <= r.runs_consistent <= 4
    assert r.consistent == (r.verdict == "consistent")
    lo, hi = r.nis_bounds
    assert lo < 1 < hi and r.nis_verdict in ("consistent", "optimistic", "pessimistic")
    text = nc.format_table([r])
    assert "NEES verdict" in text and "runs passing" in text and f"/{r.runs}" in text
