"""Unit tests of navbook.extraction: the mathematics of the helpers and the two extractors
on synthetic scans (the reference comparison is in test_extraction_reference.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from navbook.extraction import (
    ExtractionInputError,
    LineTables,
    available_extractors,
    compactness,
    endpoint,
    extract_beacons,
    extract_beacons_xy,
    extract_line_tables,
    extract_lines,
    extract_lines_xy,
    find_regions,
    fit_line_polar,
    get_extractor,
    is_neighbour,
    mahalanobis_ar,
    register_extractor,
    segments_overlap,
)
from navbook.geometry import diffangleunwrap
from navbook.io.errors import NavbookInputError
from navbook.stats import chi2inv, mahalanobis

MANUAL_P = np.array([[1.9, 1, 0.1], [1.6, 1.1, 0.1], [1.3, 1.1, 0.1], [1, 1.4, 0.1],
                     [0.7, 1.5, 0.1]])

LINE_KW = dict(stdrho=0.01, windowsize=7, threshfidel=0.2, fusealpha=0.9999, minlength=0.5,
               compensa=np.pi / 180, compensr=0.01)


# ------------------------------------------------------------------ fit_line_polar
def _tls(x, y, w):
    """Independent weighted total least squares via the scatter matrix's eigenvectors."""
    W = w.sum()
    m = np.array([(w * x).sum(), (w * y).sum()]) / W
    d = np.stack([x - m[0], y - m[1]])
    S = (w * d) @ d.T
    _, V = np.linalg.eigh(S)
    nrm = V[:, 0]
    r = nrm @ m
    if r < 0:
        nrm, r = -nrm, -r
    return np.arctan2(nrm[1], nrm[0]), r


def test_fit_line_polar_manual_example_is_the_orthogonal_regression():
    x, C = fit_line_polar(MANUAL_P)
    xc = MANUAL_P[:, 1] * np.cos(MANUAL_P[:, 0])
    yc = MANUAL_P[:, 1] * np.sin(MANUAL_P[:, 0])
    a, r = _tls(xc, yc, np.ones(5))
    assert diffangleunwrap(x[0], a) == pytest.approx(0.0, abs=1e-12)
    assert x[1] == pytest.approx(r, rel=1e-12)
    assert x.round(4).tolist() == [1.5969, 1.04]  # a nearly horizontal line y ~ 1.04
    # the three-argument form gives the same
    x2, C2 = fit_line_polar(MANUAL_P[:, 0], MANUAL_P[:, 1], 0.1)
    np.testing.assert_array_equal(x, x2)
    np.testing.assert_array_equal(C, C2)
    np.testing.assert_allclose(C, C.T)
    assert np.linalg.eigvalsh(C).min() > 0


def test_fit_line_polar_weighted_matches_weighted_tls(rng):
    phi = np.linspace(-0.4, 0.9, 15)
    rho = 3.0 / np.cos(phi - 0.3) + rng.normal(0, 0.05, phi.size)
    sig = rng.uniform(0.01, 0.1, phi.size)
    x, _ = fit_line_polar(phi, rho, sig)
    a, r = _tls(rho * np.cos(phi), rho * np.sin(phi), sig**-2)
    assert diffangleunwrap(x[0], a) == pytest.approx(0.0, abs=1e-12)
    assert x[1] == pytest.approx(r, rel=1e-12)


@pytest.mark.parametrize("alpha", [0.3, 2.0, -1.2, 3.5, np.pi])
def test_fit_line_polar_exact_points_and_range(alpha):
    r = 2.5
    t = np.linspace(-1.5, 2.0, 9)
    px = r * np.cos(alpha) - t * np.sin(alpha)
    py = r * np.sin(alpha) + t * np.cos(alpha)
    x, C = fit_line_polar(np.arctan2(py, px), np.hypot(px, py), 0.02)
    assert -np.pi / 2 < x[0] <= 3 * np.pi / 2
    assert x[1] >= 0
    assert diffangleunwrap(x[0], alpha) == pytest.approx(0.0, abs=1e-12)
    assert x[1] == pytest.approx(r, rel=1e-12)
    np.testing.assert_allclose(px * np.cos(x[0]) + py * np.sin(x[0]), x[1], atol=1e-12)


