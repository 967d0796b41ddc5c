"""Geometry of the drawing functions (navbook.plotting), not pixels.

Every test draws into an Axes of a :class:`matplotlib.figure.Figure` created without
pyplot, and checks the coordinates of the returned artists against the mathematics:
ellipses against the eigendecomposition of C and the chi-square quantile, robots against
the toolbox's drawrobot constants at the given pose, label heights in metres, transform
curves' end points, |rho| of drawcorr.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import PathPatch, Polygon

from navbook import plotting as P
from navbook.geometry import compound
from navbook.stats import chi2inv


@pytest.fixture
def ax():
    return Figure().add_subplot()


def _xy(artist) -> np.ndarray:
    if hasattr(artist, "get_xy1"):  # Axes.axline: the two points defining it
        return np.array([artist.get_xy1(), artist.get_xy2()], dtype=float)
    if isinstance(artist, Line2D):
        return np.asarray(artist.get_xydata(), dtype=float)
    if isinstance(artist, Polygon):
        return np.asarray(artist.get_xy(), dtype=float)
    if isinstance(artist, PathPatch):
        return np.asarray(artist.get_path().vertices, dtype=float)
    raise TypeError(type(artist))


def _in_frame(pose, pts) -> np.ndarray:
    """World points (m, 2) -> coordinates in the frame at ``pose``."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    return (np.asarray(pts) - np.asarray(pose[:2])) @ R


def _random_spd(rng, scale=1.0):
    A = rng.normal(size=(2, 2)) * scale
    return A @ A.T + 1e-3 * np.eye(2)


# ------------------------------------------------------------------- prob. ellipses
@pytest.mark.parametrize("alpha", [0.5, 0.95, 0.999])
def test_prob_ellipse_axes_match_eigendecomposition(rng, alpha):
    k = np.sqrt(chi2inv(alpha, 2))
    for _ in range(200):
        C = _random_spd(rng, scale=rng.uniform(0.01, 3))
        a, b, ang = P.prob_ellipse_axes(C, alpha)
        w, V = np.linalg.eigh(C)
        assert sorted([a, b]) == pytest.approx(np.sqrt(w) * k, rel=1e-9, abs=1e-12)
        # the half axis `a` lies along `ang`: C u = lambda u with lambda = (a/k)^2
        u = np.array([np.cos(ang), np.sin(ang)])
        np.testing.assert_allclose(C @ u, (a / k) ** 2 * u, atol=1e-9 * w.max())
        assert -np.pi / 4 - 1e-12 <= ang <= np.pi / 4 + 1e-12


def test_prob_ellipse_contour_is_the_chi2_isoline(ax, rng):
    for _ in range(50):
        C = _random_spd(rng)
        x = rng.normal(size=2)
        h = P.draw_prob_ellipse(x, C, 0.95, "k", ax=ax)
        d = _xy(h) - x
        m = np.einsum("ij,jk,ik->i", d, np.linalg.inv(C), d)
        np.testing.assert_allclose(m, chi2inv(0.95, 2), rtol=1e-9)


def test_prob_ellipse_manual_examples_and_3x3(ax):
    # manual 2.1.7: x1 = [1, 2], C1 = [0.25 -0.2; -0.2 0.3]
    C1 = np.array([[0.25, -0.2], [-0.2, 0.3]])
    a, b, ang = P.prob_ellipse_axes(C1, 0.95)
    # sxx < syy: axes swapped, the inclination is that of the minor axis
    assert a < b
    C3 = np.zeros((3, 3))
    C3[:2, :2] = C1
    C3[2, 2] = 9.0
    h2 = P.draw_prob_ellipse([1, 2, 0.7], C3, 0.95, ax=ax)
    h1 = P.draw_prob_ellipse([1, 2], C1, 0.95, ax=ax)
    np.testing.assert_allclose(_xy(h1), _xy(h2))


@pytest.mark.parametrize("C, angle", [
    (np.diag([2.0, 1.0]), 0.0),
    (np.diag([1.0, 2.0]), 0.0),
    (np.array([[1.0, 0.5], [0.5, 1.0]]), np.pi / 4),
    (np.array([[1.0, -0.5], [-0.5, 1.0]]), -np.pi / 4),
    (np.eye(2), 0.0),
])
def test_prob_ellipse_special_inclinations(C, angle):
    a, b, ang = P.prob_ellipse_axes(C, 0.95)
    assert ang == pytest.approx(angle)
    w = np.linalg.eigvalsh(C)
    k2 = chi2inv(0.95, 2)
    u = np.array([np.cos(ang), np.sin(ang)])
    assert u @ C @ u == pytest.approx(a**2 / k2)
    assert sorted([a**2, b**2]) == pytest.approx(w * k2)


def test_prob_ellipse_collapses_to_a_line_for_indefinite_C(ax):
    C = np.array([[0.25, 0.6], [0.6, 0.3]])  # eigenvalues 0.875 and -0.325
    h = P.draw_prob_ellipse([1, 2], C, 0.95, ax=ax)
    p = _xy(h)
    assert p.shape == (2, 2)
    w, V = np.linalg.eigh(C)
    half = np.sqrt(w[1] * chi2inv(0.95, 2))
    np.testing.assert_allclose(p.mean(axis=0), [1, 2], atol=1e-12)
    seg = p[1] - p[0]
    assert np.linalg.norm(seg) == pytest.approx(2 * half)
    assert abs(seg @ V[:, 0]) < 1e-9  # along the eigenvector of the positive eigenvalue


