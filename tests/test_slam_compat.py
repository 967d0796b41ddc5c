"""Compatibility of whole SLAM runs with the original toolbox's reference outputs.

Tolerances from ``reference/README.md``: identical counts per step, the updated robot
within 1e-7, the final state within 1e-6 and the final covariance within 1e-9 (absolute).
"""

from __future__ import annotations

import numpy as np
import pytest

from navbook.slam import run_slam

# experiment -> steps passed to the original's slam()
RUNS = {"sjursflat-beacons": 280, "sjursflat-lines": 280, "bakery1": 160, "bakery3": 72}


@pytest.fixture(scope="module")
def compat_runs(data_dir, reference_dir):
    return {name: run_slam(name, steps=n, compat=True) for name, n in RUNS.items()}


def _ref(reference_dir, name, what):
    return np.loadtxt(reference_dir / f"{name}_{what}.txt", ndmin=2)


@pytest.mark.data
@pytest.mark.reference
@pytest.mark.parametrize("name", list(RUNS))
def test_counts_per_step_identical(compat_runs, reference_dir, name):
    ref = _ref(reference_dir, name, "steps")
    got = compat_runs[name].history_array()
    assert got.shape[0] == ref.shape[0], "number of steps run"
    np.testing.assert_array_equal(got[:, 0], ref[:, 0])
    for col, what in [(1, "observations"), (2, "accepted pairings"), (3, "new features")]:
        bad = np.flatnonzero(got[:, col] != ref[:, col])
        assert bad.size == 0, (
            f"{name}: {what} differ first at step {int(ref[bad[0], 0])}: "
            f"navbook {int(got[bad[0], col])}, original {int(ref[bad[0], col])}")


@pytest.mark.data
@pytest.mark.reference
@pytest.mark.parametrize("name", list(RUNS))
def test_updated_robot_per_step(compat_runs, reference_dir, name):
    ref = _ref(reference_dir, name, "steps")
    got = compat_runs[name].history_array()
    np.testing.assert_allclose(got[:, 4:], ref[:, 4:], rtol=0, atol=1e-7)


@pytest.mark.data
@pytest.mark.reference
@pytest.mark.parametrize("name", list(RUNS))
def test_regression_guard_at_the_achieved_agreement(compat_runs, reference_dir, name):
    # The tolerances (above) leave room for 1e-3 relative errors in small
    # covariance entries. navbook agrees with the original to ~1e-12; this guard keeps
    # it there, so a real change in estimate or integrate_new cannot hide.
    ref = _ref(reference_dir, name, "steps")
    got = compat_runs[name].history_array()
    np.testing.assert_allclose(got[:, 4:], ref[:, 4:], rtol=1e-9, atol=1e-12)
    m = compat_runs[name].map
    np.testing.assert_allclose(m.x, np.loadtxt(reference_dir / f"{name}_x.txt"),
                               rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(m.C, np.loadtxt(reference_dir / f"{name}_C.txt", ndmin=2),
                               rtol=1e-8, atol=1e-12)


@pytest.mark.data
@pytest.mark.reference
@pytest.mark.parametrize("name", list(RUNS))
def test_final_map(compat_runs, reference_dir, name):
    xr = np.loadtxt(reference_dir / f"{name}_x.txt")
    Cr = np.loadtxt(reference_dir / f"{name}_C.txt", ndmin=2)
    m = compat_runs[name].map
    assert m.size == xr.size, "state size (feature count and order)"
    np.testing.assert_allclose(m.x, xr, rtol=0, atol=1e-6)
    np.testing.assert_allclose(m.C, Cr, rtol=0, atol=1e-9)


@pytest.mark.data
@pytest.mark.parametrize("name", list(RUNS))
def test_covariance_symmetric_psd_after_every_step(data_dir, name):
    # check=True raises CovarianceError naming the step if the covariance degrades
    run_slam(name, steps=RUNS[name], check=True)
