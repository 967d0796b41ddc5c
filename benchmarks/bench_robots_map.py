"""Odometry prediction and stochastic-map operations (navbook.robots, navbook.map).

The SLAM loop runs ~300 steps of ~100 encoder readings and, for big maps, ~1000
landmarks (state size ~2000); its EKF step should stay under 50 ms there. Rows:

- ``robot.predict`` for one step of 100 readings (default and compat mode), and of 82
  and 44 readings, the average steps of sjursflat and bakery;
- growing a map to 1000 point features one ``add`` at a time (with cross-covariances,
  as the SLAM loop does) and with one ``add_many``;
- per-step pieces at 1000 landmarks: the robot-feature cross-covariance propagation
  ``C_Rf <- F C_Rf`` on the live view, ``predict_many`` of all features, and a stacked
  EKF covariance update with 20 point observations on the live (non-contiguous) view.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks import row, timeit
from navbook.features import PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot


def _readings(n: int, rng: np.random.Generator) -> np.ndarray:
    inc = rng.normal(0.05, 0.05, size=(n - 1, 2))
    return np.vstack([[0.0, 0.0], np.cumsum(inc, axis=0)])


def _big_map(m_feat: int, rng: np.random.Generator) -> StochasticMap:
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0.1], 1e-4 * np.eye(3)))
    X = rng.uniform(-20, 20, size=(m_feat, 2))
    feats = [PointFeature(None, X[k], 0.01 * np.eye(2)) for k in range(m_feat)]
    m.add_many(feats, cross=np.full((2 * m_feat, 3), 1e-6))
    return m


def run() -> list[dict]:
    rng = np.random.default_rng(1)
    out = []
    r = DiffDriveRobot("r", [0, 0, 0], 1e-4 * np.eye(3), 0.038, 0.038, 0.396)
    enc = _readings(100, rng)
    for compat in (False, True):
        t = timeit(lambda c=compat: r.predict(enc, 1e-5, 1e-5, compat=c), repeat=20)
        out.append(row(f"robot.predict, 100 readings{' (compat)' if compat else ''}",
                       t * 1e3, "ms", 2.0, "per SLAM step"))
    for k, where in ((82, "sjursflat"), (44, "bakery")):  # the datasets' readings per step
        t = timeit(lambda k=k: r.predict(enc[:k], 1e-5, 1e-5, compat=True), repeat=20)
        out.append(row(f"robot.predict, {k} readings (compat)", t * 1e3, "ms", 2.0,
                       f"a {where} step"))

    X = rng.uniform(-20, 20, size=(1000, 2))
    feats = [PointFeature(None, X[k], 0.01 * np.eye(2)) for k in range(1000)]

    def one_by_one():
        m = StochasticMap()
        m.add(DiffDriveRobot("r", [0, 0, 0.1], 1e-4 * np.eye(3)))
        G_r = np.ones((2, 3)) * 1e-3
        for f in feats:
            m.add(f, cross=G_r @ m.C[0:3, :], id=m.next_id())

    def many():
        m = StochasticMap()
        m.add(DiffDriveRobot("r", [0, 0, 0.1], 1e-4 * np.eye(3)))
        m.add_many(feats, cross=np.full((2000, 3), 1e-6))

    out.append(row("map: 1000 x add (with cross-cov)", timeit(one_by_one) * 1e3, "ms", 500.0,
                   "whole growth; amortised buffer"))
    out.append(row("map: add_many of 1000 features", timeit(many) * 1e3, "ms", 100.0))

    m = _big_map(1000, rng)
    F = np.array([[1, 0, 0.01], [0, 1, 0.02], [0, 0, 1.0]])

    def cross_prop():
        C = m.C
        C[0:3, 3:] = F @ C[0:3, 3:]
        C[3:, 0:3] = C[0:3, 3:].T

    out.append(row("map 1000 lm: C_Rf <- F C_Rf", timeit(cross_prop, 10) * 1e3, "ms", 5.0))
    ids, idx = m.groups()[PointFeature]
    out.append(row("map 1000 lm: groups + predict_many",
                   timeit(lambda: PointFeature.predict_many(m.x[m.groups()[PointFeature][1]],
                                                            m.x[:3]), 10) * 1e3,
                   "ms", 10.0))

    # a map grown one add at a time, so that C is a strided view of a larger buffer
    g = StochasticMap()
    g.add(DiffDriveRobot("r", [0, 0, 0.1], 1e-2 * np.eye(3)))
    for f in feats:
        g.add(f, cross=1e-3 * np.ones((2, 3)) @ g.C[0:3, :], id=g.next_id())
    n, k = g.size, 20
    H = np.zeros((2 * k, n))
    H[:, 0:3] = rng.normal(size=(2 * k, 3))
    for j in range(k):
        H[2 * j:2 * j + 2, 3 + 2 * j * 40:5 + 2 * j * 40] = np.eye(2)
    C0 = g.C.copy()
    best = float("inf")
    for _ in range(5):
        g.C[...] = C0  # every repetition updates the same covariance
        t0 = time.perf_counter()
        C = g.C
        HC = H @ C
        S = HC @ H.T + 0.01 * np.eye(2 * k)
        K = np.linalg.solve(S, HC).T
        C -= K @ HC
        best = min(best, time.perf_counter() - t0)
    out.append(row("map 1000 lm: EKF cov update, 20 obs", best * 1e3, "ms", 50.0,
                   f"live strided view (capacity {g.capacity})"))
    return out
