"""FastSLAM 1.0 (navbook.fastslam): resampling, weights, agreement with EKF-SLAM in the
one-particle certain-pose limit, convergence on a simulated run, determinism (issue 25,
item 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import navbook
from navbook import fastslam as fs
from navbook.features import ArLineFeature
from navbook.geometry import diffangleunwrap
from navbook.map import StochasticMap
from navbook.slam import HISTORY_HEADER


@pytest.fixture(scope="module")
def beacons_run(tmp_path_factory):
    import navbook.sim as sim

    run = sim.simulate(sim.shipped_world("beacons"), steps=80, seed=6)
    return sim.write_experiment(run, tmp_path_factory.mktemp("fs") / "run")


def test_low_variance_resample_counts() -> None:
    """Systematic resampling gives every particle floor(N w) or ceil(N w) copies."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = rng.dirichlet(np.ones(7))
        idx = fs.low_variance_resample(w, rng)
        assert idx.shape == (7,) and np.all(np.diff(idx) >= 0)
        counts = np.bincount(idx, minlength=7)
        assert np.all(counts >= np.floor(7 * w) - 1e-9)
        assert np.all(counts <= np.ceil(7 * w) + 1e-9)
    idx = fs.low_variance_resample(np.array([0.5, 0.25, 0.25, 0.0]), rng)
    np.testing.assert_array_equal(np.bincount(idx, minlength=4), [2, 1, 1, 0])


def test_effective_size_and_weighted_pose() -> None:
    assert fs.effective_size(np.full(10, 0.1)) == pytest.approx(10)
    assert fs.effective_size(np.array([1.0, 0.0])) == pytest.approx(1)
    X = np.array([[0.0, 0.0, 0.1], [2.0, 0.0, 2 * math.pi - 0.1]])
    mean, C = fs.weighted_pose(X, np.array([0.5, 0.5]))
    assert mean[0] == pytest.approx(1.0)
    assert abs(diffangleunwrap(float(mean[2]), 0.0)) < 1e-12       # not π: circular
    assert C[2, 2] == pytest.approx(0.01)
    assert C[0, 0] == pytest.approx(1.0)


def test_one_certain_particle_is_ekf_slam(beacons_run) -> None:
    """With no odometry noise, a certain start and one particle, each feature's EKF is
    EKF-SLAM's (the robot–feature correlations vanish): same map to rounding."""
    ov = {"sensor1.kl": 0.0, "sensor1.kr": 0.0, "robot.C": np.zeros((3, 3))}
    e = navbook.run_slam(beacons_run, overrides=ov, steps=50, associate="labels")
    r = fs.run_fastslam(beacons_run, overrides=ov, steps=50, particles=1,
                        associate="labels", floor=1e-30)
    assert [f.kind for f in e.map] == [f.kind for f in r.map]
    assert len(e.map) >= 5
    for a, b in zip(e.map, r.map, strict=True):
        d = a.x - b.x
        if a.cls is ArLineFeature:
            d[0] = diffangleunwrap(float(a.x[0]), float(b.x[0]))
        assert np.abs(d).max() < 1e-9
        np.testing.assert_allclose(b.C, a.C, rtol=1e-7, atol=1e-15)


def test_converges_with_labels(beacons_run) -> None:
    import navbook.sim as sim

    r = fs.run_fastslam(beacons_run, particles=60, seed=2, associate="labels")
    truth = sim.read_truth(beacons_run.parent / "truth.csv")
    H = r.history_array()
    err = np.hypot(H[:, 4] - truth[:, 2], H[:, 5] - truth[:, 3])
    assert err.max() < 0.03
    dth = np.abs(np.asarray(diffangleunwrap(H[:, 6], truth[:, 4])))
    assert dth.max() < 0.02
    # every feature of the heaviest particle lies on a world feature
    world = StochasticMap.load(beacons_run.parent / "world.json")
    for f in r.map:
        best = min(max(f.cls.differences(f.x, w.x).values())
                   for w in world if w.cls is f.cls)
        assert best < 0.05
    assert r.n_eff is not None and np.all((r.n_eff >= 1 - 1e-9) & (r.n_eff <= 60 + 1e-9))


def test_deterministic_for_a_seed(beacons_run, tmp_path) -> None:
    a = fs.run_fastslam(beacons_run, steps=30, particles=20, seed=7)
    b = fs.run_fastslam(beacons_run, steps=30, particles=20,
                        rng=np.random.default_rng(7))
    c = fs.run_fastslam(beacons_run, steps=30, particles=20, seed=8)
    np.testing.assert_array_equal(a.history_array(), b.history_array())
    np.testing.assert_array_equal(a.map.x, b.map.x)
    assert not np.array_equal(a.history_array(), c.history_array())
    a.write_history_csv(tmp_path / "h.csv")
    assert (tmp_path / "h.csv").read_text().splitlines()[0] == ",".join(HISTORY_HEADER)
    a.map.save(tmp_path / "m.json")
    np.testing.assert_array_equal(StochasticMap.load(tmp_path / "m.json").x, a.map.x)
    assert "FastSLAM" in a.summary()


def test_bad_settings() -> None:
    with pytest.raises(ValueError, match="particles"):
        fs.run_fastslam("sim-beacons", particles=0)
    with pytest.raises(ValueError, match="associate"):
        fs.run_fastslam("sim-beacons", associate="jcbb")
