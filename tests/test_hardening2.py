"""Hardening, second round (issue 22): large covariances, map JSON, closed streams,
consistency input, names that become code, simulate's bounds, messages, state between
runs. Each test is one of the issue's reproductions."""

from __future__ import annotations

import numpy as np
import pytest

import navbook
import navbook.sim  # noqa: F401  (registers the sim-* datasets)
from navbook.slam import SlamNumericalError


# ------------------------------------------------------------------ 1. large robot.C
@pytest.mark.parametrize("scale", [1e6, 1e8])
def test_large_initial_covariance_runs_and_stays_symmetric(scale):
    res = navbook.run_slam("sim-beacons", overrides={"robot.C": scale * np.eye(3)})
    C = res.map.C
    assert len(res.map) > 0
    assert np.array_equal(C, C.T)                     # symmetric by construction
    assert np.linalg.eigvalsh(C).min() >= -1e-9 * np.abs(C).max()


def test_integrate_new_symmetrises_the_new_block():
    from navbook.features import PointFeature
    from navbook.map import StochasticMap
    from navbook.robots import DiffDriveRobot
    from navbook.slam import integrate_new

    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 3)) * 1e4
    m = StochasticMap()
    m.add(DiffDriveRobot(x=[1.0, 2.0, 0.7], C=A @ A.T))
    obs = [PointFeature(None, rng.normal(size=2) * 5, np.diag([1e-3, 2e-3]))
           for _ in range(6)]
    integrate_new(m, obs, range(6))
    assert np.array_equal(m.C, m.C.T)


def test_filterpy_with_a_large_covariance_succeeds_or_says_why():
    pytest.importorskip("filterpy")
    try:
        navbook.run_slam("sim-beacons", update="filterpy",
                         overrides={"robot.C": 1e6 * np.eye(3)})
    except SlamNumericalError as e:
        assert "filterpy" in str(e) and "robot.C" in str(e)