def test_prob_ellipse_negative_definite_degenerates_to_the_centre(ax):
    h = P.draw_prob_ellipse([1, -1], -np.eye(2), 0.95, ax=ax)
    np.testing.assert_allclose(_xy(h), [[1, -1], [1, -1]])


def test_prob_ellipse_bad_input(ax):
    with pytest.raises(ValueError):
        P.draw_prob_ellipse([0, 0], [[np.nan, 0], [0, 1]], 0.95, ax=ax)
    with pytest.raises(ValueError):
        P.draw_prob_ellipse([0, 0], np.eye(2), 1.5, ax=ax)
    with pytest.raises(ValueError):
        P.draw_prob_ellipse([0, 0], [1.0, 2.0], 0.95, ax=ax)


# ------------------------------------------------------------------------ ellipses
def test_draw_ellipse_half_axes_and_inclination(ax):
    x = np.array([1.0, -0.4, np.pi / 6])
    for a, b in [(1.0, 0.5), (0.25, 0.5), (0.2, 0.2)]:
        h = P.draw_ellipse(x, a, b, "b", ax=ax, linestyle="-.")
        q = _in_frame(x, _xy(h))
        np.testing.assert_allclose((q[:, 0] / a) ** 2 + (q[:, 1] / b) ** 2, 1.0, atol=1e-12)
        np.testing.assert_allclose(q[0], [a, 0], atol=1e-12)  # a along theta
        assert np.abs(q[:, 0]).max() == pytest.approx(a)
        assert h.get_linestyle() == "-."
    with pytest.raises(ValueError):
        P.draw_ellipse(x, -1, 1, ax=ax)


# ------------------------------------------------------------------------ arrows etc.
@pytest.mark.parametrize("filled", [False, True])
def test_draw_arrow(ax, filled):
    shaft, head = P.draw_arrow([1, 3, -2.0], [2, 0, 0.1], filled, 0.5, "k", ax=ax,
                               linewidth=3)
    np.testing.assert_allclose(_xy(shaft), [[1, 3], [2, 0]])
    assert isinstance(head, Polygon if filled else Line2D)
    hp = _xy(head)
    # the tip is the end point; the head is head_size long, symmetric about the shaft
    d = np.array([1.0, -3.0]) / np.hypot(1, 3)
    assert np.any(np.all(np.isclose(hp, [2, 0]), axis=1))
    base = [p for p in hp if not np.allclose(p, [2, 0])]
    mid = np.mean(base[:2], axis=0)
    np.testing.assert_allclose(mid, np.array([2, 0]) - 0.5 * d, atol=1e-12)
    assert shaft.get_linewidth() == 3
    assert head.get_linewidth() == 3


def test_draw_reference_axes(ax):
    pose = np.array([0.8, 1.3, -1.8])
    arts = P.draw_reference(pose, "S43", 0.5, (0.8, 0.5, 0.1), ax=ax)
    assert len(arts) == 5
    xs, _, ys, _, lab = arts
    c, s = np.cos(pose[2]), np.sin(pose[2])
    np.testing.assert_allclose(_xy(xs), [pose[:2], pose[:2] + 0.5 * np.array([c, s])])
    np.testing.assert_allclose(_xy(ys), [pose[:2], pose[:2] + 0.5 * np.array([-s, c])])
    assert isinstance(lab, PathPatch)
    assert len(P.draw_reference([2, 2.3, -0.3], "", 0.6, ax=ax)) == 4


@pytest.mark.parametrize("pose", [[0, 0, 0], [-2, -1, 2.6], [1, 3, -np.pi / 1.8]])
@pytest.mark.parametrize("scale, offset", [(1.0, 0.0), (0.3, 0.1), (0.8, 0.3)])
def test_draw_label_height_in_metres(ax, pose, scale, offset):
    h = P.draw_label(pose, "FEH", scale, offset, "r", ax=ax)
    q = _in_frame(np.asarray(pose, float), _xy(h))
    assert q[:, 1].min() == pytest.approx(offset, abs=1e-9)
    assert q[:, 1].max() == pytest.approx(offset + scale, abs=1e-9)
    assert q[:, 0].min() >= offset - 1e-9
    # glyphs with overshoot (digits) stay within a few percent of the cap height
    h2 = P.draw_label(pose, "F30493", scale, offset, "g", ax=ax)
    q2 = _in_frame(np.asarray(pose, float), _xy(h2))
    assert q2[:, 1].max() - offset == pytest.approx(scale, rel=0.03)


def test_draw_label_empty_and_bad(ax):
    assert P.draw_label([0, 0, 0], "", 1.0, ax=ax) is None
    with pytest.raises(ValueError):
        P.draw_label([0, 0, 0], "W", 0.0, ax=ax)


def test_draw_rounded_rect(ax):
    pose = np.array([0.4, 1.0, 2.6])
    h = P.draw_rounded_rect(pose, 1.0, 0.6, 0.2, False, "b", ax=ax)
    q = _in_frame(pose, _xy(h))
    assert q[:, 0].max() == pytest.approx(0.5) and q[:, 0].min() == pytest.approx(-0.5)
    assert q[:, 1].max() == pytest.approx(0.3) and q[:, 1].min() == pytest.approx(-0.3)
    # corners are quarter circles of radius 0.2 about (+-0.3, +-0.1)
    corner = q[(q[:, 0] > 0.3) & (q[:, 1] > 0.1)]
    np.testing.assert_allclose(np.hypot(corner[:, 0] - 0.3, corner[:, 1] - 0.1), 0.2)
    assert h.get_facecolor()[3] == 0  # contour only
    hf = P.draw_rounded_rect(pose, 1.0, 0.6, 0.2, True, "b", ax=ax)
    assert hf.get_facecolor()[3] == 1
    # 2r = w = h: a circle
    c = P.draw_rounded_rect([4, 0, 2.3], 0.4, 0.4, 0.2, True, "k", ax=ax)
    np.testing.assert_allclose(np.hypot(*(_xy(c) - [4, 0]).T), 0.2)
    # r = 0: a plain rectangle with 4 corners
    r0 = P.draw_rounded_rect([3, 1, 2.4], 0.2, 1.7, 0.0, False, "r", ax=ax)
    assert len(np.unique(np.round(_xy(r0), 12), axis=0)) == 4
    with pytest.raises(ValueError):
        P.draw_rounded_rect([0, 0, 0], 1.0, 0.3, 0.2, ax=ax)


