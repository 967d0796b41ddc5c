"""Checks of exercise 4: beacon clustering (oracle: navbook.extraction.extract_beacons_xy)."""

from __future__ import annotations

import numpy as np

from navbook.extraction import extract_beacons_xy
from navbook.geometry import compound
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    _short,
    as_array,
    as_tuple,
    assert_close,
    call,
    fail,
    fmt,
    random_cov,
)

EXERCISE = Exercise(
    key="ex04_beacons",
    title="Beacon extraction: sensor frame, cyclic clustering, information-filter means",
    functions=("sensor_to_robot", "cluster_points", "extract_beacons"),
    forbidden=("navbook.extraction.extract_beacons_xy", "navbook.extraction.extract_beacons",
               "navbook.extraction._to_robot"),
    allowed_modules=("navbook.stats",),
)
ex = EXERCISE


def _scan(rng: np.random.Generator, wrap: bool | None = None):
    """Points of a 360° beacon scan in angular order: a few tight groups of points.

    With ``wrap`` the scan starts in the middle of a group, so that group's points are at
    both ends of the array and the cyclic merge matters.
    """
    k = int(rng.integers(2, 7))
    angles = np.sort(rng.uniform(0, 2 * np.pi, k))
    angles = angles[np.concatenate([[True], np.diff(angles) > 0.6])]
    pts = []
    for a in angles:
        d = rng.uniform(1.5, 6.0)
        m = int(rng.integers(1, 6))
        c = d * np.array([np.cos(a), np.sin(a)])
        pts.append(c + rng.normal(0, 0.02, (m, 2)))
    P = np.concatenate(pts)
    if wrap if wrap is not None else rng.random() < 0.5:
        s = int(rng.integers(1, len(pts[0]))) if len(pts[0]) > 1 else 0
        P = np.roll(P, -s, axis=0)
    return P


def _ctx(k, P, extra=""):
    more = "..." if len(P) > 6 else ""
    return f"\n  (case {k}: {len(P)} points {fmt(P[:6].ravel())}{more}{extra})"


def _clusters_variant(P, thr, cyclic=True, off_by_one=False):
    """Clusters as a correct solution would find them, or with a known mistake."""
    n = len(P)
    out, cur = [], []
    for i in range(n):
        cur.append(i)
        if off_by_one:  # compares point i with i-1: closes *after* the point past the gap
            split = i > 0 and np.hypot(*(P[i] - P[i - 1])) > thr
        else:
            split = np.hypot(*(P[(i + 1) % n] - P[i])) > thr
        if split:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    last_gap = np.hypot(*(P[0] - P[-1])) > thr
    if cyclic and not last_gap and len(out) > 1:
        out[0] = out[-1] + out[0]
        out.pop()
    return [sorted(c) for c in out]


# ---------------------------------------------------------------- sensor_to_robot
# Hand-built sensor poses every sensor_to_robot check runs first: the identity, a pure
# translation, pure rotations (a quadrant each, and outside [0, 2π)), one point only.
EDGE_XS = [np.array(x, dtype=float) for x in (
    (0.0, 0.0, 0.0), (0.3, -0.2, 0.0), (0.0, 0.0, 0.4), (0.0, 0.0, 2.1), (0.0, 0.0, 3.6),
    (0.1, 0.1, 5.3), (0.2, 0.0, -0.7), (0.0, -0.1, 7.5))]


@ex.check("sensor_to_robot", "p_R = xs ⊕ p_S for 20 random sensor poses", 2)
def _s2r(fn, rng):
    for k in range(len(EDGE_XS) + 20):
        P = rng.uniform(-5, 5, (int(rng.integers(1, 8)), 2))
        xs = np.array([*rng.uniform(-0.5, 0.5, 2), rng.uniform(0, 2 * np.pi)])
        if k < len(EDGE_XS):
            xs = EDGE_XS[k].copy()
            P = P[:1] if k == len(EDGE_XS) - 1 else P
        got = as_array(call(fn, P, xs), P.shape, "sensor_to_robot(points, xs)")
        want = compound(xs, np.column_stack([P, np.zeros(len(P))]))[:, :2]
        c, s = np.cos(xs[2]), np.sin(xs[2])
        R = np.array([[c, -s], [s, c]])
        assert_close(got, want, "sensor_to_robot(points, xs)", atol=1e-9,
                     context=_ctx(k, P, f", xs = {fmt(xs)}"), hints=[
                         ("rotation transposed (a sign error in sin θ_s): p_R = R(θ_s) p_S + t.",
                          P @ R + xs[:2]),
                         ("rotate first, then translate: p_R = R(θ_s) p_S + (x_s, y_s).",
                          (P + xs[:2]) @ R.T),
                         ("the rotation by θ_s is missing.", P + xs[:2]),
                     ])


