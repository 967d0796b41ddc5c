"""The phases of extract_lines_xy, each on a small hand-made case (spec §7)."""

from __future__ import annotations

import numpy as np
import pytest

from navbook.extraction import (
    _point_rows,
    compactness,
    extract_lines_xy,
    fit_line_polar,
    fit_segments,
    fit_windows,
    fuse_segments,
    homogeneous_regions,
    line_segments,
    window_compactness,
)
from navbook.stats import chi2inv

SIG = 0.01


def rows_of(P):
    P = np.asarray(P, dtype=float)
    return _point_rows(np.arctan2(P[:, 1], P[:, 0]), np.hypot(P[:, 0], P[:, 1]))


def wall(n, x0=1.0):
    """``n`` points on the line x = x0 (α = 0, r = x0), y from -1 to 1."""
    return np.column_stack([np.full(n, x0), np.linspace(-1.0, 1.0, n)])


def test_fit_windows_one_line_per_window():
    P = wall(6)
    centres, x, C, deg = fit_windows(rows_of(P), 3, SIG ** 2, cyclic=False)
    np.testing.assert_array_equal(centres, [1, 2, 3, 4])
    np.testing.assert_allclose(x, np.tile([0.0, 1.0], (4, 1)), atol=1e-12)
    assert not deg.any()
    # the same as fit_line_polar of each window's three points
    phi, rho = np.arctan2(P[:, 1], P[:, 0]), np.hypot(P[:, 0], P[:, 1])
    xw, Cw = fit_line_polar(phi[1:4], rho[1:4], SIG)
    np.testing.assert_allclose(x[1], xw, rtol=1e-12)
    np.testing.assert_allclose(C[1], Cw, rtol=1e-9)
    # cyclic: every point is a centre, the window at 0 holds points 5, 0, 1
    centres, x, C, deg = fit_windows(rows_of(P), 3, SIG ** 2, cyclic=True)
    np.testing.assert_array_equal(centres, np.arange(6))
    xw, _ = fit_line_polar(phi[[5, 0, 1]], rho[[5, 0, 1]], SIG)
    np.testing.assert_allclose(x[0], xw, rtol=1e-12)
    # identical points: the direction is undefined
    _, _, _, deg = fit_windows(rows_of(np.ones((4, 2))), 3, SIG ** 2, cyclic=False)
    assert deg.all()


def test_window_compactness_of_three_windows():
    # five windows (non-cyclic, w = 3, so points 1..5 are centres of a 7-point scan)
    x = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.5, 1.0], [0.0, 1.0]])
    C = np.tile(np.eye(2), (5, 1, 1))
    deg = np.array([False, False, False, False, True])
    points, values = window_compactness(x, C, deg, 3, cyclic=False)
    np.testing.assert_array_equal(points, [2, 3, 4])  # points with three windows
    assert values[0] == 0.0  # three equal lines
    np.testing.assert_allclose(values[1], compactness(x[1:4], C[1:4]))
    assert values[2] == np.inf  # a degenerate window in the triplet
    # cyclic: every window is a point, neighbours modulo m
    points, values = window_compactness(x[:4], C[:4], deg[:4], 3, cyclic=True)
    np.testing.assert_array_equal(points, [0, 1, 2, 3])
    np.testing.assert_allclose(values[0], compactness(x[[3, 0, 1]], C[[3, 0, 1]]))


def test_homogeneous_regions_are_widened_by_half_a_window():
    # non-cyclic, n = 12, w = 3 (h = 1): values belong to points 2..9
    values = np.array([0.0, 0.0, 9.0, 9.0, 0.0, 0.0, 0.0, 9.0])
    regions, bounds = homogeneous_regions(values, 1.0, 12, 3, cyclic=False)
    np.testing.assert_array_equal(regions, [[1, 2, 3], [2, 6, 8]])
    assert bounds == [(1, 4), (5, 9)]
    # cyclic: a run through the end of the scan is joined and put first (it wraps)
    values = np.array([0.0, 0.0, 9.0, 9.0, 0.0, 9.0, 9.0, 0.0])
    regions, bounds = homogeneous_regions(values, 1.0, 8, 3, cyclic=True)
    np.testing.assert_array_equal(regions, [[1, 7, 1], [2, 4, 4]])
    assert bounds == [(6, 2), (3, 5)]
    # cyclic: a region whose widening reaches around onto itself is the whole scan
    regions, bounds = homogeneous_regions(np.zeros(8) + [0, 0, 0, 0, 0, 0, 9, 9], 1.0, 8, 3,
                                          cyclic=True)
    assert bounds == [(0, 7)]
    # nothing homogeneous
    regions, bounds = homogeneous_regions(np.full(5, 9.0), 1.0, 9, 3, cyclic=False)
    assert regions.shape == (0, 3) and bounds == []