# --------------------------------------------------------------------------- robots
B0, L0, WT, WD = 0.4, 0.6, 0.03, 0.2


def _wheel_centres(arts, pose):
    out = []
    for a in arts[:2]:
        q = _in_frame(pose, _xy(a))
        out.append((q.max(axis=0) + q.min(axis=0)) / 2)
    return out


@pytest.mark.parametrize("pose", [[0, 1, 1.5], [4, -0.8, 1.6], [-1, 0, -np.pi / 10]])
def test_draw_robot_form_types_at_pose(ax, pose):
    pose = np.asarray(pose, float)
    # type 0: a cross of +-0.1 m along the robot axes
    a0 = P.draw_robot(pose, 0, ax=ax)
    assert len(a0) == 2
    np.testing.assert_allclose(_in_frame(pose, _xy(a0[0])), [[0.1, 0], [-0.1, 0]], atol=1e-12)
    np.testing.assert_allclose(_in_frame(pose, _xy(a0[1])), [[0, -0.1], [0, 0.1]], atol=1e-12)
    for ft in (1, 2, 4):
        arts = P.draw_robot(pose, ft, color="k", ax=ax)
        wl, wr = _wheel_centres(arts, pose)
        np.testing.assert_allclose(wl, [0, B0 / 2], atol=1e-12)
        np.testing.assert_allclose(wr, [0, -B0 / 2], atol=1e-12)
        wq = _in_frame(pose, _xy(arts[0]))
        assert np.ptp(wq[:, 0]) == pytest.approx(WD) and np.ptp(wq[:, 1]) == pytest.approx(WT)
        shaft = _in_frame(pose, _xy(arts[3]))
        tip = L0 / 2 if ft in (1, 4) else (B0 + WT) / 2
        np.testing.assert_allclose(shaft, [[0, 0], [tip, 0]], atol=1e-12)
    circ = _in_frame(pose, _xy(P.draw_robot(pose, 2, ax=ax)[-1]))
    np.testing.assert_allclose(np.hypot(*circ.T), (B0 + WT) / 2)
    a3 = P.draw_robot(pose, 3, ax=ax)
    np.testing.assert_allclose(np.hypot(*_in_frame(pose, _xy(a3[0])).T), (B0 + WT) / 2)
    np.testing.assert_allclose(_in_frame(pose, _xy(a3[1])), [[0, 0], [(B0 + WT) / 2, 0]],
                               atol=1e-12)
    for ft in (4, 5):
        rect = _in_frame(pose, _xy(P.draw_robot(pose, ft, ax=ax)[-1 if ft == 4 else 0]))
        assert np.abs(rect[:, 0]).max() == pytest.approx(L0 / 2)
        assert np.abs(rect[:, 1]).max() == pytest.approx(B0 / 2)


def test_draw_robot_width_length_and_style(ax):
    pose = np.array([3, -1.2, 1.7])
    arts = P.draw_robot(pose, 5, 0.3, 0.7, color=(0.9, 0.5, 0.4), ax=ax, linewidth=3)
    rect = _in_frame(pose, _xy(arts[0]))
    assert np.abs(rect[:, 0]).max() == pytest.approx(0.35)
    assert np.abs(rect[:, 1]).max() == pytest.approx(0.15)
    assert all(a.get_linewidth() == 3 for a in arts)
    arts = P.draw_robot([1, -1.2, 1.9], 4, 0.5, 0.3, color="g", ax=ax)
    wl, wr = _wheel_centres(arts, np.array([1, -1.2, 1.9]))
    np.testing.assert_allclose(wl, [0, 0.25], atol=1e-12)
    with pytest.raises(ValueError):
        P.draw_robot(pose, 6, ax=ax)
    with pytest.raises(ValueError):
        P.draw_robot([0, 0], 1, ax=ax)