# ---------------------------------------------------------------- cluster_points
def _as_clusters(out, n: int, what: str):
    """The clusters as documented: a list of 1-D integer ndarrays (sorted for comparison)."""
    if type(out) is not list:
        fail(f"{what} should return a list of index arrays, got a {type(out).__name__}: "
             f"{_short(out)}")
    for c in out:
        if not isinstance(c, np.ndarray) or c.ndim != 1 or c.dtype.kind not in "iu":
            desc = (f"an ndarray of dtype {c.dtype} and shape {c.shape}"
                    if isinstance(c, np.ndarray) else f"a {type(c).__name__}")
            fail(f"{what}: every cluster should be a 1-D ndarray of int point indices, got "
                 f"{desc}: {_short(c)}\n  Hint: np.array(indices) of Python ints, or "
                 "np.arange(...).")
    cl = [sorted(int(i) for i in c) for c in out]
    flat = sorted(i for c in cl for i in c)
    if flat != list(range(n)):
        fail(f"{what}: every point index 0..{n - 1} must be in exactly one cluster; got {cl}")
    return cl


@ex.check("cluster_points", "clusters of 40 scans, in scan order, cyclic merge", 3)
def _clusters(fn, rng):
    for k in range(40):
        P = _scan(rng, wrap=bool(k % 2))
        thr = 0.3
        got = _as_clusters(call(fn, P, thr), len(P), "cluster_points(points, threshdist)")
        res = extract_beacons_xy(P[:, 0], P[:, 1], beaconthreshdist=thr, minnpoints=1,
                                 Cb=np.eye(2))
        want = [sorted(int(i) for i in c) for c in res.clusters]
        if got == want:
            continue
        hint = ""
        if got == _clusters_variant(P, thr, cyclic=False):
            hint = ("the scan is cyclic: if the gap from the last point to the first does not "
                    "close a cluster, merge the last cluster into the first.")
        elif got == _clusters_variant(P, thr, off_by_one=True):
            hint = ("off by one: the gap from point i to i+1 closes the cluster *at i*, "
                    "so point i+1 starts the next one.")
        elif len(got) == len(want) + 1 and not hint:
            hint = "one cluster too many: check the cyclic merge of the last and first cluster."
        fail(f"cluster_points(points, 0.3) gave {got}, expected {want}{_ctx(k, P)}"
             + (f"\n  Hint: {hint}" if hint else ""))


# Hand-built scans: (points, threshdist, expected clusters). A gap exactly at threshdist
# and just either side of it, single-point clusters, a single point, one cluster that
# wraps around the scan's ends, and a cyclic merge decided by a gap at the threshold.
_EPS = 1e-9
EDGE_SCANS = [
    ([[1.0, 0.0], [1.25, 0.0], [1.5, 0.0], [-3.0, 0.0], [-3.0, 0.25]], 0.25,
     [[0, 1, 2], [3, 4]]),                                           # gaps exactly at thr
    ([[1.0, 0.0], [1.25 + _EPS, 0.0], [4.0, 0.0]], 0.25, [[0], [1], [2]]),  # just above
    ([[1.0, 0.0], [1.25 - _EPS, 0.0], [4.0, 0.0]], 0.25, [[0, 1], [2]]),    # just below
    ([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0], [0.0, -2.0]], 0.5, [[0], [1], [2], [3]]),
    ([[3.0, 1.0]], 0.3, [[0]]),                                      # a single point
    ([[2.0, 0.1], [2.0, 0.3], [0.0, 3.0], [2.0, -0.3], [2.0, -0.1]], 0.25,
     [[0, 1, 3, 4], [2]]),                                           # wraps around the ends
    ([[2.0, 0.0], [0.0, 3.0], [2.0, -0.25]], 0.25, [[0, 2], [1]]),  # cyclic gap at thr
    ([[2.0, 0.0], [0.0, 3.0], [2.0, -0.25 - 1e-6]], 0.25, [[0], [1], [2]]),
]


@ex.check("cluster_points", "hand-built scans: gaps at and either side of threshdist, "
          "single points, wrap-around", 1)
