"""The SLAM step pieces, tested on small synthetic maps, and the filterpy cross-check."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest

from navbook.features import ArLineFeature, Feature, PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import (
    CovarianceError,
    Pairing,
    check_map_covariance,
    estimate,
    integrate_new,
    match_nnsf,
    predict_measurements,
    robot_displacement,
    run_slam,
)
from navbook.stats import chi2inv, mahalanobis


def random_spd(rng, n, scale=0.01):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + 0.1 * np.eye(n))


def random_map(rng, n_points=4, n_lines=3):
    """A map with a robot and features whose joint covariance is a random SPD matrix."""
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0.3, -0.2, 0.4], np.eye(3) * 1e-3))
    for _ in range(n_points):
        m.add(PointFeature(None, rng.uniform(-5, 5, 2), np.eye(2) * 1e-2), id=m.next_id())
    for _ in range(n_lines):
        m.add(ArLineFeature(None, [rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 5)],
                            np.eye(2) * 1e-3), id=m.next_id())
    m.set_state(m.x, random_spd(rng, m.size))
    return m


def observe_all(m, rng, noise=1e-3):
    """Observations of every map feature, perturbed, in map order."""
    obs = []
    for e in m:
        z, _, _ = e.cls.predict(e.x, m.x[:3])
        obs.append(e.cls(None, z + rng.normal(scale=noise, size=e.dim), np.eye(e.dim) * 1e-4))
    return obs


def test_robot_displacement_propagates_cross_covariances(rng):
    m = random_map(rng)
    C0 = m.C.copy()
    F = np.array([[1, 0, -0.1], [0, 1, 0.2], [0, 0, 1.0]])
    r = m.robot.copy(x=[1.0, 2.0, 0.5], C=np.eye(3) * 2e-3)
    robot_displacement(m, r, F)
    np.testing.assert_allclose(m.x[:3], [1.0, 2.0, 0.5])
    np.testing.assert_allclose(m.C[:3, :3], np.eye(3) * 2e-3)
    np.testing.assert_allclose(m.C[:3, 3:], F @ C0[:3, 3:])
    np.testing.assert_allclose(m.C[3:, :3], (F @ C0[:3, 3:]).T)
    np.testing.assert_array_equal(m.C[3:, 3:], C0[3:, 3:])


def test_predicted_covariance_is_jacobian_sandwich(rng):
    m = random_map(rng)
    pred = predict_measurements(m)
    for j, e in enumerate(m):
        z, C, Hr, Hm, idx = pred.feature(j)
        H = np.zeros((e.dim, m.size))
        H[:, :3] = Hr
        H[:, e.slice] = Hm
        np.testing.assert_allclose(C, H @ m.C @ H.T, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(z, e.cls.predict(e.x, m.x[:3])[0])


def test_match_accepts_unambiguous_and_flags_new(rng):
    m = random_map(rng, n_points=3, n_lines=2)
    obs = observe_all(m, rng)
    far = PointFeature(None, [100.0, 100.0], np.eye(2) * 1e-4)
    obs.append(far)
    pred = predict_measurements(m)
    res = match_nnsf(pred, obs, 0.99)
    assert [p.observation for p in res.pairings] == list(range(5))
    assert [p.feature for p in res.pairings] == list(range(5))
    assert res.new == [5] and res.ambiguous == []
    # the distances are the Mahalanobis distances with S = C_pred + C_obs
    for p in res.pairings:
        z, C, *_ = pred.feature(p.feature)
        o = obs[p.observation]
        nu = type(o).innovation(o.x, z)
        assert p.distance == pytest.approx(mahalanobis(nu, C + o.C), rel=1e-10)
        assert p.distance < chi2inv(0.99, 2)
    # points never pair with lines
    assert np.isinf(res.distances[0, 3:]).all()


def test_match_conservative_ambiguity_rule():
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.zeros((3, 3))))
    m.add(PointFeature(None, [2.0, 0.0], np.eye(2) * 0.01), id=1)
    m.add(PointFeature(None, [2.0, 0.1], np.eye(2) * 0.01), id=2)   # close to feature 1
    m.add(PointFeature(None, [0.0, 3.0], np.eye(2) * 0.01), id=3)
    obs = [PointFeature(None, [2.0, 0.05], np.eye(2) * 0.01),   # in both gates: ambiguous
           PointFeature(None, [0.0, 3.02], np.eye(2) * 0.01),   # only feature 3
           PointFeature(None, [0.01, 2.98], np.eye(2) * 0.01)]  # feature 3 again
    res = match_nnsf(predict_measurements(m), obs, 0.95)
    # observation 0 has two candidates; feature 3 has two candidates (obs 1 and 2)
    assert res.pairings == [] and res.new == [] and res.ambiguous == [0, 1, 2]
    assert res.candidates.sum() == 4
    res = match_nnsf(predict_measurements(m), obs[:2], 0.95)
    assert [(p.observation, p.feature_id) for p in res.pairings] == [(1, 3)]
    assert res.ambiguous == [0]


@pytest.mark.parametrize("seed", range(5))
def test_estimate_agrees_with_filterpy(seed):
    rng = np.random.default_rng(seed)
    m = random_map(rng, n_points=5, n_lines=4)
    obs = observe_all(m, rng)
    pred = predict_measurements(m)
    res = match_nnsf(pred, obs, 0.9999)
    assert len(res.pairings) >= 3
    a, b = m.copy(), m.copy()
    nu_a = estimate(a, pred, obs, res)
    nu_b = estimate(b, pred, obs, res, method="filterpy")
    np.testing.assert_array_equal(nu_a, nu_b)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.C, b.C, rtol=0, atol=1e-10)
    # the update only shrinks uncertainty and keeps the covariance symmetric PSD
    assert np.trace(a.C) < np.trace(m.C)
    check_map_covariance(a)


def test_estimate_with_line_angle_across_zero():
    # observed alpha just below 2pi, predicted just above 0: the innovation is small
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.eye(3) * 1e-4))
    m.add(ArLineFeature(None, [0.001, 2.0], np.eye(2) * 1e-4), id=1)
    obs = [ArLineFeature(None, [2 * np.pi - 0.001, 2.0], np.eye(2) * 1e-4)]
    pred = predict_measurements(m)
    res = match_nnsf(pred, obs, 0.99)
    assert len(res.pairings) == 1
    a, b = m.copy(), m.copy()
    nu = estimate(a, pred, obs, res)
    estimate(b, pred, obs, res, method="filterpy")
    assert nu[0] == pytest.approx(-0.002)
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)
    assert abs(a.x[3]) < 0.002   # not pulled by 2pi


def test_integrate_new_cross_covariances(rng):
    m = random_map(rng, n_points=2, n_lines=1)
    obs = [PointFeature(None, [1.0, 2.0], np.eye(2) * 1e-3),
           ArLineFeature(None, [0.3, 1.5], np.eye(2) * 1e-3)]
    n0 = m.size
    C0 = m.C.copy()
    ids = integrate_new(m, obs, [0, 1])
    assert ids == [4, 5]                     # number of entities before each (robot counts)
    x_r, C_rr = m.x[:3], m.C[:3, :3]
    _, Cf0, G0 = PointFeature.integrate(obs[0].x, obs[0].C, x_r, C_rr)
    _, Cf1, G1 = ArLineFeature.integrate(obs[1].x, obs[1].C, x_r, C_rr)
    np.testing.assert_allclose(m.C[n0:n0 + 2, :n0], G0 @ C0[:3, :])
    np.testing.assert_allclose(m.C[n0:n0 + 2, n0:n0 + 2], Cf0)
    # the second new feature is correlated with the first through the robot
    np.testing.assert_allclose(m.C[n0 + 2:, n0:n0 + 2], G1 @ m.C[:3, n0:n0 + 2])
    np.testing.assert_allclose(m.C[n0 + 2:, n0 + 2:], Cf1)
    np.testing.assert_allclose(m.C, m.C.T)
    check_map_covariance(m)


def test_check_map_covariance_names_step():
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.diag([1.0, 1.0, -1.0])))
    with pytest.raises(CovarianceError, match="after step 7"):
        check_map_covariance(m, 7)
    m.set_state(m.x, np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(CovarianceError, match="not symmetric"):
        check_map_covariance(m)


class RangeOnly(Feature):
    """Test-only feature type: a 3-D point (x, y, z) seen as (x_R, y_R, z).

    Nothing in navbook knows it; the SLAM step functions must handle it unchanged.
    """

    dim: ClassVar[int] = 3
    kind: ClassVar[str] = "test-point3d"

    @classmethod
    def predict(cls, x_f, x_r):
        z2, Hr, Hm = PointFeature.predict(x_f[:2], x_r)
        H_r = np.zeros((3, 3))
        H_r[:2] = Hr
        H_m = np.eye(3)
        H_m[:2, :2] = Hm
        return np.append(z2, x_f[2]), H_r, H_m

    @classmethod
    def integrate(cls, z, C_z, x_r, C_r):
        p, _, G2 = PointFeature.integrate(z[:2], C_z[:2, :2], x_r, C_r)
        G_r = np.zeros((3, 3))
        G_r[:2] = G2
        c, s = np.cos(x_r[2]), np.sin(x_r[2])
        G_z = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        return np.append(p, z[2]), G_r @ C_r @ G_r.T + G_z @ C_z @ G_z.T, G_r


def test_toy_feature_type_runs_through_a_slam_step(rng):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.eye(3) * 1e-4))
    truth = [np.array([2.0, 1.0, 0.5]), np.array([-1.0, 3.0, 1.5])]
    obs = [RangeOnly(None, t, np.eye(3) * 1e-3) for t in truth]
    obs.append(PointFeature(None, [4.0, -1.0], np.eye(2) * 1e-3))
    integrate_new(m, obs, range(3))
    assert [e.kind for e in m] == ["test-point3d", "test-point3d", "point"]
    # move the robot, observe again with noise, and update
    r = m.robot.copy(x=[0.5, 0.0, 0.1], C=np.eye(3) * 1e-3)
    robot_displacement(m, r, np.eye(3))
    pred = predict_measurements(m)
    obs2 = observe_all(m, rng, noise=1e-2)
    res = match_nnsf(pred, obs2, 0.999)
    assert len(res.pairings) == 3
    assert res.gates[RangeOnly] == pytest.approx(chi2inv(0.999, 3))
    a, b = m.copy(), m.copy()
    estimate(a, pred, obs2, res)
    estimate(b, pred, obs2, res, method="filterpy")
    np.testing.assert_allclose(a.x, b.x, atol=1e-10)
    check_map_covariance(a)
    # and it survives the JSON round trip of the map
    assert StochasticMap.from_dict(a.to_dict()).size == a.size


def test_pairings_are_in_observation_order(rng):
    m = random_map(rng, n_points=4, n_lines=0)
    obs = observe_all(m, rng)[::-1]
    res = match_nnsf(predict_measurements(m), obs, 0.999)
    assert [p.observation for p in res.pairings] == [0, 1, 2, 3]
    assert [p.feature for p in res.pairings] == [3, 2, 1, 0]
    assert all(isinstance(p, Pairing) for p in res.pairings)


@pytest.mark.data
@pytest.mark.parametrize(("name", "steps"), [("sjursflat-beacons", 280), ("bakery1", 160)])
def test_whole_run_with_filterpy_update(data_dir, name, steps):
    a = run_slam(name, steps=steps, compat=True)
    b = run_slam(name, steps=steps, compat=True, update="filterpy")
    assert [s.row()[:4] for s in a.history] == [s.row()[:4] for s in b.history]
    np.testing.assert_allclose(a.map.x, b.map.x, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.map.C, b.map.C, rtol=0, atol=1e-8)


@pytest.mark.data
def test_start_skips_steps_and_on_step_sees_each(data_dir):
    seen = []
    res = run_slam("bakery3", start=5, steps=4, on_step=lambda s, m: seen.append((s.k, len(m))))
    assert [s.k for s in res.history] == [5, 6, 7, 8]
    assert [k for k, _ in seen] == [5, 6, 7, 8]
    assert seen[-1][1] == len(res.map)


@pytest.mark.data
def test_overrides_change_the_run(data_dir):
    base = run_slam("bakery3", steps=20, compat=True)
    strict = run_slam("bakery3", steps=20, compat=True, overrides={"alpha": 0.5})
    assert strict.experiment.params.alpha == 0.5
    assert strict.n_pairings < base.n_pairings


@pytest.mark.data
def test_compare_modes_differ_only_in_odometry(data_dir):
    from navbook.slam import compare_modes

    c = compare_modes("bakery3", 30)
    assert c.steps == 30 and c.features_compat == c.features_default
    # the corrected model moves the robot by centimetres, not metres, on this run
    assert 0 < c.robot_position < 0.5 and 0 < c.robot_heading < 0.1
    assert c.point_position is None and c.line_alpha is not None and c.line_r is not None
    assert c.sd_ratio is not None and c.sd_ratio > 0


@pytest.mark.data
def test_missing_extraction_parameter_is_named_before_the_run(data_dir, tmp_path):
    from navbook.io import SetupFileError

    src = data_dir / "bakery" / "bakery3setup.m"
    text = "\n".join(l for l in src.read_text().splitlines()
                     if not l.startswith("params.fusealpha"))
    (tmp_path / "b3setup.m").write_text(text)
    for f in ("bakery3.cnt", "bakery3.scn"):
        (tmp_path / f).symlink_to(data_dir / "bakery" / f)
    with pytest.raises(SetupFileError, match=r"b3setup\.m.*params\.fusealpha.*extractlines"):
        run_slam(tmp_path / "b3setup.m", steps=1)


@pytest.mark.data
def test_slam_step_by_step_equals_run_slam(data_dir):
    from navbook import datasets
    from navbook.io import iter_steps
    from navbook.slam import initial_map, slam_step

    exp = datasets.load("bakery3")
    m = initial_map(exp)
    rows = [slam_step(m, exp, step, compat=True).row() for step in iter_steps(exp, steps=15)]
    ref = run_slam(exp, steps=15, compat=True)
    np.testing.assert_array_equal(np.array(rows), ref.history_array())
    np.testing.assert_array_equal(m.C, ref.map.C)
    with pytest.raises(ValueError, match="holds the robot"):
        slam_step(StochasticMap(), exp, next(iter(iter_steps(exp, steps=1))))


@pytest.mark.data
def test_map_and_robot_carry_the_master_timestamp(data_dir):
    res = run_slam("bakery3", steps=5)
    assert res.map.time == res.history[-1].time == res.map.robot.time
    assert [s.time for s in res.history] == sorted(s.time for s in res.history)


class ScaledDiffDrive(DiffDriveRobot):
    """Test-only robot type: a differential drive whose encoders count in degrees.

    Registered as ``params.robot.class = 'test-degrees'`` by its ``kind``; nothing in
    navbook knows it, so running it proves a robot type plugs in like a feature type.
    """

    kind = "test-degrees"
    typename = "test robot (encoders in degrees)"

    def predict_step(self, readings, sensor, compat=False):
        if isinstance(readings, np.ndarray):
            readings = np.radians(readings[:, :2])
        return self.predict(readings, sensor.kl, sensor.kr, compat=compat)


@pytest.mark.data
def test_a_new_robot_type_runs_with_no_change_to_the_slam_code(data_dir, tmp_path):
    from navbook.io import SetupFileError

    src = data_dir / "bakery" / "bakery3setup.m"
    lines = src.read_text().splitlines()
    text = "\n".join(l.replace("'robotdd'", "'test-degrees'") for l in lines)
    (tmp_path / "b3setup.m").write_text(text)
    (tmp_path / "bakery3.scn").symlink_to(data_dir / "bakery" / "bakery3.scn")
    # the same encoder file with the wheel angles in degrees
    enc = []
    for line in (data_dir / "bakery" / "bakery3.cnt").read_text().splitlines():
        tok = line.split()
        deg = [repr(float(np.degrees(float(t)))) for t in tok[2:4]]
        enc.append(" ".join([tok[0], tok[1], *deg]))
    (tmp_path / "bakery3.cnt").write_text("\n".join(enc) + "\n")
    ours = run_slam(tmp_path / "b3setup.m", steps=25, compat=True)
    ref = run_slam("bakery3", steps=25, compat=True)
    assert type(ours.map.robot) is ScaledDiffDrive
    np.testing.assert_array_equal(ours.history_array()[:, :4], ref.history_array()[:, :4])
    np.testing.assert_allclose(ours.map.x, ref.map.x, rtol=1e-9, atol=1e-12)
    # the map file keeps the robot type
    m = StochasticMap.from_dict(ours.map.to_dict())
    assert type(m.robot) is ScaledDiffDrive
    # an unknown robot class is named before the run
    (tmp_path / "bad.m").write_text(text.replace("'test-degrees'", "'hovercraft'"))
    with pytest.raises(SetupFileError, match=r"params\.robot\.class.*hovercraft"):
        run_slam(tmp_path / "bad.m", steps=1)
