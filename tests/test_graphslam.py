"""Graph SLAM (navbook.graphslam): the factors' models and Jacobians, the solver, the
marginals, re-association and the result's files (issue 25, item 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numdiff import central_jacobian

from navbook import graphslam as gs
from navbook.features import ArLineFeature, PointFeature
from navbook.geometry import compound, diffangleunwrap, icompound
from navbook.map import StochasticMap
from navbook.slam import HISTORY_HEADER


@pytest.fixture(scope="module")
def beacons_run(tmp_path_factory):
    import navbook.sim as sim

    run = sim.simulate(sim.shipped_world("beacons"), steps=60, seed=4)
    return sim.write_experiment(run, tmp_path_factory.mktemp("gs") / "run")


@pytest.fixture(scope="module")
def rec(beacons_run):
    return gs.record_ekf(beacons_run, associate="labels")


@pytest.mark.parametrize("cls", [PointFeature, ArLineFeature])
def test_predict_batch_is_predict(cls) -> None:
    rng = np.random.default_rng(1)
    X_f = rng.uniform(-3, 3, (7, 2))
    X_r = np.column_stack([rng.uniform(-2, 2, (7, 2)), rng.uniform(0, 2 * np.pi, 7)])
    Z, Hr, Hm = gs.predict_batch(cls, X_f, X_r)
    for i in range(7):
        z, hr, hm = cls.predict(X_f[i], X_r[i])
        np.testing.assert_allclose(Z[i], z, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Hr[i], hr, rtol=0, atol=1e-13)
        np.testing.assert_allclose(Hm[i], hm, rtol=0, atol=1e-13)


def test_odometry_prediction_and_jacobians() -> None:
    rng = np.random.default_rng(2)
    a = np.array([1.0, -2.0, 2.5])
    b = np.array([1.7, -1.1, 3.1])
    h, Ja, Jb = gs._odometry_predict(a[None], b[None])
    ref = compound(icompound(a), b)
    assert diffangleunwrap(float(h[0, 2]), float(ref[2])) == pytest.approx(0, abs=1e-12)
    np.testing.assert_allclose(h[0, :2], ref[:2], atol=1e-12)
    fa = central_jacobian(lambda v: gs._odometry_predict(v[None], b[None])[0][0], a)
    fb = central_jacobian(lambda v: gs._odometry_predict(a[None], v[None])[0][0], b)
    np.testing.assert_allclose(Ja[0], fa, atol=1e-8)
    np.testing.assert_allclose(Jb[0], fb, atol=1e-8)
    assert rng is not None


def test_relative_motion_reproduces_predict_step(beacons_run) -> None:
    """``x ⊕ Δ`` and ``F C Fᵀ + J2⊕(x) C_Δ J2⊕(x)ᵀ`` are what the EKF's prediction gives."""
    from navbook import io
    from navbook.geometry import j2comp
    from navbook.robots import odometry_readings, odometry_sensor
    from navbook.slam import initial_map, resolve_experiment

    exp = resolve_experiment(beacons_run)
    sid = odometry_sensor(exp)
    robot = initial_map(exp).robot
    robot = robot.copy(x=[1.0, 2.0, 5.9], C=np.diag([1e-4, 2e-4, 3e-5]))
    for step in io.iter_steps(exp, steps=15):
        rd = odometry_readings(step, sid)
        pred, F, _ = robot.predict_step(rd, exp.sensors[sid])
        d, Cd = gs.relative_motion(robot, rd, exp.sensors[sid])
        x = compound(robot.x, d)
        np.testing.assert_allclose(x[:2], pred.x[:2], atol=1e-12)
        assert diffangleunwrap(float(x[2]), float(pred.x[2])) == pytest.approx(0, abs=1e-12)
        J = j2comp(robot.x)
        np.testing.assert_allclose(F @ robot.C @ F.T + J @ Cd @ J.T, pred.C, atol=1e-15)
        robot = pred


def test_jacobian_matches_finite_differences(rec) -> None:
    g = rec.graph
    x = gs.initial_values(rec) + 1e-3 * np.random.default_rng(3).standard_normal(g.size)
    r, J = gs.linearize(g, x)
    Jn = central_jacobian(lambda v: gs.linearize(g, v)[0], x, h=1e-6)
    np.testing.assert_allclose(J.toarray(), Jn, atol=2e-5 * max(1.0, np.abs(Jn).max()))


def test_gauss_newton_and_lm_reach_one_optimum(rec) -> None:
    g = rec.graph
    x_lm, i_lm = gs.optimize(g, gs.initial_values(rec, "odometry"), method="lm", tol=1e-12)
    x_gn, i_gn = gs.optimize(g, gs.initial_values(rec), method="gn", tol=1e-12)
    assert i_lm.converged and i_gn.converged
    d = x_lm - x_gn
    d[2:3 * g.n_poses:3] = (d[2:3 * g.n_poses:3] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d).max() < 1e-7
    # at the optimum the Gauss-Newton step H^-1 J^T r vanishes (the gradient, in the
    # state's units), and LM's cost went down monotonically
    r, J = gs.linearize(g, x_gn)
    step = np.linalg.solve((J.T @ J).toarray(), J.T @ r)
    assert np.abs(step).max() < 1e-9
    assert all(b <= a * (1 + 1e-12) for a, b in zip(i_lm.costs, i_lm.costs[1:], strict=False))


