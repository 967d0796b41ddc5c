"""navbook.mcl: Monte Carlo localization, and the particle helpers of navbook.stats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navbook import consistency, sim
from navbook.features import ArLineFeature, PointFeature
from navbook.geometry import diffangleunwrap
from navbook.io import iter_steps, read_setup
from navbook.localization import localization_map, run_localization
from navbook.map import StochasticMap
from navbook.mcl import (
    MclSettings,
    _factory,
    log_likelihood,
    particle_mean,
    predict_particles,
    sample_motion,
)
from navbook.robots import Compat, DiffDriveRobot, get_robot_class
from navbook.stats import effective_sample_size, normalize_log_weights, systematic_resample


@pytest.fixture(scope="module")
def beacons(tmp_path_factory):
    run = sim.simulate(sim.shipped_world("beacons"), steps=80, seed=7)
    setup = sim.write_experiment(run, tmp_path_factory.mktemp("pf") / "exp", "simb")
    return setup, sim.read_truth(setup.parent / "truth.csv")


def asymmetric_world() -> sim.World:
    """The beacon room with a ninth beacon that breaks its 180° symmetry."""
    w = sim.beacon_world()
    return sim.World(w.walls, np.vstack([w.beacons, [[2.0, 4.5]]]), w.path, w.start,
                     "beacons9")


# ------------------------------------------------------------------ stats helpers
def test_ess_identities():
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10)
    assert effective_sample_size(np.eye(1, 10)[0]) == pytest.approx(1)
    w = np.random.default_rng(0).random(50)
    assert effective_sample_size(w) == pytest.approx(effective_sample_size(7 * w))
    k = np.zeros(50)
    k[:5] = 0.2                                 # k equal weights, the rest 0: ESS = k
    assert effective_sample_size(k) == pytest.approx(5)
    assert 1 <= effective_sample_size(w) <= 50
    lw = np.log(w) - 1000.0                     # far below exp's range
    wn, tot = normalize_log_weights(lw)
    np.testing.assert_allclose(wn, w / w.sum(), rtol=1e-12)
    assert tot == pytest.approx(math.log(w.sum()) - 1000.0)


def test_systematic_resampling_is_unbiased_with_low_variance():
    rng = np.random.default_rng(3)
    w = rng.random(7) ** 3
    w /= w.sum()
    n, reps = 100, 4000
    counts = np.zeros((reps, 7))
    for r in range(reps):
        idx = systematic_resample(w, rng, n)
        assert np.all(np.diff(idx) >= 0)
        counts[r] = np.bincount(idx, minlength=7)
    mean = counts.mean(axis=0)
    # expected counts n w_i; the standard error of the mean is below 0.5 / sqrt(reps)
    np.testing.assert_allclose(mean, n * w, atol=4 * 0.5 / math.sqrt(reps))
    # every count is floor or ceil of n w_i (low variance), unlike multinomial sampling
    assert np.all(counts >= np.floor(n * w) - 1e-9)
    assert np.all(counts <= np.ceil(n * w) + 1e-9)


def test_resampling_uses_only_the_passed_generator():
    w = np.full(5, 0.2)
    a = systematic_resample(w, np.random.default_rng(9))
    b = systematic_resample(w, np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, np.arange(5))       # equal weights: one copy each


# ------------------------------------------------------------------ models
def test_particle_predictions_equal_the_feature_models():
    rng = np.random.default_rng(4)
    P = np.column_stack([rng.uniform(-3, 3, 20), rng.uniform(-3, 3, 20),
                         rng.uniform(0, 2 * np.pi, 20)])
    pts = rng.uniform(-5, 5, (6, 2))
    Z, Hm = predict_particles(PointFeature, pts, P)
    lines = np.column_stack([rng.uniform(0, 2 * np.pi, 6), rng.uniform(0.5, 4, 6)])
    ZL, HL = predict_particles(ArLineFeature, lines, P)
    for n in range(20):
        for k in range(6):
            z, _, hm = PointFeature.predict(pts[k], P[n])
            np.testing.assert_allclose(Z[n, k], z, atol=1e-12)
            np.testing.assert_allclose(Hm[n, k], hm, atol=1e-12)
            z, _, hm = ArLineFeature.predict(lines[k], P[n])
            if z[1] < 0:                   # the visible form, and the flip's Jacobian
                hm = np.diag([1.0, -1.0]) @ hm
                z = ArLineFeature.visible_form(z)
            assert abs(diffangleunwrap(ZL[n, k, 0], z[0])) < 1e-12
            assert ZL[n, k, 1] == pytest.approx(z[1], abs=1e-12)
            np.testing.assert_allclose(HL[n, k], hm, atol=1e-12)


def test_sampled_motion_has_the_odometry_mean_and_covariance():
    """Many particles from one pose: their mean and covariance are the EKF prediction's
    (the odometry model's first and second moments; small noise keeps it linear)."""
    robot = DiffDriveRobot(x=[1.0, 2.0, 0.3], C=np.zeros((3, 3)), rl=0.05, rr=0.05, b=0.4)

    class Sensor:
        kl = kr = 1e-4

    t = np.linspace(0, 1, 11)
    readings = np.column_stack([6.0 * t, 9.0 * t])           # a gentle left turn
    pred, _, _ = robot.predict(readings, Sensor.kl, Sensor.kr)
    X = np.tile(robot.x, (200_000, 1))
    Y = sample_motion(X, readings, robot, Sensor, np.random.default_rng(5))
    m, C = particle_mean(Y)
    sd = np.sqrt(np.diag(pred.C))
    # the sampled mean differs from the odometry's by the second-order bias of the cosine
    # and sine (about Δs C_θθ / 2), and by the Monte Carlo error
    ds = 0.5 * (6.0 + 9.0) * 0.05
    assert np.all(np.abs(m - pred.x) < 4 * sd / math.sqrt(len(Y)) + ds * pred.C[2, 2])
    np.testing.assert_allclose(C, pred.C, rtol=0.03, atol=0.03 * np.abs(pred.C).max())
    zero = type("S", (), {"kl": 0.0, "kr": 0.0})
    Y0 = sample_motion(X[:3], readings, robot, zero, np.random.default_rng(0))
    np.testing.assert_allclose(Y0, np.tile(pred.x, (3, 1)), atol=1e-12)


def test_likelihood_peaks_at_the_true_pose():
    m = StochasticMap()
    m.add(DiffDriveRobot(x=[0, 0, 0]))
    beacons = np.array([[3.0, 0.0], [0.0, 4.0], [-2.0, -2.0]])
    m.add_many([PointFeature(None, b) for b in beacons])
    true = np.array([0.5, 0.2, 0.4])
    obs = [PointFeature(None, PointFeature.predict(b, true)[0], 1e-4 * np.eye(2))
           for b in beacons]
    P = true + np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.02],
                         [3, 3, 1]])
    ll = log_likelihood(P, obs, m)
    assert np.argmax(ll) == 0
    # at the true pose: Σ log N(0; 0, C) = 3 (−log 2π − ½ log det C)
    assert ll[0] == pytest.approx(3 * (-math.log(2 * math.pi) - 0.5 * math.log(1e-8)))
    # far away every observation is clutter: the floor, not −∞
    c = -0.5 * 36 - math.log(2 * math.pi) - 0.5 * math.log(1e-8)
    assert ll[4] == pytest.approx(3 * c, rel=1e-6)
    assert log_likelihood(P, obs, m, clutter_distance=1e3)[4] < 3 * c - 1e3


