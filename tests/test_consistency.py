"""navbook.consistency: NEES, NIS, chi-square bounds, Monte Carlo on simulated data, the
history/truth readers and ``navbook consistency``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from navbook import consistency, sim
from navbook.cli import main
from navbook.slam import run_slam


def _beacons_only() -> sim.World:
    w = sim.beacon_world()
    return sim.World(np.zeros((0, 4)), w.beacons, w.path, w.start, "beacons-only")


# ---------------------------------------------------------------------------- maths
def test_nees_wraps_the_angle_and_is_chi2_for_gaussian_errors(rng):
    C = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.002], [0.0, 0.002, 0.01]])
    n = 4000
    e = rng.multivariate_normal(np.zeros(3), C, size=n)
    truth = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(0, 2 * math.pi, n)])
    est = truth + e
    est[:, 2] = np.mod(est[:, 2], 2 * math.pi)        # estimates folded into [0, 2π)
    v = consistency.nees(est, np.repeat(C[None], n, 0), truth)
    np.testing.assert_allclose(v, np.einsum("ki,ij,kj->k", e, np.linalg.inv(C), e),
                               rtol=1e-9, atol=1e-12)
    assert scipy.stats.kstest(v, "chi2", args=(3,)).pvalue > 1e-3
    lo, hi = consistency.chi2_bounds(3)
    assert 0.93 < np.mean((v >= lo) & (v <= hi)) < 0.97


def test_chi2_bounds_for_n_runs():
    lo, hi = consistency.chi2_bounds(3, runs=20)
    assert lo == pytest.approx(scipy.stats.chi2.ppf(0.025, 60) / 20)
    assert hi == pytest.approx(scipy.stats.chi2.ppf(0.975, 60) / 20)
    assert lo < 3 < hi
    lo1, hi1 = consistency.chi2_bounds(3)
    assert lo1 < lo and hi < hi1                      # averaging narrows them
    lo2, hi2 = consistency.chi2_bounds(np.array([2, 4]))
    assert lo2.shape == (2,) and hi2[0] == pytest.approx(scipy.stats.chi2.ppf(0.975, 2))


def test_error_bands_hold_three_sigma():
    C = np.repeat(np.diag([0.01, 0.04, 0.0025])[None], 2, 0)
    b = consistency.error_bands([1, 2], [[0.1, 0, 0], [0.5, 0, 6.2]], C,
                                [[0, 0, 0], [0, 0, 0.1]])
    np.testing.assert_allclose(b.sigma3[0], [0.3, 0.6, 0.15])
    np.testing.assert_allclose(b.error[1], [0.5, 0, 6.2 - 0.1 - 2 * math.pi])
    np.testing.assert_allclose(b.fraction_inside(), [0.5, 1.0, 0.5])   # |−0.183| > 0.15


def test_verdicts():
    steps = np.arange(1, 51)
    x = np.zeros((50, 3))
    C = np.repeat(np.eye(3)[None] * 1e-2, 50, 0)
    e = np.tile([0.1, 0.1, 0.1], (50, 1))                 # NEES 3 per step
    assert consistency.check_arrays(steps, x + e, C, x).verdict == "consistent"
    assert consistency.check_arrays(steps, x + 3 * e, C, x).verdict == "optimistic"
    assert consistency.check_arrays(steps, x + 0.1 * e, C, x).verdict == "pessimistic"


# ---------------------------------------------------------------------------- Monte Carlo
def test_monte_carlo_anees_inside_the_bounds_default_mode():
    """20 seeds of a simulated run with model-matched noise (beacons: the extraction's
    covariance Cb/n is exact; Chong-Kleeman odometry as the filter assumes): the
    average NEES over the runs lies inside the two-sided 95 % bounds for N = 20."""
    r = consistency.monte_carlo(_beacons_only(), seeds=range(20), steps=30)
    assert r.runs == 20 and r.steps == 30 and r.mode == "default"
    lo, hi = r.bounds
    assert lo < r.mean_anees < hi, consistency.format_table([r])
    assert r.consistent
    assert r.fraction_inside > 0.8
    assert 0.8 < r.mean_nis < 1.2


def test_monte_carlo_localization_against_the_true_map():
    r = consistency.monte_carlo(_beacons_only(), seeds=range(20), steps=20, localize=True)
    assert r.consistent, consistency.format_table([r])
    assert 0.8 < r.mean_nis < 1.2


def test_mode_table_has_default_and_compat_rows():
    rows = consistency.mode_table(_beacons_only(), seeds=range(2), steps=6)
    assert [r.mode for r in rows] == ["default", "compat"]
    text = consistency.format_table(rows)
    assert "default" in text and "compat" in text and "ANEES" in text


# ---------------------------------------------------------------------------- files, CLI
@pytest.fixture(scope="module")
def run_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("c")
    run = sim.simulate(_beacons_only(), steps=25, seed=4)
    setup = sim.write_experiment(run, d / "exp")
    res = run_slam(setup)
    res.write_history_csv(d / "h.csv")
    return d, setup.parent / "truth.csv", d / "h.csv"


def test_check_reads_history_and_truth(run_files):
    _, truth, hist = run_files
    rep = consistency.check(hist, truth)
    assert len(rep.steps) == 25 and rep.verdict in ("consistent", "optimistic", "pessimistic")
    assert 0 <= rep.fraction_inside <= 1 and np.isfinite(rep.mean_nees)


def test_truth_steps_not_matching_the_history(run_files, tmp_path):
    _, truth, hist = run_files
    short = tmp_path / "truth.csv"
    short.write_text("\n".join(truth.read_text().splitlines()[:11]) + "\n")
    with pytest.raises(sim.TruthFileError, match=r"truth.csv, field step: has no step 11"):
        consistency.check(hist, short)


@pytest.mark.parametrize("text, words", [
    ("step,x\n1,2\n", "field header"),
    ("step,time,x,y,theta\n1,0,0,0\n", "line 2, field row"),
    ("step,time,x,y,theta\n2,0,0,0,0\n1,0,0,0,0\n", "line 3, field step"),
])
def test_bad_truth_files(tmp_path, text, words):
    p = tmp_path / "t.csv"
    p.write_text(text)
    with pytest.raises(sim.TruthFileError, match=words):
        sim.read_truth(p)


def test_bad_history_file(tmp_path):
    p = tmp_path / "h.csv"
    p.write_text("step,x,y\n")
    with pytest.raises(consistency.HistoryFileError, match="h.csv, line 1, field header"):
        consistency.read_history(p)


def test_cli_consistency(run_files, tmp_path, capsys):
    _, truth, hist = run_files
    png = tmp_path / "e.png"
    rc = main(["consistency", str(hist), str(truth), "--plot", str(png)])
    out = capsys.readouterr().out
    assert rc == 0 and "mean NEES" in out and "verdict" in out and "inside" in out
    assert png.stat().st_size > 1000
    rc = main(["consistency", str(truth), str(truth)])
    err = capsys.readouterr().err
    assert rc == 2 and "field header" in err and len(err.strip().splitlines()) == 1


def test_draw_error_bands_returns_artists(run_files):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from navbook.plotting import draw_error_bands

    _, truth, hist = run_files
    h = consistency.read_history(hist)
    t = sim.read_truth(truth)
    b = consistency.error_bands(h.steps, h.x, h.C, t[:, 2:5])
    fig, axes = plt.subplots(3, 1)
    out = draw_error_bands(b, axes)
    assert len(out["error"]) == 3 and len(out["band"]) == 3
    np.testing.assert_array_equal(out["band"][2][1].get_ydata(), b.sigma3[:, 2])
    plt.close(fig)