@pytest.mark.parametrize("seed_sigma", ["equal", "unequal"])
def test_fit_line_polar_covariance_is_first_order_propagation(seed_sigma, rng):
    phi = np.linspace(0.2, 1.1, 12)
    rho = 2.0 / np.cos(phi - 0.7) + rng.normal(0, 0.02, phi.size)
    sig = np.full(phi.size, 0.03) if seed_sigma == "equal" else rng.uniform(0.01, 0.05, 12)
    x, C = fit_line_polar(phi, rho, sig)
    # central finite differences of (alpha, r) with respect to every rho_i
    J = np.zeros((2, phi.size))
    h = 1e-6
    for i in range(phi.size):
        e = np.zeros(phi.size)
        e[i] = h
        xp, _ = fit_line_polar(phi, rho + e, sig)
        xm, _ = fit_line_polar(phi, rho - e, sig)
        J[:, i] = [diffangleunwrap(xp[0], xm[0]) / (2 * h), (xp[1] - xm[1]) / (2 * h)]
    C_fd = J @ np.diag(sig**2) @ J.T
    np.testing.assert_allclose(C, C_fd, rtol=1e-6, atol=1e-14)


def test_fit_line_polar_covariance_monte_carlo(rng):
    phi = np.linspace(-0.5, 0.5, 21)
    rho0 = 4.0 / np.cos(phi)
    sig = 0.002
    x0, C = fit_line_polar(phi, rho0, sig)
    nsamp = 20000
    rhos = rho0 + rng.normal(0, sig, (nsamp, phi.size))
    xs, _ = fit_line_polar(np.broadcast_to(phi, rhos.shape), rhos, sig)
    d = np.column_stack([diffangleunwrap(xs[:, 0], x0[0]), xs[:, 1] - x0[1]])
    C_mc = np.cov(d.T)
    # sampling error of a variance with 20000 samples is ~1 %; 5 % cannot hide a wrong term
    np.testing.assert_allclose(np.diag(C_mc), np.diag(C), rtol=0.05)
    corr = C[0, 1] / np.sqrt(C[0, 0] * C[1, 1])
    corr_mc = C_mc[0, 1] / np.sqrt(C_mc[0, 0] * C_mc[1, 1])
    assert corr_mc == pytest.approx(corr, abs=0.03)


def test_fit_line_polar_batch_equals_single():
    P2 = MANUAL_P.copy()
    P2[:, 1] += 0.05
    xb, Cb = fit_line_polar(np.stack([MANUAL_P[:, 0], P2[:, 0]]),
                            np.stack([MANUAL_P[:, 1], P2[:, 1]]), 0.1)
    for k, P in enumerate((MANUAL_P, P2)):
        x, C = fit_line_polar(P)
        np.testing.assert_allclose(xb[k], x, rtol=1e-14)
        np.testing.assert_allclose(Cb[k], C, rtol=1e-12)


@pytest.mark.parametrize("phi, rho, sigma, msg", [
    ([0.1, 0.2], [1.0, 1.0], 0.1, "at least 3"),
    ([0.3, 0.3, 0.3], [1.0, 1.0, 1.0], 0.1, "degenerate"),
    ([0.1, 0.2, 0.3], [1.0, np.nan, 1.0], 0.1, "NaN or inf"),
    ([0.1, 0.2, 0.3], [1.0, np.inf, 1.0], 0.1, "NaN or inf"),
    ([0.1, 0.2, 0.3], [1.0, 1.1, 1.0], 0.0, "sigma"),
])
def test_fit_line_polar_degenerate_inputs_raise(phi, rho, sigma, msg):
    with pytest.raises(ValueError, match=msg):
        fit_line_polar(phi, rho, sigma)


def test_fit_line_polar_bad_single_argument():
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        fit_line_polar(MANUAL_P[:, :2])


