"""The first-estimates Jacobian EKF (navbook.fej): the composed odometry Jacobian has the
form FEJ relies on, the process noise is kept, the measurement Jacobians are those of
the first estimates, and a run with jacobians="first-estimates" works end to end."""

from __future__ import annotations

import numpy as np
import pytest

import navbook.io as nio
import navbook.sim as sim
from navbook.features import PointFeature, RangeBearingFeature
from navbook.fej import FirstEstimates, predicted_covariance
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import predict_measurements, run_slam


def _robot(x=(0.3, -0.4, 0.7)):
    return DiffDriveRobot("r", list(x), np.diag([1e-3, 2e-3, 5e-4]), 0.05, 0.05, 0.4, 0, 0)


def _readings(rng, n=10):
    phi = np.cumsum(rng.uniform(0.5, 2.0, size=(n, 2)), axis=0)
    return np.column_stack([phi[:, 0], phi[:, 1]])


def test_composed_odometry_jacobian_has_the_fej_form(rng):
    r = _robot()
    pred, F, _ = r.predict(_readings(rng), 1e-4, 1e-4)
    d = pred.x - r.x
    expect = np.array([[1, 0, -d[1]], [0, 1, d[0]], [0, 0, 1]])
    np.testing.assert_allclose(F, expect, atol=1e-12)


def test_prediction_hook_keeps_q_and_uses_the_propagated_poses(rng):
    m = StochasticMap()
    m.add(_robot())
    m.add(PointFeature(None, [2, 1], 0.1 * np.eye(2)), cross=0.001 * np.ones((2, 3)))
    h = FirstEstimates()
    pred, F, _ = m.robot.predict(_readings(rng), 1e-4, 1e-4)
    p1, F1 = h.on_prediction(m, pred, F)
    np.testing.assert_array_equal(F1, F)          # first step: x_{k|k-1} is x_{k|k}
    np.testing.assert_allclose(p1.C, pred.C, atol=1e-15)
    m.set_robot(p1)
    m.x[0:3] += [0.02, -0.03, 0.01]                # the update moved the robot
    C0 = m.C[0:3, 0:3].copy()
    pred2, F2, _ = m.robot.predict(_readings(rng), 1e-4, 1e-4)
    p2, Ff = h.on_prediction(m, pred2, F2)
    Q = pred2.C - F2 @ C0 @ F2.T
    np.testing.assert_allclose(p2.C - Ff @ C0 @ Ff.T, Q, atol=1e-14)
    d = pred2.x - p1.x                             # between the propagated estimates
    np.testing.assert_allclose(Ff, [[1, 0, -d[1]], [0, 1, d[0]], [0, 0, 1]], atol=1e-12)


@pytest.mark.parametrize("cls", [PointFeature, RangeBearingFeature])
def test_measurement_hook_linearises_at_first_estimates(rng, cls):
    m = StochasticMap()
    m.add(_robot())
    ids = [m.add(cls(None, rng.uniform(1, 4, 2), 0.05 * np.eye(2))) for _ in range(3)]
    n = m.size
    A = rng.normal(size=(n, n))
    m.set_state(m.x, A @ A.T / n + 0.01 * np.eye(n))
    h = FirstEstimates()
    first = {fid: m.x[m.entity(fid).slice].copy() for fid in ids}
    plain = predict_measurements(m)
    out = h.on_measurements(m, plain)              # records the first estimates
    g0, g1 = plain.groups[cls], out.groups[cls]
    np.testing.assert_allclose(g1.C, g0.C, atol=1e-12)   # independent S formula agrees
    m.x[3:] += 0.1                                  # the features' estimates move
    plain = predict_measurements(m)
    out = h.on_measurements(m, plain)
    g0, g1 = plain.groups[cls], out.groups[cls]
    np.testing.assert_array_equal(g1.z, g0.z)       # innovations use the current state
    for r, fid in enumerate(ids):
        _, Hr, Hm = cls.predict(first[fid], m.x[0:3])
        np.testing.assert_allclose(g1.H_r[r], Hr, atol=1e-12)
        np.testing.assert_allclose(g1.H_m[r], Hm, atol=1e-12)
    np.testing.assert_allclose(g1.C, predicted_covariance(m.C, g1.idx, g1.H_r, g1.H_m))


def test_run_with_first_estimates(tmp_path):
    cfg = sim.SimConfig(rbsensor=1)
    run = sim.simulate(sim.shipped_world("beacons"), steps=40, seed=2, config=cfg)
    setup = sim.write_experiment(run, tmp_path / "e", "simb")
    exp = nio.read_setup(setup).with_overrides({"sensor2.extractionfnc": "",
                                                "sensor3.extractionfnc": ""})
    a = run_slam(exp, associate="labels")
    b = run_slam(exp, associate="labels", jacobians="first-estimates")
    assert len(a.map) == len(b.map) >= 5
    assert not np.array_equal(a.map.C, b.map.C)
    assert np.linalg.eigvalsh(b.map.C).min() > 0
    with pytest.raises(ValueError, match="jacobians"):
        run_slam(exp, steps=2, jacobians="last")


def test_heading_monte_carlo_small():
    from navbook.consistency import chi2_bounds, heading_monte_carlo

    r = heading_monte_carlo(2, 25, jacobians="first-estimates")
    assert r.runs == 2 and r.steps == 25 and r.anees_heading.shape == (25,)
    assert r.bounds_heading == chi2_bounds(1, runs=2)
    assert r.bounds_pose == chi2_bounds(3, runs=2)
    assert np.all(r.anees_heading >= 0) and 0 <= r.outside_heading <= 1
    assert r.mean_heading_last == pytest.approx(r.anees_heading[12:].mean())
