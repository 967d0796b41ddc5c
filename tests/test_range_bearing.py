"""The range-bearing point model (navbook.features.RangeBearingFeature), its extractor
and the simulated range-bearing sensor: Jacobians against finite differences, the
integration against the prediction, the sensor's noise against its settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numdiff import jac

import navbook.io as nio
import navbook.sim as sim
from navbook.extraction import extract_range_bearing, get_extractor
from navbook.features import PointFeature, RangeBearingFeature, get_feature_class
from navbook.geometry import wrap_angle
from navbook.slam import run_slam

CASES = [([3.0, 1.0], [0.5, -0.2, 0.3]), ([-2.0, 0.5], [1.0, 1.0, 3.0]),
         ([0.2, -4.0], [0.0, 0.0, -2.5]), ([-1.0, -1.0], [0.5, 0.5, math.pi - 1e-3])]


def test_registered():
    assert get_feature_class("rbpoint") is RangeBearingFeature
    assert get_extractor("extractrangebearing") is extract_range_bearing


@pytest.mark.parametrize("x_f, x_r", CASES)
def test_predict_and_jacobians(x_f, x_r):
    z, Hr, Hm = RangeBearingFeature.predict(x_f, x_r)
    d = np.asarray(x_f) - np.asarray(x_r[:2])
    assert z[0] == pytest.approx(np.hypot(*d))
    assert abs(float(wrap_angle(z[1] - (math.atan2(d[1], d[0]) - x_r[2])))) < 1e-12
    args = (np.array(x_f), np.array(x_r))
    np.testing.assert_allclose(Hr, jac(RangeBearingFeature.predict, args, 1), atol=1e-7)
    np.testing.assert_allclose(Hm, jac(RangeBearingFeature.predict, args, 0), atol=1e-7)
    Z, HR, HM = RangeBearingFeature.predict_many(np.array([x_f, x_f]), x_r)
    np.testing.assert_array_equal(Z[1], z)
    np.testing.assert_array_equal(HR[0], Hr)


@pytest.mark.parametrize("x_f, x_r", CASES)
def test_integrate_inverts_predict(x_f, x_r):
    z, _, _ = RangeBearingFeature.predict(x_f, x_r)
    Cz = np.diag([0.01, 0.0004])
    Cr = np.diag([0.01, 0.02, 0.003])
    xw, Cw, Gr = RangeBearingFeature.integrate(z, Cz, x_r, Cr)
    np.testing.assert_allclose(xw, x_f, atol=1e-12)

    def world(zz, xr):
        return RangeBearingFeature.integrate(zz, Cz, xr, Cr)[0]
    Gr_fd = jac(world, (z, np.array(x_r)), 1, out=None)
    Gz_fd = jac(world, (z, np.array(x_r)), 0, out=None)
    np.testing.assert_allclose(Gr, Gr_fd, atol=1e-7)
    np.testing.assert_allclose(Cw, Gr_fd @ Cr @ Gr_fd.T + Gz_fd @ Cz @ Gz_fd.T, atol=1e-8)


def test_innovation_unwraps_the_bearing():
    nu = RangeBearingFeature.innovation([2.0, math.pi - 0.01], [2.1, -math.pi + 0.01])
    np.testing.assert_allclose(nu, [-0.1, -0.02], atol=1e-12)
    nu = RangeBearingFeature.innovation(np.zeros((3, 1, 2)), np.ones((1, 4, 2)))
    assert nu.shape == (3, 4, 2)


class _Reading(dict):
    pass


class _Sensor:
    def __init__(self, xs):
        self.xs = np.asarray(xs, float)
        self.stdrho = 0.05
        self.extra = {"stdphi": 0.02}


@pytest.mark.parametrize("xs", [[0, 0, 0], [0.2, -0.1, 0.4]])
def test_extractor_moves_into_the_robot_frame(xs):
    rho, phi = np.array([2.0, 5.0]), np.array([0.3, -2.0])
    feats = extract_range_bearing([_Reading(data2=rho, data3=phi)], _Sensor(xs), None)
    Cs = np.diag([0.05 ** 2, 0.02 ** 2])
    for f, r, p in zip(feats, rho, phi, strict=True):
        def to_robot(m):
            c, s = math.cos(xs[2]), math.sin(xs[2])
            q = np.array([m[0] * math.cos(m[1]), m[0] * math.sin(m[1])])
            q = np.array([c * q[0] - s * q[1] + xs[0], s * q[0] + c * q[1] + xs[1]])
            return np.array([np.hypot(*q), math.atan2(q[1], q[0])])
        np.testing.assert_allclose(f.x, to_robot([r, p]), atol=1e-12)
        J = jac(to_robot, (np.array([r, p]),), 0, out=None)
        np.testing.assert_allclose(f.C, J @ Cs @ J.T, atol=1e-10)
    with pytest.raises(ValueError, match="stdphi"):
        s = _Sensor([0, 0, 0])
        s.extra = {}
        extract_range_bearing([_Reading(data2=rho, data3=phi)], s, None)


@pytest.fixture(scope="module")
def rb_run(tmp_path_factory):
    cfg = sim.SimConfig(rbsensor=1, rbstdrho=0.05, rbstdphi=0.02)
    run = sim.simulate(sim.shipped_world("beacons"), steps=200, seed=3, config=cfg)
    return run, sim.write_experiment(run, tmp_path_factory.mktemp("rb") / "e", "simb")


def test_simulated_sensor_noise(rb_run):
    run, _ = rb_run
    world = run.world
    nus = []
    base = len(world.walls) + 1
    for k in range(run.n_steps):
        pose = run.truth[k, 2:5]
        for z, lab in zip(run.rb_measurements[k], run.rb_labels[k], strict=True):
            zt, _, _ = RangeBearingFeature.predict(world.beacons[lab - base], pose)
            nus.append(RangeBearingFeature.innovation(z, zt) / [0.05, 0.02])
    nus = np.array(nus)
    assert len(nus) > 500
    # normalised errors: zero mean, unit variance, uncorrelated (loose statistical bounds)
    assert np.all(np.abs(nus.mean(axis=0)) < 4 / np.sqrt(len(nus)))
    assert np.all(np.abs(nus.var(axis=0) - 1) < 0.15)


def test_default_simulation_unchanged_by_the_new_sensor():
    a = sim.simulate(sim.shipped_world("beacons"), steps=20, seed=1)
    b = sim.simulate(sim.shipped_world("beacons"), steps=20, seed=1,
                     config=sim.SimConfig(rbsensor=0))
    assert np.array_equal(a.truth, b.truth) and a.rb_measurements == []


def test_slam_with_the_range_bearing_sensor(rb_run):
    _, setup = rb_run
    exp = nio.read_setup(setup).with_overrides({"sensor2.extractionfnc": "",
                                                "sensor3.extractionfnc": ""})
    res = run_slam(exp, associate="labels")
    assert [e.kind for e in res.map] == ["rbpoint"] * len(res.map)
    assert len(res.map) == 8
    truth = sim.read_truth(setup.parent / "truth.csv")
    e = res.map.x[0:2] - truth[-1, 2:4]
    C = res.map.C[0:2, 0:2]
    assert float(e @ np.linalg.solve(C, e)) < 13.8          # chi2inv(0.999, 2)
    assert issubclass(RangeBearingFeature, PointFeature)