# ------------------------------------------------------------------ compactness etc.
def test_compactness_identity_is_sum_of_squared_distances(rng):
    x = np.column_stack([rng.uniform(0.2, 0.6, 4), rng.uniform(1, 3, 4)])
    C = np.repeat(np.eye(2)[None], 4, axis=0)
    want = ((x - x.mean(axis=0)) ** 2).sum()
    assert compactness(x, C) == pytest.approx(want, rel=1e-12)


def test_compactness_unwraps_alpha_and_ignores_a_common_shift(rng):
    C = np.stack([np.diag([1e-3, 4e-3]), np.diag([2e-3, 1e-3]), np.diag([1e-3, 1e-3])])
    x = np.array([[0.01, 2.0], [0.03, 2.05], [-0.02, 1.98]])
    c0 = compactness(x, C)
    xw = x.copy()
    xw[2, 0] += 2 * np.pi  # the same line, alpha on the other side of 2*pi
    assert compactness(xw, C) == pytest.approx(c0, rel=1e-9)
    xs = x.copy()
    xs[:, 0] += 1.7
    assert compactness(xs, C) == pytest.approx(c0, rel=1e-9)
    # by hand: information-filter mean, then Mahalanobis distances
    Ci = np.linalg.inv(C)
    m = np.linalg.solve(Ci.sum(0), np.einsum("kij,kj->i", Ci, x))
    want = sum(mahalanobis(x[k] - m, C[k]) for k in range(3))
    assert c0 == pytest.approx(want, rel=1e-10)


def test_compactness_stacks_and_bad_shapes():
    C = np.repeat(np.eye(2)[None], 3, axis=0)
    x = np.array([[0.0, 1.0], [0.1, 1.0], [0.2, 1.0]])
    out = compactness(np.stack([x, 2 * x]), np.stack([C, C]))
    assert out.shape == (2,)
    assert out[1] == pytest.approx(4 * out[0])
    with pytest.raises(ValueError):
        compactness(x, C[:2])


def test_find_regions_manual_examples():
    got = find_regions([-2, 1, 0, 2, -9, -6, 1, 2, -5, -4, -3], 0, "<", False)
    assert (got + [0, 1, 1]).tolist() == [[1, 1, 1], [2, 5, 6], [3, 9, 11]]
    got = find_regions([5, 0, 1, 5, 5, 0, 5, 5], 5, "==", True)
    assert (got + [0, 1, 1]).tolist() == [[1, 7, 1], [2, 4, 5]]
    # the same array, not cyclic: three runs
    got = find_regions([5, 0, 1, 5, 5, 0, 5, 5], 5, "==", False)
    assert (got + [0, 1, 1]).tolist() == [[1, 1, 1], [2, 4, 5], [3, 7, 8]]


@pytest.mark.parametrize("op, want", [
    ("==", [[1, 1, 1]]), ("~=", [[1, 0, 0], [2, 2, 3]]), ("!=", [[1, 0, 0], [2, 2, 3]]),
    (">", [[1, 2, 3]]), (">=", [[1, 1, 3]]), ("<", [[1, 0, 0]]), ("<=", [[1, 0, 1]]),
])
def test_find_regions_operators(op, want):
    assert find_regions([0, 1, 2, 3], 1, op).tolist() == want


def test_find_regions_edge_cases():
    assert find_regions([1, 2, 3], 7).shape == (0, 3)
    assert find_regions([], 7).shape == (0, 3)
    # one run covering everything stays one run, also when cyclic
    assert find_regions([1, 1, 1], 1, "==", True).tolist() == [[1, 0, 2]]
    with pytest.raises(ValueError, match="1-D"):
        find_regions([[1, 2]], 1)
    with pytest.raises(ValueError, match="relation"):
        find_regions([1, 2], 1, "=")


def test_endpoint_projects_onto_the_line(rng):
    p = rng.normal(size=(10, 2))
    line = np.array([2.3, 1.4])
    pe = endpoint(p, line)
    n = np.array([np.cos(line[0]), np.sin(line[0])])
    np.testing.assert_allclose(pe @ n, line[1], atol=1e-14)
    # p - pe is along the normal
    d = p - pe
    np.testing.assert_allclose(d[:, 0] * n[1] - d[:, 1] * n[0], 0.0, atol=1e-14)
    np.testing.assert_allclose(endpoint(pe, line), pe, atol=1e-14)
    assert endpoint([3.0, 5.0], [0.0, 1.0]).tolist() == [1.0, 5.0]