# ------------------------------------------------------------------ runs
def test_pf_tracks_a_simulated_run_within_its_covariance(beacons):
    setup, truth = beacons
    res = run_localization(setup, setup.parent / "world.json", filter="pf",
                           options={"particles": 1000}, rng=np.random.default_rng(1))
    X, C = res.poses(), res.covariances()
    T = truth[:, 2:]
    rep = consistency.check_arrays(np.arange(1, len(X) + 1), X, C, T)
    # the errors are those of a consistent filter: mean NEES within a factor of the dof,
    # and at least 85 % of the steps inside the per-step 95 % bounds
    assert 0.3 * 3 < rep.mean_nees < 3 * 3, rep.summary()
    assert rep.fraction_inside >= 0.85, rep.summary()
    err = np.hypot(*(X[:, :2] - T[:, :2]).T)
    sd = np.sqrt(C[:, 0, 0] + C[:, 1, 1])
    assert np.all(err < 5 * sd + 1e-3)
    assert res.history_array().shape == (len(X), 13)


def test_pf_is_deterministic_for_a_seed(beacons):
    setup, _ = beacons
    kw = dict(filter="pf", steps=15, options={"particles": 300})
    a = run_localization(setup, setup.parent / "world.json", rng=np.random.default_rng(4), **kw)
    b = run_localization(setup, setup.parent / "world.json", rng=np.random.default_rng(4), **kw)
    c = run_localization(setup, setup.parent / "world.json", rng=np.random.default_rng(5), **kw)
    np.testing.assert_array_equal(a.history_array(), b.history_array())
    assert not np.array_equal(a.history_array(), c.history_array())