def test_fit_segments_fits_each_segment_and_records_its_points():
    P = np.vstack([wall(5, 1.0), wall(5, 2.0)])  # points 0..4 on x = 1, 5..9 on x = 2
    x, C, npts, members = fit_segments(rows_of(P), [(0, 4), (5, 9), (8, 1)], SIG ** 2)
    np.testing.assert_allclose(x[0], [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(x[1], [0.0, 2.0], atol=1e-12)
    np.testing.assert_array_equal(npts, [5, 5, 4])
    assert members[2].nonzero()[0].tolist() == [0, 1, 8, 9]  # wraps around the scan end
    phi, rho = np.arctan2(P[:, 1], P[:, 0]), np.hypot(P[:, 0], P[:, 1])
    xw, Cw = fit_line_polar(phi[[8, 9, 0, 1]], rho[[8, 9, 0, 1]], SIG)
    np.testing.assert_allclose(x[2], xw, rtol=1e-9)
    np.testing.assert_allclose(C[2], Cw, rtol=1e-9)


def two_walls_and_a_break():
    """Raw segments 0, 1 on the wall x = 1 (adjacent, overlapping), 2 on the wall y = 3."""
    P = np.vstack([wall(8, 1.0), np.column_stack([np.linspace(-1, 1, 6), np.full(6, 3.0)])])
    bounds = [(0, 4), (3, 7), (8, 13)]
    rows = rows_of(P)
    x, C, _, members = fit_segments(rows, bounds, SIG ** 2)
    return P, rows, bounds, x, C, members


def test_fuse_segments_joins_collinear_neighbours_only():
    P, rows, bounds, x, C, members = two_walls_and_a_break()
    x0, C0 = x.copy(), C.copy()
    labels, lx, lC = fuse_segments(rows, bounds, x, C, members, SIG ** 2, chi2inv(0.9, 2),
                                   cyclic=False)
    np.testing.assert_array_equal(labels, [0, 0, 2])
    # the fused line is refitted to the union of the points of segments 0 and 1
    phi, rho = np.arctan2(P[:8, 1], P[:8, 0]), np.hypot(P[:8, 0], P[:8, 1])
    np.testing.assert_allclose(lx[0], fit_line_polar(phi, rho, SIG)[0], atol=1e-12)
    np.testing.assert_allclose(lx[2], x[2])
    assert np.array_equal(x, x0) and np.array_equal(C, C0)  # inputs unchanged
    # a gate nothing passes: every raw segment stays its own line
    labels, _, _ = fuse_segments(rows, bounds, x, C, members, SIG ** 2, 0.0, cyclic=False)
    np.testing.assert_array_equal(labels, [0, 1, 2])


def test_line_segments_lengths_and_the_minimum_length_test():
    P, rows, bounds, x, C, members = two_walls_and_a_break()
    labels, lx, lC = fuse_segments(rows, bounds, x, C, members, SIG ** 2, chi2inv(0.9, 2),
                                   cyclic=False)
    segments, lines = line_segments(P, bounds, labels, lx, lC, minlength=1.9,
                                    compensa=0.1, compensr=0.2)
    assert [(s.id, s.line, s.nraw, s.npoints, s.begin, s.end) for s in segments] == [
        (1, 1, 2, 8, 0, 7), (2, 3, 1, 6, 8, 13)]
    np.testing.assert_allclose(segments[0].start, [1.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(segments[0].stop, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose([s.length for s in segments], [2.0, 2.0], atol=1e-12)
    assert [(rec.id, rec.nraw, rec.npoints, rec.segments, rec.accepted) for rec in lines] == [
        (1, 2, 8, (1,), True), (3, 1, 6, (2,), True)]
    np.testing.assert_allclose(lines[0].C, lC[0] + np.diag([0.1, 0.2]))
    _, lines = line_segments(P, bounds, labels, lx, lC, minlength=2.5)
    assert [rec.accepted for rec in lines] == [False, False]
    np.testing.assert_array_equal(lines[0].C, lC[0])  # no compensation asked


@pytest.mark.parametrize("cyclic", [False, True])
def test_the_phases_compose_to_extract_lines_xy(cyclic, rng):
    # extract_lines_xy is the phases one after the other (nothing else is computed)
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    with np.errstate(divide="ignore"):
        r = np.minimum(3 / np.abs(np.cos(t)), 2 / np.abs(np.sin(t)))  # a 6 m x 4 m room
    P = np.column_stack([r * np.cos(t), r * np.sin(t)]) + rng.normal(0, 0.003, (90, 2))
    kw = dict(stdrho=SIG, windowsize=5, threshfidel=0.5, fusealpha=0.9, minlength=0.3)
    res = extract_lines_xy(P[:, 0], P[:, 1], cyclic=cyclic, **kw)
    rows = rows_of(P)
    centres, wx, wC, wdeg = fit_windows(rows, 5, SIG ** 2, cyclic)
    ci, cval = window_compactness(wx, wC, wdeg, 5, cyclic)
    regions, bounds = homogeneous_regions(cval, 0.5, 90, 5, cyclic)
    x, C, _, members = fit_segments(rows, bounds, SIG ** 2)
    labels, lx, lC = fuse_segments(rows, bounds, x, C, members, SIG ** 2, chi2inv(0.9, 2),
                                   cyclic)
    segments, lines = line_segments(res.points, bounds, labels, lx, lC, 0.3, cyclic=cyclic)
    assert np.array_equal(res.window_x, wx) and np.array_equal(res.compactness[ci], cval)
    assert np.array_equal(res.regions, regions) and len(res.lines) == len(lines) > 0
    assert [s.cluster - 1 for s in res.raw_segments] == labels.tolist()
    assert np.array_equal(res.x, np.array([r.x for r in lines if r.accepted]).reshape(-1, 2))