def test_draw_robot_from_a_robot_object(ax):
    from navbook.robots import DiffDriveRobot

    r = DiffDriveRobot("Donald Duck", [0.5, 1, np.pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5,
                       4, 0.0, id=7)
    arts = r.draw(ax=ax, ids=True, color="k")
    ref = P.draw_robot([0.5, 1, np.pi / 6], 4, 0.5, 0.7, ax=ax)  # width b, length b + 0.2
    assert len(arts) == len(ref) + 1
    for a, b in zip(arts[:-1], ref, strict=True):
        np.testing.assert_allclose(_xy(a), _xy(b))
    assert arts[-1].get_text() == "7"
    assert len(P.draw_robot(r, contour=False, ax=ax)) == 2


# ------------------------------------------------------------------------ transforms
@pytest.mark.parametrize("shape, side", [("(", 1), (")", -1), ("/", None), ("\\", None)])
def test_draw_transform_ends_and_shape(ax, shape, side):
    xs, xe = np.array([1.0, 0.0, 0.3]), np.array([1.2, 1.5, 2.0])
    arts = P.draw_transform(xs, xe, shape, "x_W_R", "k", ax=ax)
    curve, head, text = arts
    p = _xy(curve)
    np.testing.assert_allclose(p[0], xs[:2])
    np.testing.assert_allclose(p[-1], xe[:2])
    assert np.any(np.all(np.isclose(_xy(head), xe[:2]), axis=1))  # head tip at the end
    d = xe[:2] - xs[:2]
    cross = d[0] * (p[:, 1] - xs[1]) - d[1] * (p[:, 0] - xs[0])  # > 0: left of the chord
    n = len(p) - 1
    if side is not None:
        assert np.all(np.sign(cross[1:-1]) == side)
    else:
        first, second = cross[1:n // 2], cross[n // 2 + 1:-1]
        sign = -1 if shape == "/" else 1  # '/': S, first to the right; '\': Z, the mirror
        assert np.all(np.sign(first) == sign) and np.all(np.sign(second) == -sign)
    assert text.get_text() == "$x_{WR}$"
    assert len(P.draw_transform([0, 0], [2, 0], ")", "", "k", ax=ax)) == 2
    with pytest.raises(ValueError):
        P.draw_transform([0, 0], [2, 0], "|", ax=ax)


# -------------------------------------------------------- axes handling and artists
def test_artists_go_to_the_given_axes_and_no_pyplot_figure_is_made():
    import matplotlib.pyplot as plt

    plt.close("all")
    fig = Figure()
    ax1, ax2 = fig.add_subplot(121), fig.add_subplot(122)
    arts = []
    arts += P.draw_arrow([0, 0], [1, 1], True, 0.2, ax=ax1)
    arts.append(P.draw_ellipse([0, 0, 0], 1, 2, ax=ax1))
    arts.append(P.draw_prob_ellipse([0, 0], np.eye(2), ax=ax1))
    arts.append(P.draw_label([0, 0, 0], "W", 1, ax=ax1))
    arts += P.draw_reference([0, 0, 0], "W", ax=ax1)
    arts += P.draw_robot([0, 0, 0], 2, ax=ax1)
    arts.append(P.draw_rounded_rect([0, 0, 0], 1, 1, 0.1, ax=ax1))
    arts += P.draw_transform([0, 0], [1, 1], "/", "x", ax=ax1)
    assert plt.get_fignums() == []
    assert all(a.axes is ax1 for a in arts)
    owned = set(ax1.lines) | set(ax1.patches) | set(ax1.texts)
    assert all(a in owned for a in arts)
    assert not ax2.lines and not ax2.patches and not ax2.texts


def test_ax_none_uses_the_current_axes():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    try:
        h = P.draw_ellipse([0, 0, 0], 1, 1)
        assert h.axes is ax
    finally:
        plt.close(fig)


# --------------------------------------------------------------------- lines, features
def test_clip_line_endpoints_on_line_and_box():
    box = [-3, 3, -3, 3]
    for alpha, r in [(-np.pi / 3, 2), (0.0, 1.0), (np.pi / 2, -2.5), (2.0, -0.3)]:
        seg = P.clip_line(alpha, r, box)
        n = np.array([np.cos(alpha), np.sin(alpha)])
        np.testing.assert_allclose(seg @ n, r, atol=1e-12)
        on_edge = np.isclose(np.abs(seg), 3).any(axis=1)
        assert on_edge.all()
        assert (np.abs(seg) <= 3 + 1e-12).all()
    assert P.clip_line(0.0, 5.0, box) is None
    assert P.clip_line(np.pi / 4, 4.3, box) is None  # corner distance 4.24


def test_draw_point_feature(ax):
    from navbook.features import PointFeature

    p = PointFeature(102, [-2, 0], [[0.02, 0.01], [0.01, 0.008]])
    arts = p.draw(ax=ax, ids=True, color=(1, 0.5, 0), markersize=15)
    assert len(arts) == 2
    np.testing.assert_allclose(_xy(arts[0]), [[-2, 0]])
    assert arts[0].get_markersize() == 15
    assert arts[1].get_text() == "102"
    arts = P.draw_feature(p, ax=ax, ids=False, ellipse=True, alpha=0.99)
    assert len(arts) == 2
    d = _xy(arts[1]) - [-2, 0]
    m = np.einsum("ij,jk,ik->i", d, np.linalg.inv(p.C), d)
    np.testing.assert_allclose(m, chi2inv(0.99, 2), rtol=1e-9)


def test_draw_point_feature_in_a_frame(ax):
    from navbook.features import PointFeature

    pose = np.array([1.0, 2.0, 0.7])
    p = PointFeature(3, [0.5, -0.2], [[0.02, 0.0], [0.0, 0.005]])
    arts = P.draw_feature(p, ax=ax, frame=pose, ellipse=True)
    np.testing.assert_allclose(_xy(arts[0])[0], compound(pose, [0.5, -0.2, 0])[:2])
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s], [s, c]])
    Cw = R @ p.C @ R.T
    d = _xy(arts[1]) - _xy(arts[0])[0]
    np.testing.assert_allclose(np.einsum("ij,jk,ik->i", d, np.linalg.inv(Cw), d),
                               chi2inv(0.95, 2), rtol=1e-9)
    assert P.draw_feature(p, ax=ax, frame="R")[0].get_xydata()[0] == pytest.approx([0.5, -0.2])