def _clusters_equal(fn, rng):
    for k, (pts, thr, want) in enumerate(EDGE_SCANS):
        P = np.array(pts, dtype=float)
        got = _as_clusters(call(fn, P, thr), len(P), f"cluster_points(points, {thr:g})")
        if got != want:
            hint = ""
            if k == 0:
                hint = ("\n  Hint: a gap larger than threshdist closes a cluster, one equal "
                        "to it does not (use >, not >=).")
            fail(f"cluster_points(points, {thr:g}) gave {got}, expected {want} for points "
                 f"{P.tolist()} (hand-built case {k}){hint}")


# ---------------------------------------------------------------- extract_beacons
def _unpack(out, what):
    """``(X (k, 2), C (k, 2, 2))`` exactly: ndarrays of those shapes, even for k = 0."""
    out = as_tuple(out, 2, f"{what} must return a pair (X (k, 2), C (k, 2, 2))")
    X0 = out[0]
    k = X0.shape[0] if isinstance(X0, np.ndarray) and X0.ndim == 2 else -1
    if k < 0:
        shape = X0.shape if isinstance(X0, np.ndarray) else type(X0).__name__
        fail(f"{what}: X must be an ndarray of shape (k, 2) (k beacons; (0, 2) for none), "
             f"got {shape}")
    return as_array(X0, (k, 2), "X"), as_array(out[1], (k, 2, 2), "C")


# Hand-built (points, minnpoints): single-point clusters kept (1) and dropped (2), a
# cluster of exactly minnpoints points, and every cluster dropped (no beacon: X (0, 2)).
EDGE_BEACONS = [
    ([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0]], 1),
    ([[2.0, 0.0], [0.0, 2.0], [0.1, 2.0], [-2.0, 0.0]], 2),
    ([[2.0, 0.0], [2.1, 0.0], [2.2, 0.0], [0.0, 3.0], [0.1, 3.0]], 3),
    ([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0]], 2),
    ([[3.0, 1.0]], 1),
]


@ex.check("extract_beacons", "beacons of 40 scans: positions, C = Cb/n, minnpoints", 4)
def _beacons(fn, rng):
    for k in range(len(EDGE_BEACONS) + 40):
        P = _scan(rng)
        xs = np.array([*rng.uniform(-0.3, 0.3, 2), rng.uniform(0, 2 * np.pi)])
        Cb = random_cov(rng, 2, 0.05)
        nmin = int(rng.integers(1, 4))
        thr = 0.3
        if k < len(EDGE_BEACONS):
            P, nmin = np.array(EDGE_BEACONS[k][0], dtype=float), EDGE_BEACONS[k][1]
            xs = np.array([0.0, 0.0, 0.0]) if k % 2 else np.array([0.1, -0.1, 5.0])
        X, C = _unpack(call(fn, P, xs, thr, nmin, Cb), "extract_beacons")
        res = extract_beacons_xy(P[:, 0], P[:, 1], beaconthreshdist=thr, minnpoints=nmin,
                                 Cb=Cb, xs=xs)
        ctx = _ctx(k, P, f", xs = {fmt(xs)}, minnpoints = {nmin}")
        sizes = [len(c) for c in res.clusters]
        if X.shape[0] != res.x.shape[0]:
            hint = ""
            if X.shape[0] == sum(s > nmin for s in sizes):
                hint = "\n  Hint: a cluster with exactly minnpoints points is kept (>=, not >)."
            elif X.shape[0] == sum(s >= nmin - 1 for s in sizes) or X.shape[0] == len(sizes):
                hint = "\n  Hint: drop clusters with fewer than minnpoints points."
            fail(f"extract_beacons found {X.shape[0]} beacons, expected {res.x.shape[0]} "
                 f"(cluster sizes {sizes}){ctx}{hint}")
        assert_close(X, res.x, "beacon positions X", atol=1e-9, context=ctx)
        n_acc = np.array([s for s in sizes if s >= nmin], dtype=float)
        assert_close(C, res.C, "beacon covariances C", atol=1e-12, rtol=1e-8, context=ctx,
                     hints=[("the mean of n points, each with covariance Cb, has covariance "
                             "Cb/n, not Cb.", np.repeat(Cb[None], len(n_acc), axis=0)),
                            ("Cb/n², not Cb/n: the information-filter mean of n points with "
                             "covariance Cb has covariance Cb/n.",
                             Cb[None] / n_acc[:, None, None] ** 2)])