def test_mahalanobis_ar_unwraps_and_matches_stats():
    x1, C1 = np.array([0.05, 2.0]), np.diag([1e-3, 2e-3])
    x2, C2 = np.array([2 * np.pi - 0.02, 2.1]), np.array([[2e-3, 1e-4], [1e-4, 1e-3]])
    d = mahalanobis_ar(x1, C1, x2, C2)
    assert d == pytest.approx(mahalanobis(np.array([0.07, -0.1]), C1 + C2), rel=1e-9)
    assert mahalanobis_ar(x2, C2, x1, C1) == pytest.approx(d, rel=1e-12)
    many = mahalanobis_ar(np.stack([x1, x1]), np.stack([C1, C1]), np.stack([x2, x1]),
                          np.stack([C2, C2]))
    assert many.shape == (2,) and many[0] == pytest.approx(d) and many[1] == 0.0


def test_segments_overlap_rules():
    assert segments_overlap(0, 10, 5, 20)  # plain overlap
    assert not segments_overlap(0, 10, 11, 20)  # adjacent, disjoint
    assert segments_overlap(90, 5, 3, 30)  # the first wraps around the scan end
    assert not segments_overlap(90, 5, 6, 30)
    assert segments_overlap(60, 95, 92, 4)  # the second wraps
    assert not segments_overlap(60, 95, 96, 4)


def test_is_neighbour_plain_overlap_and_cyclic():
    segs = [[1, 0, 10], [2, 8, 20], [3, 25, 40], [1, 38, 99]]
    assert is_neighbour(segs, 1, 2)
    assert is_neighbour(segs, 2, 1, overlap=True)
    assert is_neighbour(segs, 2, 3)
    assert not is_neighbour(segs, 2, 3, overlap=True)
    assert is_neighbour(segs, 3, 1, overlap=True)  # segments 3 and 4
    assert not is_neighbour(segs, 1, 1)
    segs = [[1, 0, 10], [2, 12, 20], [3, 30, 50]]
    assert not is_neighbour(segs, 3, 1)
    assert is_neighbour(segs, 3, 1, cyclic=True)  # last and first
    assert not is_neighbour(segs, 3, 1, overlap=True, cyclic=True)


# ------------------------------------------------------------------ synthetic scans
def _room_scan(n=181, half=False):
    """A scan from (0, 0) of a wall at x = 3 and a wall at y = 2 (corner at (3, 2))."""
    phi = np.linspace(-0.6, np.pi / 2 + 0.4, n) if half else np.linspace(-np.pi, np.pi, n,
                                                                            endpoint=False)
    out = []
    for p in phi:
        c, s = np.cos(p), np.sin(p)
        ts = [t for t in (3 / c if c > 1e-9 else np.inf, 2 / s if s > 1e-9 else np.inf)]
        t = min(ts)
        if np.isfinite(t):
            out.append((t * c, t * s))
    return np.array(out)


def test_extract_lines_xy_finds_the_two_walls_of_a_corner():
    P = _room_scan(200, half=True)
    res = extract_lines_xy(P[:, 0], P[:, 1], cyclic=False, **LINE_KW)
    assert len(res.ids) == 2
    order = np.argsort(res.x[:, 0])
    np.testing.assert_allclose(res.x[order], [[0.0, 3.0], [np.pi / 2, 2.0]], atol=1e-9)
    assert res.ids.tolist() == sorted(res.ids.tolist())
    # compensation terms are added to the variances
    assert (res.C[:, 0, 0] > np.pi / 180).all() and (res.C[:, 1, 1] > 0.01).all()
    np.testing.assert_allclose(res.C, np.transpose(res.C, (0, 2, 1)))
    for line, e in zip(res.x, res.endpoints, strict=True):
        assert e.shape[1:] == (2, 2)
        np.testing.assert_allclose(e @ [np.cos(line[0]), np.sin(line[0])], line[1], atol=1e-9)
    # one accepted line per supporting line record, and the tables are consistent
    acc = [rec for rec in res.lines if rec.accepted]
    assert [rec.id for rec in acc] == res.ids.tolist()
    for rec in res.lines:
        assert rec.length == pytest.approx(max(res.segments[s - 1].length for s in rec.segments))
        assert rec.npoints == sum(res.segments[s - 1].npoints for s in rec.segments)
    assert {s.cluster for s in res.raw_segments} == {rec.id for rec in res.lines}