def _steps(setup, options, rng, kidnap_at=None, shift=(2.0, -1.0, 1.0)):
    exp = read_setup(setup)
    lm = localization_map(StochasticMap.load(setup.parent / "world.json"),
                          get_robot_class("robotdd").from_settings(exp.robot))
    step = _factory(exp, lm, compat=Compat(), rng=rng, **options)
    out = []
    for s in iter_steps(exp):
        if s.k == kidnap_at:          # the robot is carried away: the belief is now wrong
            ps = step.particles
            ps.X = ps.X + np.asarray(shift)
        out.append(step(lm, exp, s))
    return out


def _error(hist, truth):
    X = np.array([h.updated[0] for h in hist])
    return np.hypot(*(X[:, :2] - truth[:len(X), 2:4]).T)


@pytest.fixture(scope="module")
def asymmetric(tmp_path_factory):
    run = sim.simulate(asymmetric_world(), steps=90, seed=2)
    setup = sim.write_experiment(run, tmp_path_factory.mktemp("a9") / "exp", "sima9")
    return setup, sim.read_truth(setup.parent / "truth.csv")


def test_global_localization_from_a_uniform_prior(asymmetric):
    setup, truth = asymmetric
    hist = _steps(setup, {"particles": 1000, "global_localization": True},
                  np.random.default_rng(0))
    err = _error(hist, truth)
    assert err[0] > 0.5 or np.sqrt(np.trace(hist[0].predicted[1])) > 1.0  # it was lost
    assert np.all(err[20:] < 0.05), err[20:].max()


def test_kidnapped_robot_is_recovered_by_augmented_mcl(asymmetric):
    setup, truth = asymmetric
    hist = _steps(setup, {"particles": 1000, "augmented": True}, np.random.default_rng(1),
                  kidnap_at=30)
    err = _error(hist, truth)
    assert err[25:29].max() < 0.02                # tracking before
    assert err[30] > 1.0                          # lost
    assert sum(h.injected for h in hist[30:]) > 0
    assert np.all(err[-10:] < 0.05), err[-20:]    # found again
    plain = _steps(setup, {"particles": 1000, "augmented": False},
                   np.random.default_rng(1), kidnap_at=30)
    assert _error(plain, truth)[-10:].min() > 0.5  # without injection it stays lost


def test_settings_are_checked(beacons):
    from navbook.io import NavbookInputError

    setup, _ = beacons
    for bad in ({"particles": 1}, {"alpha_slow": 0.5, "alpha_fast": 0.1},
                {"min_ess": 2.0}, {"bounds": (1, 0, 0, 1)}):
        with pytest.raises(NavbookInputError):
            run_localization(setup, setup.parent / "world.json", filter="pf", steps=1,
                             options=bad)
    assert MclSettings().clutter == 6.0
    assert MclSettings(augmented=True).clutter == 1000.0
    assert MclSettings(global_localization=True).clutter == 1000.0


# ------------------------------------------------------------------ CLI and drawing
def test_cli_localize_every_filter_writes_the_same_columns(beacons, tmp_path, capsys):
    from navbook.cli import main

    setup, _ = beacons
    world = setup.parent / "world.json"
    heads = []
    for f in ("ekf", "ukf", "pf"):
        hist = tmp_path / f"{f}.csv"
        extra = ["--particles", "200", "--seed", "3", "--augmented",
                 "--plot", str(tmp_path / "pf.png")] if f == "pf" else []
        assert main(["localize", str(setup), "--map", str(world), "--filter", f,
                     "--steps", "12", "--history", str(hist), "--quiet", *extra]) == 0
        heads.append(hist.read_text().splitlines()[0])
        assert main(["consistency", str(hist), str(setup.parent / "truth.csv")]) == 0
    assert len(set(heads)) == 1
    assert (tmp_path / "pf.png").stat().st_size > 1000
    capsys.readouterr()
    assert main(["localize", str(setup), "--map", str(world), "--filter", "ukf",
                 "--particles", "10"]) != 0
    assert "--particles needs --filter pf" in capsys.readouterr().err


def test_draw_particles_returns_one_collection_per_step(beacons):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from navbook.plotting import draw_particles

    setup, _ = beacons
    res = run_localization(setup, setup.parent / "world.json", filter="pf", steps=6,
                           options={"particles": 100})
    ax = Figure().add_subplot()
    arts = draw_particles(res.history, ax=ax, n_show=3)
    assert len(arts) == 3
    assert arts[0].get_offsets().shape == (100, 2)
    assert draw_particles(res.history, ax=ax, steps=[2]) and len(ax.collections) == 4
