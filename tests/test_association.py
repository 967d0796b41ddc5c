"""JCBB (navbook.association): joint NIS against slam.innovation, the search against a
brute-force enumeration of all hypotheses, the ambiguous case NNSF drops, and the
association registered for run_slam and the CLI."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import navbook.association as asc
import navbook.sim as sim
from navbook.features import PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import innovation, match_nnsf, predict_measurements, run_slam
from navbook.stats import chi2inv


def _scene(rng, n_feat=5, n_obs=4, spread=1.0, noise=0.05):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0.2], np.diag([0.01, 0.01, 0.002]), 0.05, 0.05,
                         0.4, 0, 0))
    P = rng.uniform(-spread, spread, size=(n_feat, 2)) + [3, 0]
    for p in P:
        m.add(PointFeature(None, p, 0.01 * np.eye(2)))
    pred = predict_measurements(m)
    obs = []
    for j in rng.permutation(n_feat)[:n_obs]:
        z = pred.feature(j).z + noise * rng.standard_normal(2)
        obs.append(PointFeature(None, z, noise ** 2 * np.eye(2)))
    return m, pred, obs


def test_joint_nis_is_the_update_innovation(rng):
    m, pred, obs = _scene(rng)
    nn = match_nnsf(pred, obs, 0.999)
    pairs = [(p.observation, p.feature) for p in nn.pairings] or [(0, 0)]
    from navbook.slam import Pairing
    pairings = [Pairing(i, j, pred.ids[j], 0.0) for i, j in pairs]
    ref = innovation(m, pred, obs, pairings)
    v, dof = asc.joint_nis(m, pred, obs, pairs)
    assert dof == ref.dof
    assert v == pytest.approx(ref.nis(), rel=1e-9)


def _brute(m, pred, obs, cand, alpha):
    """Independent: every hypothesis whose prefixes (in observation order) are jointly
    compatible; the most pairings, then the smallest joint NIS."""
    n_obs, n_f = cand.shape
    best, best_v = [], np.inf
    choices = [[None] + [j for j in range(n_f) if cand[i, j]] for i in range(n_obs)]
    for hyp in itertools.product(*choices):
        js = [j for j in hyp if j is not None]
        if len(set(js)) != len(js):
            continue
        pairs = [(i, j) for i, j in enumerate(hyp) if j is not None]
        ok = True
        for k in range(1, len(pairs) + 1):
            v, dof = asc.joint_nis(m, pred, obs, pairs[:k])
            if not v < chi2inv(alpha, dof):
                ok = False
                break
        if not ok:
            continue
        v = asc.joint_nis(m, pred, obs, pairs)[0] if pairs else 0.0
        if len(pairs) > len(best) or (len(pairs) == len(best) and pairs and v < best_v):
            best, best_v = pairs, v
    return best, best_v


@pytest.mark.parametrize("seed", range(8))
def test_jcbb_finds_the_best_hypothesis(seed):
    rng = np.random.default_rng(seed)
    m, pred, obs = _scene(rng, n_feat=5, n_obs=4, spread=0.4, noise=0.1)
    nn = match_nnsf(pred, obs, 0.99)
    res = asc.jcbb(m, pred, obs, nn.candidates, 0.99)
    best, best_v = _brute(m, pred, obs, nn.candidates, 0.99)
    assert res.complete
    assert len(res.pairs) == len(best)
    if best:
        assert res.nis == pytest.approx(best_v, rel=1e-9)


def test_jcbb_pairs_what_nnsf_drops():
    """Two close features, each observation a candidate of both: NNSF drops both;
    the joint test (the shared robot error) pairs them right."""
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.diag([0.04, 0.04, 1e-6]), 0.05, 0.05, 0.4,
                         0, 0))
    a = m.add(PointFeature(None, [3, 0], 1e-6 * np.eye(2)))
    b = m.add(PointFeature(None, [3, 0.3], 1e-6 * np.eye(2)))
    pred = predict_measurements(m)
    shift = np.array([0.0, -0.25])                  # the robot is off by 0.25 m in y
    obs = [PointFeature(None, pred.feature(j).z + shift, 1e-4 * np.eye(2)) for j in (0, 1)]
    nn = match_nnsf(pred, obs, 0.999)
    assert nn.pairings == [] and nn.ambiguous == [0, 1]
    out = asc.match_jcbb(m, pred, obs, None, 0.999)
    assert [(p.observation, p.feature_id) for p in out.pairings] == [(0, a), (1, b)]
    assert out.new == [] and out.ambiguous == []


def test_node_budget_bounds_the_search():
    rng = np.random.default_rng(3)
    m, pred, obs = _scene(rng, n_feat=12, n_obs=10, spread=0.3, noise=0.1)
    nn = match_nnsf(pred, obs, 0.999)
    res = asc.jcbb(m, pred, obs, nn.candidates, 0.999, max_nodes=50)
    assert res.nodes <= 50 and not res.complete
    assert res.pairs == sorted(res.pairs)
    if res.pairs:
        v, dof = asc.joint_nis(m, pred, obs, res.pairs)
        assert v < chi2inv(0.999, dof)


def test_run_slam_jcbb(tmp_path):
    run = sim.simulate(sim.shipped_world("beacons"), steps=30, seed=4)
    setup = sim.write_experiment(run, tmp_path / "e", "simb")
    res = run_slam(setup, associate="jcbb")
    assert res.n_pairings > 0
    with pytest.raises(Exception, match="jcbbnodes"):
        import navbook.io as nio
        exp = nio.read_setup(setup).with_overrides({"jcbbnodes": 0}, allow_new=True)
        run_slam(exp, associate="jcbb", steps=2)


def test_jcbb_on_the_ambiguous_step_of_sjursflat(data_dir):
    """Step 24 of sjursflat-lines (the data-association chapter's ambiguous step): NNSF
    drops observations 2 and 3 (both candidates of map line 1); JCBB pairs the one that
    is jointly compatible with the smaller joint NIS, observation 3."""
    import navbook.datasets
    import navbook.io as nio
    from navbook.slam import observe, robot_displacement

    exp = navbook.datasets.load("sjursflat-lines")
    m = run_slam(exp, steps=23).map.copy()
    step = nio.read_steps(exp, start=24, steps=1)[0]
    robot, F, _ = m.robot.predict(step.sensors[1], exp.sensors[1].kl, exp.sensors[1].kr)
    robot_displacement(m, robot, F)
    local = observe(exp, step)
    pred = predict_measurements(m)
    nn = match_nnsf(pred, local, exp.params.alpha)
    assert nn.ambiguous == [2, 3]
    out = asc.match_jcbb(m, pred, local, step, exp.params.alpha)
    assert [(p.observation, p.feature_id) for p in out.pairings] == [(0, 3), (1, 2), (3, 1)]
    assert out.ambiguous == [2]
    v2 = asc.joint_nis(m, pred, local, [(0, pred.ids.index(3)), (1, pred.ids.index(2)),
                                        (2, pred.ids.index(1))])[0]
    v3 = asc.joint_nis(m, pred, local, [(p.observation, p.feature) for p in out.pairings])[0]
    assert v3 < v2