def test_extract_lines_xy_applies_the_sensor_offset():
    P = _room_scan(200, half=True)
    xs = np.array([0.3, -0.1, 0.2])
    # the same walls seen from a sensor at xs: express the points in the sensor frame
    c, s = np.cos(xs[2]), np.sin(xs[2])
    d = P - xs[:2]
    PS = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    res = extract_lines_xy(PS[:, 0], PS[:, 1], cyclic=False, xs=xs, **LINE_KW)
    ref = extract_lines_xy(P[:, 0], P[:, 1], cyclic=False, **LINE_KW)
    np.testing.assert_allclose(res.points, P, atol=1e-12)
    np.testing.assert_allclose(res.x, ref.x, atol=1e-9)


def test_extract_lines_xy_cyclic_room_joins_across_the_scan_end():
    P = _room_scan(360)
    # rotate the start of the scan into the middle of the wall x = 3 (phi = 0)
    start = int(np.argmin(np.abs(np.arctan2(P[:, 1], P[:, 0]))))
    P = np.roll(P, -start, axis=0)
    res = extract_lines_xy(P[:, 0], P[:, 1], cyclic=True, **LINE_KW)
    walls = {(round(a % (2 * np.pi), 6), round(r, 6)) for a, r in res.x}
    assert (0.0, 3.0) in walls and (round(np.pi / 2, 6), 2.0) in walls
    # the wall through the scan start is one line with one segment that wraps
    k = int(np.argmin(np.abs(diffangleunwrap(res.x[:, 0], 0.0)) + np.abs(res.x[:, 1] - 3)))
    rec = next(r for r in res.lines if r.id == res.ids[k])
    assert rec.nsegments == 1
    seg = res.segments[rec.segments[0] - 1]
    assert seg.end < seg.begin


def test_fusion_joins_collinear_segments_split_by_an_outlier(rng):
    # one straight wall with a single outlier: regions split, fusion joins them again
    t = np.linspace(-2, 2, 81)
    x, y = np.full_like(t, 3.0) + rng.normal(0, 0.002, t.size), t.copy()
    x[40] = 2.5
    res = extract_lines_xy(x, y, cyclic=False, **LINE_KW)
    assert len(res.raw_segments) >= 2
    assert len(res.ids) == 1
    assert res.x[0] == pytest.approx([0.0, 3.0], abs=2e-3)
    # without fusion (an impossible gate) every raw segment is its own line
    res2 = extract_lines_xy(x, y, cyclic=False, **{**LINE_KW, "fusealpha": 1e-12})
    assert len(res2.lines) == len(res2.raw_segments)


def test_minlength_rejects_short_lines():
    P = _room_scan(200, half=True)
    res = extract_lines_xy(P[:, 0], P[:, 1], cyclic=False, **{**LINE_KW, "minlength": 100.0})
    assert len(res.ids) == 0 and len(res.lines) == 2
    assert not any(rec.accepted for rec in res.lines)


@pytest.mark.parametrize("n, cyclic", [(0, False), (0, True), (2, False), (7, False),
                                       (6, True), (2, True)])
def test_extract_lines_xy_too_few_points_is_an_empty_map(n, cyclic):
    P = _room_scan(200, half=True)[:n]
    res = extract_lines_xy(P[:, 0], P[:, 1], cyclic=cyclic, **LINE_KW)
    assert res.ids.size == 0 and res.x.shape == (0, 2) and res.C.shape == (0, 2, 2)


