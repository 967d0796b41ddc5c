"""Feature management (navbook.management), StochasticMap.remove and the slam_step hooks:
merging against an independent conditioning of the Gaussian, tentative features, the
wider gate for new features, setup keys, and a simulated run that keeps one map feature
per world feature."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import navbook.management as mg
import navbook.sim as sim
from navbook.features import ArLineFeature, PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import Matching, Pairing, run_slam
from navbook.stats import chi2inv


def _random_map(rng, n_points=3, n_lines=2):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0.5, -0.2, 0.3], 1e-3 * np.eye(3), 0.05, 0.05, 0.4, 0, 0))
    for _ in range(n_points):
        m.add(PointFeature(None, rng.normal(size=2), np.eye(2)))
    for _ in range(n_lines):
        m.add(ArLineFeature(None, [rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 3)],
                            np.eye(2)))
    n = m.size
    A = rng.normal(size=(n, n))
    C = A @ A.T / n + 0.1 * np.eye(n)
    m.set_state(m.x, C)
    return m


def test_remove_is_marginalisation(rng):
    m = _random_map(rng)
    x0, C0 = m.state()
    ids = m.ids
    m.remove([ids[2], ids[4]])
    keep = np.r_[0:3, 3:5, 7:9, 11:13]
    assert m.ids == [ids[0], ids[1], ids[3], ids[5]]
    np.testing.assert_array_equal(m.x, x0[keep])
    np.testing.assert_array_equal(m.C, C0[np.ix_(keep, keep)])
    assert [e.slice.start for e in m] == [3, 5, 7]
    assert m.groups()[PointFeature][1].tolist() == [[3, 4], [5, 6]]
    with pytest.raises(KeyError):
        m.remove([999])
    with pytest.raises(ValueError):
        m.remove([ids[0]])              # the robot
    with pytest.raises(ValueError):
        m.remove([ids[1], ids[1]])
    m.add(PointFeature(None, [1, 2], np.eye(2)))   # the buffers still work
    assert m.size == 11 and m.C.shape == (11, 11)


def _conditioned(x, C, a, b, delta):
    """Independent: the Gaussian (x, C) conditioned on x_a − x_b = 0 (dense, pinv)."""
    n = x.size
    H = np.zeros((a.stop - a.start, n))
    H[:, a] = np.eye(a.stop - a.start)
    H[:, b] -= np.eye(a.stop - a.start)
    S = H @ C @ H.T
    K = C @ H.T @ np.linalg.inv(S)
    return x - K @ delta, C - K @ S @ K.T


@pytest.mark.parametrize("kind", ["point", "line"])
def test_merge_equals_conditioning(rng, kind):
    m = _random_map(rng)
    feats = [e for e in m if e.kind == ("point" if kind == "point" else "arline")]
    a, b = feats[0], feats[1]
    if kind == "line":   # the same line across the 2π seam
        m.x[a.slice] = [0.01, 2.0]
        m.x[b.slice] = [2 * math.pi - 0.02, 2.1]
    x, C = m.state()
    delta = np.asarray(a.cls.innovation(x[a.slice], x[b.slice]))
    xe, Ce = _conditioned(x, C, a.slice, b.slice, delta)
    S = C[a.slice, a.slice] + C[b.slice, b.slice] - C[a.slice, b.slice] - C[b.slice, a.slice]
    d2 = mg.merge_features(m, a.id, b.id)
    assert d2 == pytest.approx(float(delta @ np.linalg.solve(S, delta)), rel=1e-10)
    keep = np.r_[0:b.slice.start, b.slice.stop:x.size]
    np.testing.assert_allclose(m.x, xe[keep], atol=1e-10)
    np.testing.assert_allclose(m.C, Ce[np.ix_(keep, keep)], atol=1e-10)
    assert np.array_equal(m.C, m.C.T)
    assert np.linalg.eigvalsh(m.C).min() > -1e-10
    assert b.id not in m and a.id in m
    # after the fusion the removed copy carried no information beyond the kept one
    np.testing.assert_allclose(Ce[b.slice, b.slice], Ce[a.slice, a.slice], atol=1e-10)


def test_merge_fuses_line_segments():
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], 1e-3 * np.eye(3), 0.05, 0.05, 0.4, 0, 0))
    a = m.add(ArLineFeature(None, [0.0, 1.0], 1e-2 * np.eye(2),
                            endpoints=[[[1, -1], [1, 0]]]))
    b = m.add(ArLineFeature(None, [0.01, 1.01], 1e-2 * np.eye(2),
                            endpoints=[[[1, -0.5], [1, 2]]]))
    mg.merge_features(m, a, b)
    seg = m.entity(a).extras["endpoints"]
    assert seg.shape == (1, 2, 2)
    assert seg[0, :, 1].min() == -1 and seg[0, :, 1].max() == 2


def test_feature_distance_and_candidates(rng):
    m = _random_map(rng, n_points=4, n_lines=0)
    ids = [e.id for e in m]
    m.x[m.entity(ids[1]).slice] = m.x[m.entity(ids[0]).slice] + 0.01
    d = mg.feature_distance(m, ids[0], ids[1])
    e0, e1 = m.entity(ids[0]), m.entity(ids[1])
    C = m.C
    S = (C[e0.slice, e0.slice] + C[e1.slice, e1.slice] - C[e0.slice, e1.slice]
         - C[e1.slice, e0.slice])
    nu = m.x[e0.slice] - m.x[e1.slice]
    assert d == pytest.approx(float(nu @ np.linalg.solve(S, nu)))
    cands = mg.merge_candidates(m, 0.999)
    brute = sorted((mg.feature_distance(m, a, b), a, b) for i, a in enumerate(ids)
                   for b in ids[i + 1:] if mg.feature_distance(m, a, b) < chi2inv(0.999, 2))
    assert [(a, b) for _, a, b in cands] == [(a, b) for _, a, b in brute]
    assert (ids[0], ids[1]) in [(a, b) for _, a, b in cands]


def _step(k):
    return SimpleNamespace(k=k, sensors={})


def test_tentative_features_confirmed_or_dropped():
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], 1e-3 * np.eye(3), 0.05, 0.05, 0.4, 0, 0))
    a = m.add(PointFeature(None, [1, 0], np.eye(2)))
    b = m.add(PointFeature(None, [5, 5], np.eye(2)))
    fm = mg.FeatureManager(mg.ManageOptions(confirm=2, window=3))
    empty = Matching([], [], [], None, None)
    fm.on_step_end(m, _step(1), [], empty, [a, b])
    seen_a = Matching([Pairing(0, 0, a, 0.1)], [], [], None, None)
    fm.on_step_end(m, _step(2), [], seen_a, [])
    assert a not in fm.tentative and a in m          # confirmed after 2 sightings
    out = fm.on_step_end(m, _step(3), [], empty, [])
    assert out == {"removed": [b]} and b not in m and a in m


def test_wider_gate_holds_back_near_observations():
    obs = [PointFeature(None, [0, 0], np.eye(2)), PointFeature(None, [9, 9], np.eye(2))]
    D = np.array([[chi2inv(0.999, 2) + 1.0], [1e6]])
    matching = Matching([], [0, 1], [], D, D < chi2inv(0.999, 2))
    fm = mg.FeatureManager(mg.ManageOptions(newalpha=0.99999), alpha=0.999)
    out = fm.on_matching(None, None, obs, matching, _step(1))
    assert out.new == [1] and out.ambiguous == [0]
    with pytest.raises(ValueError, match="exceed"):
        mg.FeatureManager(mg.ManageOptions(newalpha=0.99), alpha=0.999)


def test_options_checked():
    with pytest.raises(ValueError, match="window"):
        mg.ManageOptions(confirm=3, window=2).check()
    with pytest.raises(ValueError, match="mergealpha"):
        mg.ManageOptions(mergealpha=1.5).check()


@pytest.fixture(scope="module")
def beacons_run(tmp_path_factory):
    run = sim.simulate(sim.shipped_world("beacons"), steps=150, seed=0)
    return sim.write_experiment(run, tmp_path_factory.mktemp("mg") / "exp", "simb")


def _duplicates(res, setup):
    world = StochasticMap.load(setup.parent / "world.json")
    owner = sim.world_features_of(res.map, world)
    vals = [v for v in owner.values() if v is not None]
    return len(vals) - len(set(vals))


def test_managed_run_keeps_one_feature_per_world_feature(beacons_run):
    plain = run_slam(beacons_run)
    managed = run_slam(beacons_run, manage=True)
    assert _duplicates(plain, beacons_run) > 0           # seed 0: the 4σ step at step 14
    assert _duplicates(managed, beacons_run) == 0
    assert managed.n_pairings > plain.n_pairings
    assert any(s.managed for s in managed.history)
    assert all(s.managed is None for s in plain.history)


def test_setup_keys_turn_management_on(beacons_run):
    import navbook.io as nio

    exp = nio.read_setup(beacons_run).with_overrides({"manage": 1, "confirm": 0},
                                                     allow_new=True)
    res = run_slam(exp, steps=40)
    ref = run_slam(beacons_run, steps=40, manage={"confirm": 0})
    np.testing.assert_array_equal(res.map.x, ref.map.x)
    off = run_slam(exp, steps=40, manage=False)
    np.testing.assert_array_equal(off.map.x, run_slam(beacons_run, steps=40).map.x)
    bad = nio.read_setup(beacons_run).with_overrides({"manage": 1, "mergealpha": 2},
                                                     allow_new=True)
    with pytest.raises(nio.SetupFileError, match="mergealpha"):
        run_slam(bad, steps=2)
    with pytest.raises(ValueError, match="unknown option"):
        run_slam(beacons_run, steps=2, manage={"confirmm": 3})