def test_marginals_are_blocks_of_the_inverse(rec) -> None:
    g = rec.graph
    x, _ = gs.optimize(g, gs.initial_values(rec), tol=1e-12)
    Hd = gs.information(g, x).toarray()
    Cd = np.linalg.inv(Hd)
    mg = gs.marginals(g, x, poses=[0, 5, g.n_poses - 1], features=[0, 1],
                      joint=[3, 4, 3 * g.n_poses], chunk=4)
    for t, k in enumerate([0, 5, g.n_poses - 1]):
        np.testing.assert_allclose(mg["poses"][t], Cd[3 * k:3 * k + 3, 3 * k:3 * k + 3],
                                   rtol=1e-7, atol=1e-14)
    for t, j in enumerate([0, 1]):
        s = g.feature_slice(j)
        np.testing.assert_allclose(mg["features"][t], Cd[s, s], rtol=1e-7, atol=1e-14)
    ix = [3, 4, 3 * g.n_poses]
    np.testing.assert_allclose(mg["joint"], Cd[np.ix_(ix, ix)], rtol=1e-7, atol=1e-14)
    assert np.linalg.eigvalsh(mg["joint"]).min() > 0


def test_reassociation_keeps_the_labels_association(rec) -> None:
    """On the optimum of the known association, nearest neighbour finds the same pairs."""
    g = rec.graph
    x, _ = gs.optimize(g, gs.initial_values(rec), tol=1e-12)
    g2, changed = gs.reassociate(g, x, alpha=0.9999)
    old = {(p, i): j for p, lst in g.pairings().items() for i, j in lst}
    new = {(p, i): j for p, lst in g2.pairings().items() for i, j in lst}
    agree = sum(new.get(k) == j for k, j in old.items())
    assert agree >= 0.95 * len(old)
    assert changed == len(set(old.items()) ^ set(new.items()))


def test_run_writes_the_ekf_files(beacons_run, tmp_path) -> None:
    import navbook.sim as sim

    res = gs.run_graph_slam(beacons_run, associate="labels", reassociate_rounds=2)
    assert isinstance(res, gs.GraphSlamResult) and res.method == "graph"
    assert "graph SLAM" in res.summary()
    p = tmp_path / "h.csv"
    res.write_history_csv(p)
    assert p.read_text().splitlines()[0] == ",".join(HISTORY_HEADER)
    H = res.history_array()
    assert H.shape == (60, 13)
    res.map.save(tmp_path / "m.json")
    m2 = StochasticMap.load(tmp_path / "m.json")
    np.testing.assert_array_equal(m2.x, res.map.x)
    assert [e.id for e in m2] == [e.id for e in res.ekf.map]
    # the smoothed trajectory is close to the truth (labels association, simulated)
    truth = sim.read_truth(beacons_run.parent / "truth.csv")
    err = np.hypot(H[:, 4] - truth[:, 2], H[:, 5] - truth[:, 3])
    sig = np.sqrt(H[:, 7] + H[:, 10])
    assert np.all(err < 5 * sig + 1e-3)
    # covariances are symmetric PSD
    np.testing.assert_allclose(res.map.C, res.map.C.T, atol=0)
    assert np.linalg.eigvalsh(res.map.C).min() > 0


def test_line_factors_on_the_corridor(tmp_path) -> None:
    import navbook.sim as sim

    run = sim.simulate(sim.shipped_world("corridor"), steps=40, seed=1)
    setup = sim.write_experiment(run, tmp_path / "run")
    rec = gs.record_ekf(setup)
    g = rec.graph
    assert any(b.cls is ArLineFeature for b in g.blocks)
    x = gs.initial_values(rec) + 1e-3 * np.random.default_rng(4).standard_normal(g.size)
    r, J = gs.linearize(g, x)
    Jn = central_jacobian(lambda v: gs.linearize(g, v)[0], x, h=1e-6)
    np.testing.assert_allclose(J.toarray(), Jn, atol=2e-5 * max(1.0, np.abs(Jn).max()))
    x1, info = gs.optimize(g, gs.initial_values(rec))
    assert info.converged and info.cost <= info.costs[0]
    assert math.isfinite(info.cost)


def test_labels_front_end_is_the_ekf_with_labels(beacons_run, rec) -> None:
    """The filter-free front end builds the same factors as the EKF run with labels, so
    both reach one optimum (from dead reckoning and from the EKF's estimate)."""
    lab = gs.record_labels(beacons_run)
    assert lab.graph.n_factors == rec.graph.n_factors
    x_a, _ = gs.optimize(lab.graph, gs.initial_values(lab, "odometry"), tol=1e-12)
    x_b, _ = gs.optimize(rec.graph, gs.initial_values(rec), tol=1e-12)
    P_a = x_a[:3 * lab.graph.n_poses].reshape(-1, 3)
    P_b = x_b[:3 * rec.graph.n_poses].reshape(-1, 3)
    np.testing.assert_allclose(P_a[:, :2], P_b[:, :2], atol=1e-8)
    assert np.abs(np.asarray(diffangleunwrap(P_a[:, 2], P_b[:, 2]))).max() < 1e-8
    res = gs.run_graph_slam(beacons_run, front_end="labels", covariances="map")
    assert sorted(e.id for e in res.map) == sorted(lab.graph.feature_ids)