def test_extract_lines_xy_identical_points_is_an_empty_map():
    x = np.full(50, 1.5)
    res = extract_lines_xy(x, x, cyclic=False, **LINE_KW)
    assert res.ids.size == 0
    assert np.isinf(res.compactness[5:-5]).all()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_extract_lines_xy_nonfinite_points_raise(bad):
    P = _room_scan(100, half=True)
    P[17, 0] = bad
    with pytest.raises(ExtractionInputError, match="NaN or inf.*17"):
        extract_lines_xy(P[:, 0], P[:, 1], **LINE_KW)


@pytest.mark.parametrize("field, value", [
    ("windowsize", 8), ("windowsize", 1), ("windowsize", 2.5), ("windowsize", "x"),
    ("fusealpha", 1.0), ("fusealpha", 0.0), ("stdrho", 0.0), ("stdrho", -1.0),
    ("minlength", -1.0), ("threshfidel", np.nan),
])
def test_extract_lines_xy_bad_parameters_raise(field, value):
    P = _room_scan(100, half=True)
    with pytest.raises(ExtractionInputError) as err:
        extract_lines_xy(P[:, 0], P[:, 1], **{**LINE_KW, field: value})
    assert isinstance(err.value, NavbookInputError) and isinstance(err.value, ValueError)
    assert field in str(err.value) and field in err.value.field


def test_extract_lines_xy_mismatched_xy_raise():
    with pytest.raises(ExtractionInputError, match="different lengths"):
        extract_lines_xy([1.0, 2.0], [1.0], **LINE_KW)


# ------------------------------------------------------------------ beacons
BEACON_KW = dict(beaconthreshdist=0.15, minnpoints=2, Cb=0.01 * np.eye(2))


def test_beacons_clusters_means_and_ids():
    pts = np.array([[1.0, 0.0], [1.05, 0.0], [1.1, 0.0],   # cluster 1
                    [2.0, 1.0],                           # single point: rejected
                    [0.0, 3.0], [0.02, 3.02]])            # cluster 3
    res = extract_beacons_xy(pts[:, 0], pts[:, 1], xs=[0.5, 0.0, 0.0], **BEACON_KW)
    assert res.ids.tolist() == [1, 2]
    assert res.accepted.tolist() == [True, False, True]
    np.testing.assert_allclose(res.x, [[1.55, 0.0], [0.51, 3.01]], atol=1e-14)
    np.testing.assert_allclose(res.C, [0.01 * np.eye(2) / 3, 0.01 * np.eye(2) / 2], rtol=1e-14)


