"""navbook's graph SLAM against GTSAM on the same factor graph (issue 25, item 2).

The factor graph navbook records (:func:`navbook.graphslam.record_ekf`: prior, one
odometry factor per step with its Chong–Kleeman covariance, one observation factor per
pairing) is rebuilt in GTSAM with ``CustomFactor``s over vector keys. Their errors are
written here afresh from GTSAM's own geometry (``Pose2.between``, ``Pose2.transformTo``)
and plain formulas, not from navbook's code; the noise models are
``noiseModel.Gaussian.Covariance`` of the same covariances. GTSAM's Levenberg–Marquardt
and navbook's must then reach the same optimum (≤ 1e-6) and the same marginals.

GTSAM's ``CustomFactor`` error function returns ``e`` and fills ``∂e/∂x``; navbook's
``e`` is *observed − predicted*, so its Jacobians are ``−H``. Vector values retract by
addition, so the two problems are the same function of the same unknowns.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest

from navbook import graphslam as gs
from navbook.features import ArLineFeature, PointFeature

gtsam = pytest.importorskip("gtsam")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _prior_error(x0, this, values, H):
    x = values.atVector(this.keys()[0])
    e = np.array([x0[0] - x[0], x0[1] - x[1], _wrap(x0[2] - x[2])])
    if H is not None:
        H[0] = -np.eye(3)
    return e


def _odometry_error(delta, this, values, H):
    a = values.atVector(this.keys()[0])
    b = values.atVector(this.keys()[1])
    rel = gtsam.Pose2(*a).between(gtsam.Pose2(*b))          # ⊖a ⊕ b, θ wrapped
    e = np.array([delta[0] - rel.x(), delta[1] - rel.y(), _wrap(delta[2] - rel.theta())])
    if H is not None:
        c, s = math.cos(a[2]), math.sin(a[2])
        dx, dy = b[0] - a[0], b[1] - a[1]
        ux, uy = c * dx + s * dy, -s * dx + c * dy
        H[0] = -np.array([[-c, -s, uy], [s, -c, -ux], [0.0, 0.0, -1.0]])
        H[1] = -np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return e


def _point_error(z, this, values, H):
    xr = values.atVector(this.keys()[0])
    p = values.atVector(this.keys()[1])
    q = gtsam.Pose2(*xr).transformTo(gtsam.Point2(p[0], p[1]))
    e = np.asarray(z, dtype=float) - np.asarray(q, dtype=float).ravel()
    if H is not None:
        c, s = math.cos(xr[2]), math.sin(xr[2])
        H[0] = -np.array([[-c, -s, q[1]], [s, -c, -q[0]]])
        H[1] = -np.array([[c, s], [-s, c]])
    return e


def _line_error(z, this, values, H):
    xr = values.atVector(this.keys()[0])
    a, r = values.atVector(this.keys()[1])
    ca, sa = math.cos(a), math.sin(a)
    pred_r = r - xr[0] * ca - xr[1] * sa
    e = np.array([_wrap(z[0] - (a - xr[2])), z[1] - pred_r])
    if H is not None:
        H[0] = -np.array([[0.0, 0.0, -1.0], [-ca, -sa, 0.0]])
        H[1] = -np.array([[1.0, 0.0], [xr[0] * sa - xr[1] * ca, 1.0]])
    return e


def gtsam_solve(rec: gs.EkfRecord, x0: np.ndarray):
    """Build ``rec.graph`` in GTSAM, optimise from ``x0``; (optimum, last pose's marginal)."""
    g = rec.graph
    P, F = g.n_poses, len(g.feature_ids)
    fg = gtsam.NonlinearFactorGraph()
    noise = gtsam.noiseModel.Gaussian.Covariance
    fg.add(gtsam.CustomFactor(noise(g.prior[1]), [0], partial(_prior_error, g.prior[0])))
    for k in range(1, P):
        fg.add(gtsam.CustomFactor(noise(g.delta_C[k - 1]), [k - 1, k],
                                  partial(_odometry_error, g.delta[k - 1])))
    for b in g.blocks:
        fn = {PointFeature: _point_error, ArLineFeature: _line_error}[b.cls]
        for t in range(len(b)):
            fg.add(gtsam.CustomFactor(noise(b.C[t]), [int(b.pose[t]), P + int(b.feature[t])],
                                      partial(fn, b.z[t].copy())))
    init = gtsam.Values()
    for k in range(P):
        init.insert(k, x0[3 * k:3 * k + 3].copy())
    for j in range(F):
        init.insert(P + j, x0[g.feature_slice(j)].copy())
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(200)
    params.setRelativeErrorTol(1e-15)
    params.setAbsoluteErrorTol(1e-15)
    params.setErrorTol(0.0)
    opt = gtsam.LevenbergMarquardtOptimizer(fg, init, params).optimize()
    x = np.zeros(g.size)
    for k in range(P):
        x[3 * k:3 * k + 3] = opt.atVector(k)
    for j in range(F):
        x[g.feature_slice(j)] = opt.atVector(P + j)
    cov_last = gtsam.Marginals(fg, opt).marginalCovariance(P - 1)
    return x, fg.error(opt), cov_last


def _state_diff(g: gs.FactorGraph, a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    ang = list(range(2, 3 * g.n_poses, 3))
    ang += [g.feature_slice(j).start for j, c in enumerate(g.feature_classes)
            if issubclass(c, ArLineFeature)]
    d[ang] = (d[ang] + math.pi) % (2 * math.pi) - math.pi
    return float(np.abs(d).max())


def _compare(rec: gs.EkfRecord) -> None:
    g = rec.graph
    x0 = gs.initial_values(rec)
    x_nb, info = gs.optimize(g, x0, method="lm", tol=1e-12)
    assert info.converged
    x_gt, err_gt, C_gt = gtsam_solve(rec, x0)
    assert _state_diff(g, x_nb, x_gt) <= 1e-6
    assert info.cost == pytest.approx(err_gt, rel=1e-9)
    C_nb = gs.marginals(g, x_nb, poses=[g.n_poses - 1], features=[])["poses"][0]
    np.testing.assert_allclose(C_nb, C_gt, rtol=1e-6, atol=1e-12)
    # Gauss-Newton reaches the same optimum
    x_gn, _ = gs.optimize(g, x0, method="gn", tol=1e-12)
    assert _state_diff(g, x_gn, x_gt) <= 1e-6


def test_simulated_beacons_labels(tmp_path) -> None:
    import navbook.sim as sim

    run = sim.simulate(sim.shipped_world("beacons"), steps=120, seed=5)
    setup = sim.write_experiment(run, tmp_path / "run")
    rec = gs.record_ekf(setup, associate="labels")
    assert any(b.cls is PointFeature for b in rec.graph.blocks)
    _compare(rec)


def test_simulated_corridor_lines(tmp_path) -> None:
    import navbook.sim as sim

    run = sim.simulate(sim.shipped_world("corridor"), steps=80, seed=2)
    setup = sim.write_experiment(run, tmp_path / "run")
    rec = gs.record_ekf(setup)
    assert any(b.cls is ArLineFeature for b in rec.graph.blocks)
    _compare(rec)


def test_real_sjursflat_beacons(data_dir) -> None:
    rec = gs.record_ekf("sjursflat-beacons")       # pairings from the EKF's NNSF run
    assert rec.graph.n_poses > 200
    _compare(rec)


def test_real_bakery3_lines(data_dir) -> None:
    rec = gs.record_ekf("bakery3")
    _compare(rec)