@pytest.mark.parametrize("x", [[-np.pi / 3, 1.0], [np.pi / 6, 1.1], [-np.pi / 3, -0.8]])
def test_draw_line_feature(ax, x):
    from navbook.features import ArLineFeature

    l = ArLineFeature(11, x, 0.001 * np.eye(2))
    n = np.array([np.cos(x[0]), np.sin(x[0])])
    line, text = l.draw(ax=ax, ids=True, color="r")
    np.testing.assert_allclose(_xy(line) @ n, x[1], atol=1e-12)  # axline's two points
    assert text.get_text() == "11"
    seg, _ = P.draw_feature(l, ax=ax, axisvec=[-2, 2, -2, 2])
    np.testing.assert_allclose(_xy(seg), P.clip_line(x[0], x[1], [-2, 2, -2, 2]))


def test_draw_line_feature_in_a_frame_and_segments(ax):
    from navbook.features import ArLineFeature

    pose = np.array([2.0, -1.0, 1.2])
    ends = np.array([[[1.0, -0.5], [1.0, 0.7]], [[1.02, 1.5], [0.98, 2.5]]])
    l = ArLineFeature(5, [0.0, 1.0], 0.001 * np.eye(2), endpoints=ends)
    # an infinite line in the robot frame drawn in the world: points of x = 1 mapped by pose
    (line, _) = P.draw_feature(l, ax=ax, frame=pose, axisvec=[-10, 10, -10, 10])
    w = np.array([compound(pose, [1.0, t, 0])[:2] for t in (-3.0, 4.0)])
    d = w[1] - w[0]
    q = _xy(line)
    np.testing.assert_allclose(d[0] * (q[:, 1] - w[0, 1]) - d[1] * (q[:, 0] - w[0, 0]), 0,
                               atol=1e-9)
    # segments: the endpoints projected on the line, NaN-separated
    (segs, _) = P.draw_feature(l, ax=ax, segments=True)
    q = _xy(segs)
    q = q[~np.isnan(q).any(axis=1)]
    np.testing.assert_allclose(q, [[1, -0.5], [1, 0.7], [1, 1.5], [1, 2.5]], atol=1e-12)
    (segs, _) = P.draw_feature(l, ax=ax, segments=True, frame=pose)
    q = _xy(segs)
    q = q[~np.isnan(q).any(axis=1)]
    np.testing.assert_allclose(q[0], compound(pose, [1, -0.5, 0])[:2], atol=1e-12)


def test_draw_feature_unknown_kind(ax):
    class Blob:
        kind = "blob"
        id = 1

    with pytest.raises(TypeError, match="blob"):
        P.draw_feature(Blob(), ax=ax)


# ------------------------------------------------------------------------- drawcorr
def test_draw_corr_values_are_abs_rho(ax, rng):
    A = rng.normal(size=(7, 7))
    C = A @ A.T
    C[3, :] = C[:, 3] = 0.0  # a zero-variance state element
    im = P.draw_corr(C, ax=ax)
    assert isinstance(im, AxesImage) and im.axes is ax
    rho = np.zeros_like(C)
    for i in range(7):
        for j in range(7):
            if C[i, i] > 0 and C[j, j] > 0:
                rho[i, j] = C[i, j] / np.sqrt(C[i, i] * C[j, j])
    np.testing.assert_allclose(np.asarray(im.get_array()), np.abs(rho), atol=1e-15)
    assert im.get_cmap().name == "gray_r"
    assert im.get_clim() == (0.0, 1.0)

    class M:
        pass

    m = M()
    m.C = C
    im2 = P.draw_corr(m, ax=ax, color=True)
    np.testing.assert_array_equal(im2.get_array(), im.get_array())
    assert im2.get_cmap().name != "gray_r"
    with pytest.raises(ValueError):
        P.draw_corr(np.ones((2, 3)), ax=ax)