def test_beacons_cyclic_wrap_merges_the_last_cluster_into_the_first():
    pts = np.array([[1.0, 0.0], [1.05, 0.0], [3.0, 3.0], [3.05, 3.0], [0.95, 0.0]])
    res = extract_beacons_xy(pts[:, 0], pts[:, 1], **BEACON_KW)
    assert [c.tolist() for c in res.clusters] == [[4, 0, 1], [2, 3]]
    np.testing.assert_allclose(res.x[0], [1.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(res.C[0], 0.01 * np.eye(2) / 3, rtol=1e-14)


def test_beacons_rotated_sensor_and_degenerate_inputs():
    res = extract_beacons_xy([1.0, 1.01], [0.0, 0.0], xs=[0.0, 0.0, np.pi / 2], **BEACON_KW)
    np.testing.assert_allclose(res.x, [[0.0, 1.005]], atol=1e-14)
    empty = extract_beacons_xy([], [], **BEACON_KW)
    assert empty.x.shape == (0, 2) and empty.C.shape == (0, 2, 2) and not empty.clusters
    one = extract_beacons_xy([1.0], [2.0], **{**BEACON_KW, "minnpoints": 1})
    np.testing.assert_allclose(one.x, [[1.0, 2.0]])
    with pytest.raises(ExtractionInputError, match="NaN or inf"):
        extract_beacons_xy([1.0, np.nan], [0.0, 0.0], **BEACON_KW)
    with pytest.raises(ExtractionInputError, match="positive definite"):
        extract_beacons_xy([1.0], [0.0], **{**BEACON_KW, "Cb": -np.eye(2)})
    with pytest.raises(ExtractionInputError, match="minnpoints"):
        extract_beacons_xy([1.0], [0.0], **{**BEACON_KW, "minnpoints": 0})


# ------------------------------------------------------------------ reading layer, registry
class _Reading:
    def __init__(self, x, y, time=1.0):
        self.label, self.time = "S", time
        self.data = (float(len(x)), np.asarray(x, float), np.asarray(y, float))

    def __getitem__(self, key):
        if key.startswith("data"):
            return self.data[int(key[4:]) - 1]
        raise KeyError(key)


def _params(**kw):
    base = dict(windowsize=7, threshfidel=0.2, fusealpha=0.9999, minlength=0.5,
                compensa=np.pi / 180, compensr=0.01, cyclic=0, beaconthreshdist=0.15,
                minnpoints=2, Cb=0.01 * np.eye(2), extra={})
    base.update(kw)
    return SimpleNamespace(**base)


def test_extract_lines_returns_features_and_tables():
    from navbook.features import ArLineFeature

    P = _room_scan(200, half=True)
    sensor = SimpleNamespace(name="laser", xs=np.zeros(3), stdrho=0.01)
    feats = extract_lines([_Reading(P[:, 0], P[:, 1])], sensor, _params())
    res = extract_lines_xy(P[:, 0], P[:, 1], cyclic=False, **LINE_KW)
    assert all(isinstance(f, ArLineFeature) for f in feats)
    assert [f.id for f in feats] == res.ids.tolist()
    np.testing.assert_array_equal(np.array([f.x for f in feats]), res.x)
    np.testing.assert_array_equal(np.array([f.C for f in feats]), res.C)
    assert all(f.endpoints.shape[1:] == (2, 2) for f in feats)
    tables = extract_line_tables([_Reading(P[:, 0], P[:, 1])], sensor, _params())
    assert isinstance(tables, LineTables)
    assert [f.id for f in tables.features] == [f.id for f in feats]
    np.testing.assert_array_equal(np.array([f.x for f in tables.features]), res.x)
    assert tables.segments and tables.lines
    assert len([rec for rec in tables.lines if rec.accepted]) == len(feats)
    assert extract_lines([], sensor, _params()) == []


def test_extract_lines_reports_missing_settings():
    P = _room_scan(50, half=True)
    with pytest.raises(ExtractionInputError, match="stdrho"):
        extract_lines([_Reading(P[:, 0], P[:, 1])], SimpleNamespace(name="s", xs=None),
                      _params())
    with pytest.raises(ExtractionInputError, match="params.windowsize"):
        extract_lines([_Reading(P[:, 0], P[:, 1])],
                      SimpleNamespace(name="s", xs=None, stdrho=0.01), _params(windowsize=None))


def test_extract_beacons_uses_the_last_reading():
    from navbook.features import PointFeature

    sensor = SimpleNamespace(name="beacons", xs=np.array([0.2945, 0.0, 0.0]))
    r1 = _Reading([5.0, 5.01], [0.0, 0.0], time=1.0)
    r2 = _Reading([1.0, 1.01, 4.0, 4.02], [0.0, 0.0, 1.0, 1.0], time=2.0)
    feats = extract_beacons([r1, r2], sensor, _params())
    assert all(isinstance(f, PointFeature) for f in feats)
    assert [f.id for f in feats] == [1, 2]
    np.testing.assert_allclose(feats[0].x, [1.005 + 0.2945, 0.0])
    assert extract_beacons([], sensor, _params()) == []
    assert extract_beacons([_Reading([], [])], sensor, _params()) == []


def test_registry_names_and_user_extractors():
    assert get_extractor("extractlines") is extract_lines
    assert get_extractor("extractbeacons") is extract_beacons
    assert get_extractor("Extract_Lines") is extract_lines
    assert get_extractor(" beacons ") is extract_beacons
    with pytest.raises(ExtractionInputError, match="known: .*extractlines"):
        get_extractor("extractcircles")
    with pytest.raises(ExtractionInputError):
        get_extractor("")

    def mine(readings, sensor, params):
        return []

    register_extractor("test_extractnothing", mine)
    assert get_extractor("test_extractnothing") is mine
    assert "test_extractnothing" in available_extractors()
    with pytest.raises(ValueError, match="exists"):
        register_extractor("extractlines", mine)
    with pytest.raises(ValueError, match="callable"):
        register_extractor("x_not_callable", 3)


def test_mode_zero_fuses_collinear_lines_that_are_not_neighbours(rng):
    # wall A (x = 3), a box in front of it (x = 2), wall A again: the two parts of A are
    # not neighbouring segments, so only the last fusion mode (any pair) joins them
    ya = np.linspace(-3, -1, 40)
    yb = np.linspace(-0.8, 0.8, 30)
    yc = np.linspace(1, 3, 40)
    x = np.concatenate([np.full(40, 3.0), np.full(30, 2.0), np.full(40, 3.0)])
    x += rng.normal(0, 1e-4, x.size)
    y = np.concatenate([ya, yb, yc])
    res = extract_lines_xy(x, y, cyclic=False, **LINE_KW)
    assert len(res.raw_segments) == 3
    assert [s.cluster for s in res.raw_segments] == [1, 2, 1]
    assert res.ids.tolist() == [1, 2]
    np.testing.assert_allclose(res.x, [[0.0, 3.0], [0.0, 2.0]], atol=2e-3)
    rec = res.lines[0]
    assert rec.nsegments == 2 and rec.nraw == 2
    assert [f.shape for f in res.endpoints] == [(2, 2, 2), (1, 2, 2)]
    # the gate is chi2inv(fusealpha, 2): an almost-zero gate fuses nothing
    res0 = extract_lines_xy(x, y, cyclic=False, **{**LINE_KW, "fusealpha": 1e-12})
    assert chi2inv(1e-12, 2) < 1e-11
    assert [s.cluster for s in res0.raw_segments] == [1, 2, 3]


def test_nonfinite_reading_error_names_file_line_and_field():
    from navbook.io import Reading

    P = _room_scan(60, half=True)
    P[5, 1] = np.nan
    r = Reading("S", 12.5, (60.0, P[:, 0], P[:, 1]), line=42)
    sensor = SimpleNamespace(name="laser", xs=np.zeros(3), stdrho=0.01, datafile="scan.scn")
    with pytest.raises(ExtractionInputError) as err:
        extract_lines([r], sensor, _params())
    msg = str(err.value)
    assert "scan.scn" in msg and "line 42" in msg and "data2" in msg and "[5]" in msg
    assert err.value.file == "scan.scn" and err.value.line == 42
    with pytest.raises(ExtractionInputError, match="line 42"):
        extract_beacons([r], sensor, _params())


def test_manual_table_layouts():
    from navbook.extraction import lines_matrix, segments_matrix

    ya = np.linspace(-3, -1, 40)
    yb = np.linspace(-0.8, 0.8, 30)
    yc = np.linspace(1, 3, 40)
    x = np.concatenate([np.full(40, 3.0), np.full(30, 2.0), np.full(40, 3.0)])
    y = np.concatenate([ya, yb, yc])
    res = extract_lines_xy(x, y, cyclic=False, **LINE_KW)
    S = segments_matrix(res.segments)
    L = lines_matrix(res.lines)
    assert S.shape == (16, len(res.segments)) and L.shape == (12, len(res.lines))
    assert S[0].tolist() == [1, 2, 3] and S[1].tolist() == [1, 1, 2]
    np.testing.assert_allclose(S[9], S[6] + S[7])
    assert L[1].tolist() == [2, 1] and L[10:, 0].tolist() == [1, 2] and L[10:, 1].tolist() == [3, 0]
    assert L[3, 0] == S[3, 0] + S[3, 1]
    assert segments_matrix([]).shape == (16, 0) and lines_matrix([]).shape == (10, 0)


def test_mahalanobis_ar_rejects_singular_covariance():
    with pytest.raises(ValueError, match="positive definite"):
        mahalanobis_ar([0.0, 1.0], np.zeros((2, 2)), [0.1, 1.0], np.zeros((2, 2)))
