"""navbook.ukf: sigma points and the unscented transform (floor 0), and UKF localization
checked against filterpy's UnscentedKalmanFilter over whole runs, and against the EKF
in the limit of small sigma-point spread."""

from __future__ import annotations

import numpy as np
import pytest

from navbook import sim
from navbook.geometry import diffangleunwrap
from navbook.io import iter_steps, read_setup
from navbook.localization import (
    localization_map,
    predict_against_map,
    run_localization,
)
from navbook.map import StochasticMap
from navbook.robots import Compat, get_robot_class, odometry_readings, odometry_sensor
from navbook.slam import match_nnsf, observe
from navbook.stats import merwe_weights, sigma_points, unscented_transform
from navbook.ukf import (
    UkfSettings,
    _moved,
    measurement_model,
    pose_mean,
    pose_residual,
    state_add,
)

filterpy = pytest.importorskip("filterpy")
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter  # noqa: E402


@pytest.fixture(scope="module", params=["beacons", "corridor"])
def experiment(request, tmp_path_factory):
    run = sim.simulate(sim.shipped_world(request.param), steps=80, seed=5)
    folder = tmp_path_factory.mktemp(request.param) / "exp"
    return sim.write_experiment(run, folder, f"sim{request.param}")


@pytest.mark.parametrize("alpha,beta,kappa", [(1.0, 2.0, 0.0), (1e-3, 2.0, 0.0),
                                              (0.5, 2.0, 1.0)])
def test_sigma_points_and_weights_are_filterpys(alpha, beta, kappa):
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    C = A @ A.T + 0.1 * np.eye(3)
    x = rng.normal(size=3)
    ref = MerweScaledSigmaPoints(3, alpha, beta, kappa)
    Wm, Wc = merwe_weights(3, alpha, beta, kappa)
    np.testing.assert_allclose(Wm, ref.Wm, rtol=1e-14)
    np.testing.assert_allclose(Wc, ref.Wc, rtol=1e-14)
    np.testing.assert_allclose(sigma_points(x, C, alpha, kappa), ref.sigma_points(x, C),
                               rtol=1e-12, atol=1e-12)