# ------------------------------------------------------------------------------ maps
def _mini_map():
    from navbook.features import ArLineFeature, PointFeature
    from navbook.map import StochasticMap
    from navbook.robots import DiffDriveRobot

    G = StochasticMap("global map", 0)
    G.add(DiffDriveRobot("Piggy", [1, 2, np.pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 4, 0))
    G.add(PointFeature(101, [-2, 2], [[0.01, 0.002], [0.002, 0.03]]))
    G.add(ArLineFeature(201, [-np.pi / 3, 2], 0.001 * np.eye(2)))
    return G


def test_draw_map_mini_tutorial(ax):
    G = _mini_map()
    box = [-3, 3, -3, 3]
    arts = G.draw(ax=ax, ids=True, ellipses=True, color="b", axisvec=box)
    assert all(a.axes is ax for a in arts)
    assert ax.get_xlim() == (-3, 3) and ax.get_ylim() == (-3, 3)
    texts = sorted(a.get_text() for a in arts if hasattr(a, "get_text"))
    assert texts == ["0", "101", "201"]
    lines = [a for a in arts if isinstance(a, Line2D)]
    # the point's 95 % ellipse and the robot's
    k2 = chi2inv(0.95, 2)
    Cp = np.array([[0.01, 0.002], [0.002, 0.03]])

    def is_ellipse(h, x, C):
        d = _xy(h) - x
        return len(d) > 10 and np.allclose(np.einsum("ij,jk,ik->i", d, np.linalg.inv(C), d), k2)

    assert sum(is_ellipse(h, [-2, 2], Cp) for h in lines) == 1
    assert sum(is_ellipse(h, [1, 2], 0.001 * np.eye(2)) for h in lines) == 1
    # the line clipped to the axisvec
    seg = P.clip_line(-np.pi / 3, 2, box)
    assert sum(np.allclose(_xy(h), seg) for h in lines if len(_xy(h)) == 2) == 1
    # the robot: its wheels sit at +-b/2 of Piggy's wheelbase 0.5 m
    pose = np.array([1, 2, np.pi / 6])
    wheels = [a for a in arts if isinstance(a, Polygon)
              and np.ptp(_in_frame(pose, _xy(a))[:, 1]) == pytest.approx(WT)]
    centres = sorted(round(float(np.mean(_in_frame(pose, _xy(w))[:, 1])), 9) for w in wheels)
    assert centres == pytest.approx([-0.25, 0.25], abs=1e-3)
    # and the W frame at the origin
    assert any(isinstance(a, PathPatch) for a in arts)


def test_draw_map_flags_and_frames(ax):
    G = _mini_map()
    arts = P.draw_map(G, ax=ax, ids=False, ellipses=False, frame=None)
    assert not any(hasattr(a, "get_text") for a in arts)
    assert not any(isinstance(a, PathPatch) for a in arts)
    lines = [a for a in arts if isinstance(a, Line2D)]
    assert not any(len(_xy(h)) > 50 for h in lines if not hasattr(h, "get_xy1"))
    # no axisvec: the line is an axline through two points of it
    ax_lines = [a for a in arts if hasattr(a, "get_xy1")]
    assert len(ax_lines) == 1
    n = np.array([np.cos(-np.pi / 3), np.sin(-np.pi / 3)])
    np.testing.assert_allclose(_xy(ax_lines[0]) @ n, 2.0)
    r = P.draw_map(G, ax=ax, frame="R")
    lab = [a for a in r if isinstance(a, PathPatch)]
    assert len(lab) == 1


def test_draw_map_segments(ax):
    G = _mini_map()
    from navbook.features import ArLineFeature

    G.add(ArLineFeature(202, [0.0, 1.0], 0.001 * np.eye(2)))  # no segments: stays infinite
    # segments observed on line 201 (world frame, slightly off the line estimate)
    n = np.array([np.cos(-np.pi / 3), np.sin(-np.pi / 3)])
    u = np.array([-n[1], n[0]])
    on = [2 * n + t * u for t in (-1.0, 0.5, 1.0, 2.5)]
    segs = np.array([[on[0] + 0.01 * n, on[1]], [on[2], on[3] - 0.02 * n]])
    G.entity(201).extras["segments"] = segs
    arts = P.draw_map(G, ax=ax, segments=True, frame=None, ids=True)
    seg_lines = [a for a in arts if isinstance(a, Line2D) and np.isnan(_xy(a)).any()]
    assert len(seg_lines) == 1
    q = _xy(seg_lines[0])
    q = q[~np.isnan(q).any(axis=1)]
    np.testing.assert_allclose(q, np.array(on), atol=1e-12)  # projected on the line
    assert sum(hasattr(a, "get_xy1") for a in arts) == 1  # line 202
    # without segments=True the stored segments are ignored
    arts = P.draw_map(G, ax=ax, frame=None)
    assert sum(hasattr(a, "get_xy1") for a in arts) == 2


def test_draw_corr_of_a_map(ax):
    G = _mini_map()
    C = G.C.copy()
    C[0, 3] = C[3, 0] = 0.5 * np.sqrt(C[0, 0] * C[3, 3])
    G.set_state(G.x, C)
    im = P.draw_corr(G, ax=ax)
    rho = C / np.sqrt(np.outer(np.diag(C), np.diag(C)))
    np.testing.assert_allclose(im.get_array(), np.abs(rho), rtol=1e-14)
    assert im.get_array()[0, 3] == pytest.approx(0.5)



# ----------------------------------------------------------------- teaching figures
def test_annotate_corr_ticks_at_entity_blocks(ax):
    G = _mini_map()                      # robot (3), point 101 (2), line 201 (2)
    res = P.draw_corr_matrix(G, ax=ax)
    assert res["colorbar"] is not None and res["colorbar"].ax.get_ylabel()
    # tick centres of the blocks 1-3, 4-5, 6-7 (1-based pixel centres), labelled by entity
    np.testing.assert_allclose(ax.get_xticks(), [2.0, 4.5, 6.5])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["R", "101", "201"]
    # boundary lines between the blocks, both directions
    vertical = [h for h in res["boundaries"] if h.get_xdata()[0] == h.get_xdata()[1]]
    xs = sorted({float(h.get_xdata()[0]) for h in vertical})
    assert xs == [3.5, 5.5]
    assert len(res["boundaries"]) == 4


def test_line_band_is_the_perpendicular_sigma(rng):
    x = np.array([0.3, 2.0])
    A = rng.normal(size=(2, 2))
    C = A @ A.T * 1e-3
    t = np.linspace(-3, 3, 7)
    lo, hi = P.line_band(x, C, t, alpha=0.95)
    n = np.array([np.cos(x[0]), np.sin(x[0])])
    half = (hi - lo) @ n / 2
    # Monte Carlo: the perpendicular offset of r n + t u to sampled lines
    s = rng.multivariate_normal(x, C, size=200_000)
    u = np.array([-n[1], n[0]])
    for ti, hw in zip(t, half, strict=True):
        p = x[1] * n + ti * u
        d = p @ np.array([np.cos(s[:, 0]), np.sin(s[:, 0])]) - s[:, 1]
        assert hw == pytest.approx(1.959964 * d.std(), rel=0.02)
    # the band's centre is the line
    np.testing.assert_allclose(((hi + lo) / 2) @ n, x[1])


def test_draw_line_uncertainty_spans_the_segments(ax):
    from navbook.features import ArLineFeature

    n = np.array([0.0, 1.0])                                   # alpha = pi/2, r = 1: y = 1
    f = ArLineFeature(7, [np.pi / 2, 1.0], np.diag([1e-4, 1e-3]),
                      endpoints=np.array([[[-2.0, 1.0], [0.5, 1.0]], [[1.0, 1.0], [3.0, 1.0]]]))
    band = P.draw_line_uncertainty(f, ax=ax)
    xy = _xy(band)
    assert xy[:, 0].min() == pytest.approx(-2.0) and xy[:, 0].max() == pytest.approx(3.0)
    # narrowest at the closest point (t = 0, x = 0): 1.96 sigma_r
    width = np.abs(xy @ n - 1.0)
    assert width.min() == pytest.approx(1.959964 * np.sqrt(1e-3), rel=1e-3)
    assert P.draw_line_uncertainty(ArLineFeature(8, [0, 1], np.eye(2)), ax=ax) is None


def test_draw_floor_plan_segments_path_and_optional_infinite_lines(ax):
    G = _mini_map()
    n = np.array([np.cos(-np.pi / 3), np.sin(-np.pi / 3)])
    u = np.array([-n[1], n[0]])
    G.entity(201).extras["segments"] = np.array([[2 * n - u, 2 * n + u]])
    path = np.array([[0, 0, 0], [0.5, 1.0, 0.3], [1, 2, np.pi / 6]])
    out = P.draw_floor_plan(G, path, ax=ax)
    assert out["infinite"] == [] and out["dead_reckoning"] is None
    np.testing.assert_allclose(_xy(out["path"]), path[:, :2])
    # the line is a finite segment, not an axline
    assert not any(hasattr(a, "get_xy1") for a in out["map"])
    seg = [a for a in out["map"] if isinstance(a, Line2D) and np.isnan(_xy(a)).any()]
    q = _xy(seg[0])
    np.testing.assert_allclose(q[~np.isnan(q).any(axis=1)], [2 * n - u, 2 * n + u], atol=1e-12)
    # the view holds segments, point and path, with the margin
    box = out["box"]
    pts = np.vstack([[2 * n - u, 2 * n + u], path[:, :2], [[-2, 2]]])
    assert box[0] == pytest.approx(pts[:, 0].min() - 1)
    assert box[3] == pytest.approx(pts[:, 1].max() + 1)
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_legend() is not None
    ax2 = Figure().add_subplot()
    out2 = P.draw_floor_plan(G, path, ax=ax2, infinite=True, dead_reckoning=path + 0.1)
    assert len(out2["infinite"]) >= 1
    np.testing.assert_allclose(_xy(out2["dead_reckoning"]), path[:, :2] + 0.1)


def test_draw_observations_colours_by_matching(ax):
    from navbook.features import PointFeature
    from navbook.slam import Matching, Pairing

    obs = [PointFeature(i + 1, [1.0 + i, 0.0], 0.01 * np.eye(2)) for i in range(3)]
    matching = Matching(pairings=[Pairing(observation=0, feature=0, feature_id=5, distance=0.1)],
                        new=[2], ambiguous=[1], distances=np.zeros((3, 1)),
                        candidates=np.zeros((3, 1), dtype=bool))
    pose = np.array([1.0, 2.0, np.pi / 2])
    out = P.draw_observations(obs, pose, matching, ax=ax)
    marks = {k: [a for a in v if isinstance(a, Line2D) and len(_xy(a)) == 1]
             for k, v in out.items()}
    np.testing.assert_allclose(_xy(marks["matched"][0])[0], compound(pose, [1.0, 0.0, 0.0])[:2])
    np.testing.assert_allclose(_xy(marks["ambiguous"][0])[0], compound(pose, [2.0, 0.0, 0.0])[:2])
    np.testing.assert_allclose(_xy(marks["new"][0])[0], compound(pose, [3.0, 0.0, 0.0])[:2])
    leg = P.legend_observations(ax, counts={"matched": 1, "new": 1, "ambiguous": 1})
    assert [t.get_text() for t in leg.get_texts()] == ["matched (1)", "new (1)", "ambiguous (1)"]


def test_draw_path(ax):
    P_ = np.array([[0, 0, 0], [1, 0, 0.5]])
    arts = P.draw_path(P_, ax=ax, label="estimate")
    np.testing.assert_allclose(_xy(arts[0]), P_[:, :2])
    assert arts[0].get_label() == "estimate" and len(arts) > 1
    with pytest.raises(ValueError):
        P.draw_path(np.zeros((3, 4)), ax=ax)

# -------------------------------------------------------------------------- raw data
def test_draw_raw_data_sjursflat_beacons(ax, data_dir, reference_dir):
    from navbook import io as nio
    from navbook.robots import DiffDriveRobot

    setup = data_dir / "sjursflat" / "sjursflatbeaconsetup.m"
    out = P.draw_raw_data(setup, 1, 3, ax=ax, robot_every=50)
    poses = out["poses"]
    np.testing.assert_allclose(_xy(out["path"]), poses[:, :2])
    # independent: predict step by step with the robot class, keep every pose
    exp = nio.read_setup(setup)
    r = DiffDriveRobot.from_settings(exp.robot)
    rows = [r.x]
    beacons = []
    for k, step in enumerate(nio.iter_steps(exp, 1, 3)):
        r, _, path = r.predict(step.sensors[1], exp.sensors[1].kl, exp.sensors[1].kr)
        rows.extend(path.x[1:])
        if k == 0:
            # step 1 is pure odometry in the original too
            ref = np.loadtxt(reference_dir / "sjursflat-beacons_predicted.txt")[0]
            np.testing.assert_allclose(r.x, ref[2:5], rtol=1e-9, atol=1e-12)
        for rd in step.sensors[3]:
            xws = compound(r.x, exp.sensors[3].xs)
            pts = np.column_stack([rd["data2"], rd["data3"]])
            beacons.append(np.array([compound(xws, [*p, 0])[:2] for p in pts]).reshape(-1, 2))
    np.testing.assert_allclose(poses, np.array(rows), atol=1e-12)
    np.testing.assert_allclose(_xy(out["beacons"]), np.vstack(beacons), atol=1e-12)
    assert out["scans"] is not None and len(_xy(out["scans"])) > 0
    n = len(poses)
    assert len(out["robots"]) == len(range(0, n, 50)) + (0 if (n - 1) % 50 == 0 else 1)
    assert ax.get_xlabel() == "x [m]" and ax.get_aspect() == 1.0


def test_draw_raw_data_atrium_encoders_only(ax, data_dir):
    from navbook.robots import DiffDriveRobot

    setup = data_dir / "atrium" / "atriumsetup.m"
    assert not (data_dir / "atrium" / "atrium.scn").exists()
    out = P.draw_raw_data(setup, 1, 400, ax=ax)
    assert out["scans"] is None and out["beacons"] is None
    # the readings chained step by step equal one prediction over the first 400 readings
    raw = np.loadtxt(data_dir / "atrium" / "atrium.cnt", usecols=(2, 3))[:400]
    r = DiffDriveRobot("Scout", np.zeros(3), 1e-4 * np.eye(3), 0.1, 0.1, 0.5, 2)
    _, _, path = r.predict(raw, 1e-5, 1e-5)
    np.testing.assert_allclose(out["poses"], path.x, atol=1e-9)
    assert np.ptp(out["poses"][:, 0]) > 1.0  # it moved


def test_dead_reckoning_poses_and_scan_points(data_dir):
    from navbook import io as nio
    from navbook.robots import DiffDriveRobot

    exp = nio.read_setup(data_dir / "sjursflat" / "sjursflatlinesetup.m")
    D = P.dead_reckoning_poses(exp, steps=5)
    assert D.shape == (6, 3)
    steps = nio.read_steps(exp, steps=5)
    r = DiffDriveRobot.from_settings(exp.robot)
    np.testing.assert_array_equal(D[0], r.x)
    for k, st in enumerate(steps, 1):
        r, _, _ = r.predict(st.sensors[1], exp.sensors[1].kl, exp.sensors[1].kr)
        np.testing.assert_allclose(D[k], r.x, rtol=0, atol=1e-12)
    # scans placed with a pose: pose (+) x_S (+) p, beacon-free, every point of step 1..2
    poses = np.array([[1.0, 2.0, 0.5], [-1.0, 0.0, -1.0]])
    pts = P.scan_points(exp, poses)
    want = []
    for pose, st in zip(poses, steps[:2], strict=True):
        for sid, rds in st.sensors.items():
            if sid == 1:
                continue
            xs = np.asarray(exp.sensors[sid].xs, dtype=float)
            for rd in rds:
                local = np.column_stack([rd["data2"], rd["data3"], np.zeros(len(rd["data2"]))])
                want.append(compound(compound(pose, xs), local)[:, :2])
    np.testing.assert_allclose(pts, np.vstack(want), atol=1e-12)
    assert len(P.scan_points(exp, poses, every=3)) < len(pts)


@pytest.mark.parametrize("infinite", [False, True])
def test_cli_slam_plot_is_a_floor_plan(data_dir, tmp_path, monkeypatch, infinite):
    """`navbook slam --plot`: segments, the estimated path and the robot; lines on request."""
    from navbook import cli
    from navbook.slam import run_slam

    figs = []
    real = cli._figure_writer
    monkeypatch.setattr(cli, "_figure_writer", lambda fig: (figs.append(fig), real(fig))[1])
    png = tmp_path / "map.png"
    argv = ["slam", "bakery3", "--steps", "20", "--plot", str(png), "--quiet"]
    assert cli.main(argv + (["--infinite"] if infinite else [])) == 0
    assert png.stat().st_size > 10_000
    (ax,) = figs[0].axes
    res = run_slam(data_dir / "bakery" / "bakery3setup.m", 1, 20)
    (path,) = [h for h in ax.lines if h.get_label() == "SLAM estimate"]
    assert len(path.get_xydata()) == 20
    np.testing.assert_allclose(path.get_xydata()[-1], res.map.x[0:2], atol=1e-12)
    axlines = [h for h in ax.get_children() if hasattr(h, "get_xy1")]
    segs = [h for h in ax.lines if np.isnan(_xy(h)).any()]
    assert len(segs) == len(res.map)             # every line as its observed segments
    infinite_lines = [h for h in ax.lines if len(_xy(h)) == 2 and h.get_color() == "0.8"]
    assert not axlines
    if not infinite:
        assert not infinite_lines
    else:                           # each a map line, clipped to the view (axisvec)
        assert 0 < len(infinite_lines) <= len(res.map)
        lines = [(np.array([np.cos(e.x[0]), np.sin(e.x[0])]), e.x[1]) for e in res.map]
        for h in infinite_lines:
            assert any(np.allclose(_xy(h) @ n, r, atol=1e-9) for n, r in lines)
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