def test_sigma_points_of_a_singular_covariance_still_reproduce_it():
    """A start pose known exactly (C = 0, the bakery setups) or a rank-deficient C: no
    Cholesky factor, but the points' weighted covariance is still C."""
    Wm, Wc = merwe_weights(3, 1.0)
    x = np.array([1.0, 2.0, 0.5])
    np.testing.assert_array_equal(sigma_points(x, np.zeros((3, 3)), 1.0),
                                  np.tile(x, (7, 1)))
    v = np.array([1.0, -2.0, 0.5])
    C = np.outer(v, v) + np.diag([0, 1e-2, 0])
    m, S = unscented_transform(sigma_points(x, C, 1.0), Wm, Wc)
    np.testing.assert_allclose(m, x, atol=1e-12)
    np.testing.assert_allclose(S, C, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        sigma_points(x, -np.eye(3), 1.0)


def test_unscented_transform_is_exact_for_linear_maps():
    """For y = A x + b the transform returns A x̄ + b and A C Aᵀ exactly (any spread)."""
    rng = np.random.default_rng(2)
    L = rng.normal(size=(4, 4))
    C = L @ L.T + np.eye(4)
    x = rng.normal(size=4)
    A, b = rng.normal(size=(2, 4)), rng.normal(size=2)
    for alpha in (1.0, 0.3, 0.05):
        Wm, Wc = merwe_weights(4, alpha)
        assert Wm.sum() == pytest.approx(1.0, abs=1e-12)
        Y = sigma_points(x, C, alpha) @ A.T + b
        m, S = unscented_transform(Y, Wm, Wc)
        np.testing.assert_allclose(m, A @ x + b, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(S, A @ C @ A.T, rtol=1e-6, atol=1e-8)


def test_unscented_transform_second_moment_of_a_square():
    """y = x² of x ~ N(μ, σ²): E y = μ² + σ², var y = 4μ²σ² + 2σ⁴. Julier's points with
    n + κ = 3 (the Gaussian's kurtosis; α = 1, β = 0) get both exactly; β = 2 adds
    β σ⁴ (the covariance weight of the centre grows by β)."""
    mu, s2 = 0.7, 0.09
    Wm, Wc = merwe_weights(1, 1.0, 0.0, 2.0)
    Y = sigma_points([mu], [[s2]], 1.0, 2.0) ** 2
    m, S = unscented_transform(Y, Wm, Wc)
    assert m[0] == pytest.approx(mu * mu + s2, rel=1e-12)
    assert S[0, 0] == pytest.approx(4 * mu * mu * s2 + 2 * s2 * s2, rel=1e-9)
    _, Wc2 = merwe_weights(1, 1.0, 2.0, 2.0)
    _, S2 = unscented_transform(Y, Wm, Wc2)
    assert S2[0, 0] == pytest.approx(4 * mu * mu * s2 + 4 * s2 * s2, rel=1e-9)


def test_pose_mean_is_immune_to_the_fold():
    X = np.array([[0.0, 0.0, 0.01], [1.0, 0.0, 2 * np.pi - 0.03], [0.0, 1.0, 0.05]])
    w = np.array([0.5, 0.25, 0.25])
    m = pose_mean(X, w)
    assert m[2] == pytest.approx(0.01 * 0.5 + (-0.03) * 0.25 + 0.05 * 0.25, abs=1e-15)
    shifted = X.copy()
    shifted[:, 2] += 2 * np.pi
    np.testing.assert_allclose(pose_mean(shifted, w), m, atol=1e-12)
    r = pose_residual(X, m)
    assert np.abs(r[:, 2]).max() < 0.05


def _filterpy_run(setup, world_json, settings: UkfSettings):
    """Drive filterpy's UKF with navbook's functions; return posterior means and
    covariances per step."""
    exp = read_setup(setup)
    fixed = StochasticMap.load(world_json)
    robot = get_robot_class(exp.robot.cls).from_settings(exp.robot)
    lmap = localization_map(fixed, robot)
    sid = odometry_sensor(exp)
    sensor = exp.sensors[sid]
    q = Compat.resolve(False)
    points = MerweScaledSigmaPoints(3, settings.alpha, settings.beta, settings.kappa)
    ukf = UnscentedKalmanFilter(dim_x=3, dim_z=2, dt=1.0, hx=None, fx=None, points=points,
                                x_mean_fn=pose_mean, residual_x=pose_residual,
                                state_add=state_add)
    ukf.x = robot.x.copy()
    ukf.P = robot.C.copy()
    xs, Ps, pairings = [], [], []
    for step in iter_steps(exp):
        readings = odometry_readings(step, sid)
        r0 = lmap.robot.copy(x=ukf.x, C=np.zeros((3, 3)))
        ukf.Q = r0.predict_step(readings, sensor, compat=q)[0].C

        def fx(x, dt, readings=readings, r0=r0):
            return _moved(r0, x, readings, sensor, q)

        ukf.predict(fx=fx)
        ukf.P = 0.5 * (ukf.P + ukf.P.T)
        prior = lmap.robot.copy(x=ukf.x, C=ukf.P)
        prediction = predict_against_map(lmap, prior)
        local = observe(exp, step)
        matching = match_nnsf(prediction, local, exp.params.alpha)
        pairings.append([(p.observation, p.feature) for p in matching.pairings])
        if matching.pairings:
            model = measurement_model(lmap, prediction, local, matching.pairings)
            ukf.residual_z = model.residual
            ukf.z_mean = model.mean
            # filterpy overwrites the sigma points after predict; they are those of the prior
            ukf.update(model.z, R=model.R, hx=model.h)
            ukf.P = 0.5 * (ukf.P + ukf.P.T)     # filterpy never symmetrises (issue 13)
        xs.append(ukf.x.copy())
        Ps.append(ukf.P.copy())
    return np.array(xs), np.array(Ps), pairings


@pytest.mark.parametrize("alpha", [1.0, 0.1])
def test_whole_runs_agree_with_filterpy(experiment, alpha):
    settings = UkfSettings(alpha=alpha)
    world = experiment.parent / "world.json"
    res = run_localization(experiment, world, filter="ukf",
                           options={"alpha": alpha, "beta": settings.beta,
                                    "kappa": settings.kappa})
    xs, Ps, pairings = _filterpy_run(experiment, world, settings)
    assert res.n_pairings > 100
    assert [[(p.observation, p.feature) for p in s.pairings] for s in res.history] == pairings
    X = res.poses()
    assert np.abs(pose_residual(X, np.zeros(3))[:, :2] - xs[:, :2]).max() <= 1e-8
    assert np.abs(diffangleunwrap(X[:, 2], xs[:, 2])).max() <= 1e-8
    assert np.abs(res.covariances() - Ps).max() <= 1e-8


def test_small_spread_ukf_is_close_to_the_ekf(experiment):
    """With α → 0 the sigma points probe the linearisation, but the unscented mean keeps
    the second-order term ``½ ∇²h : C`` whatever α: the UKF stays within a small fraction
    of a standard deviation of the EKF, not equal to it. The first prediction (no update
    yet) is the EKF's to rounding (the odometry's covariance is the same sum)."""
    world = experiment.parent / "world.json"
    ekf = run_localization(experiment, world)
    ukf = run_localization(experiment, world, filter="ukf", options={"alpha": 1e-3})
    e0, u0 = ekf.history[0].predicted, ukf.history[0].predicted
    np.testing.assert_allclose(u0[0][:2], e0[0][:2], atol=1e-9)
    np.testing.assert_allclose(u0[1], e0[1], rtol=1e-8, atol=1e-15)
    Xe, Xu, Ce = ekf.poses(), ukf.poses(), ekf.covariances()
    sd = np.sqrt(np.diagonal(Ce, axis1=1, axis2=2))
    d = np.abs(pose_residual(Xu, np.zeros(3)) - pose_residual(Xe, np.zeros(3)))
    d[:, 2] = np.abs(diffangleunwrap(Xu[:, 2], Xe[:, 2]))
    assert (d / sd).max() < 0.05
    rel = np.abs(ukf.covariances() - Ce).max(axis=(1, 2)) / np.abs(Ce).max(axis=(1, 2))
    assert rel.max() < 0.02


def test_ukf_covariances_stay_symmetric_positive_definite(experiment):
    res = run_localization(experiment, experiment.parent / "world.json", filter="ukf")
    for C in res.covariances():
        assert np.array_equal(C, C.T)
        assert np.linalg.eigvalsh(C).min() > 0


def test_unknown_filter_and_option_are_input_errors(experiment):
    from navbook.io import NavbookInputError

    world = experiment.parent / "world.json"
    with pytest.raises(NavbookInputError, match="did you mean 'ukf'"):
        run_localization(experiment, world, filter="ukff", steps=2)
    with pytest.raises(NavbookInputError, match="no option 'particles'"):
        run_localization(experiment, world, filter="ukf", steps=2,
                         options={"particles": 10})
