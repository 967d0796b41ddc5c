"""Drawing: the toolbox's figures in matplotlib.

Toolbox counterparts: ``lib/drawarrow``, ``drawellipse``, ``drawlabel``,
``drawprobellipse``, ``drawrawdata``, ``drawreference``, ``drawrobot``,
``drawroundedrect``, ``drawtransform`` (manual 2.1.4-2.1.12), the ``draw`` methods of
``@pointfeature``, ``@arlinefeature``, ``@map`` and ``@robotdd`` (2.7.4, 2.8.5, 2.9.3,
2.11.3) and ``@map/drawcorr`` (2.9.4); exact rules in ``spec/ALGORITHMS.md`` section 9.

Conventions shared by every function here:

- ``ax=None`` draws into the current axes (:func:`matplotlib.pyplot.gca`); pass an
  :class:`~matplotlib.axes.Axes` to stay clear of pyplot's global state.
- All geometry is in metres and radians, poses are ``(x, y, theta)``.
- Every function returns the artists it added (one artist or a list), and accepts
  matplotlib style keywords (``linewidth``, ``linestyle``, ``alpha``, ``zorder``, ...)
  that are applied to all of them; ``color`` takes a name or an ``(r, g, b)`` triple as
  the toolbox does.
- Nothing calls ``plt.show()``; nothing changes the axes limits or aspect unless the
  docstring says so.

Beyond the toolbox: :func:`draw_map` with ``segments=True`` draws each line feature as
the finite segments observed on it (from ``extras["segments"]`` of the map entity, or
``extras["endpoints"]`` as :mod:`navbook.slam` keeps them, a ``(k, 2, 2)`` array of
world-frame endpoints) instead of an infinite line, which turns a
"dish of uncooked spaghetti" (manual 1.3) into a floor plan.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.font_manager import FontProperties
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import PathPatch, Polygon
from matplotlib.path import Path
from matplotlib.textpath import TextPath
from matplotlib.transforms import Affine2D
from numpy.typing import ArrayLike, NDArray

from navbook.registry import Registry, _same_definition
from navbook.stats import chi2inv

__all__ = [
    "draw_arrow",
    "draw_ellipse",
    "draw_prob_ellipse",
    "prob_ellipse_axes",
    "draw_label",
    "draw_reference",
    "draw_robot",
    "draw_rounded_rect",
    "draw_transform",
    "draw_feature",
    "draw_map",
    "draw_corr",
    "draw_corr_matrix",
    "annotate_corr",
    "correlation_coefficients",
    "draw_floor_plan",
    "draw_path",
    "draw_observations",
    "legend_observations",
    "draw_line_uncertainty",
    "line_band",
    "draw_raw_data",
    "dead_reckoning_poses",
    "scan_points",
    "clip_line",
    "register_feature_drawer",
    "register_drawer",
    "drawer_for",
    "Drawer",
    "DRAWERS",
    "label_path",
    "rounded_rect_points",
    "transform_curve",
]

# drawrobot's constants (toolbox lib/drawrobot.m), in metres.
ROBOT_DEFAULT_TYPE = 2
ROBOT_DEFAULT_WIDTH = 0.4  # B: distance of the wheels, along y of {R}
ROBOT_DEFAULT_LENGTH = 0.6  # L = B + 0.2, along x of {R}
_WHEEL_THICKNESS = 0.03
_WHEEL_DIAMETER = 0.2
_RECT_ROUNDNESS = 0.04
_ROBOT_ARROW_HEAD = 0.09
_CROSS_SIZE = 0.1

_LABEL_FONT = FontProperties(family="DejaVu Sans Mono")
_PATCH_ONLY_BAD = ("marker", "markersize", "markeredgecolor", "markerfacecolor",
                   "markeredgewidth", "markevery", "ms", "mec", "mfc", "mew",
                   "drawstyle", "ds", "dash_capstyle", "solid_capstyle",
                   "dash_joinstyle", "solid_joinstyle")


# --------------------------------------------------------------------------- helpers
def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.gca()


def _pose(x: ArrayLike, name: str = "x", need_theta: bool = True) -> NDArray[np.float64]:
    a = np.asarray(x, dtype=float).ravel()
    n = 3 if need_theta else 2
    if a.size < n:
        raise ValueError(f"{name} must have at least {n} elements (x, y{', theta' * need_theta}),"
                         f" got {a.size}")
    if not np.isfinite(a[:n]).all():
        raise ValueError(f"{name} contains NaN or inf: {a.tolist()}")
    return a[:3] if need_theta else a[:2]


def _rot(theta: float) -> NDArray[np.float64]:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _to_world(pose: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points ``(m, 2)`` given in the frame at ``pose`` -> drawing frame."""
    return pts @ _rot(pose[2]).T + pose[:2]


def _patch_kw(kw: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in kw.items() if k not in _PATCH_ONLY_BAD}


def _line(ax: Axes, pts: ArrayLike, color: Any, **kw: Any) -> Line2D:
    p = np.asarray(pts, dtype=float).reshape(-1, 2)
    (h,) = ax.plot(p[:, 0], p[:, 1], color=color, **kw)
    return h


def _polygon(ax: Axes, pts: NDArray[np.float64], color: Any, filled: bool,
             **kw: Any) -> Polygon:
    kw = _patch_kw(kw)
    kw.setdefault("edgecolor", color)
    kw.setdefault("facecolor", color if filled else "none")
    p = Polygon(pts, closed=True, **kw)
    ax.add_patch(p)
    return p


def _tex(label: str) -> str:
    """MATLAB TeX subscripts (``'x_W_R'``) -> matplotlib mathtext (``'$x_{WR}$'``)."""
    if "_" not in label or "$" in label:
        return label
    head, *subs = label.split("_")
    return f"${head}_{{{''.join(subs)}}}$"


# ------------------------------------------------------------------------ primitives
def _head_points(tip: NDArray[np.float64], direction: float, size: float) -> NDArray[np.float64]:
    """Arrow head triangle ``(3, 2)``: left base corner, tip, right base corner."""
    half = 0.4 * size
    local = np.array([[-size, half], [0.0, 0.0], [-size, -half]])
    return local @ _rot(direction).T + tip


def draw_arrow(xs: ArrayLike, xe: ArrayLike, filled: bool = False, head_size: float = 0.1,
               color: Any = "k", ax: Axes | None = None, **kw: Any) -> list[Artist]:
    """Draw an arrow from ``xs`` to ``xe``.

    Toolbox name: ``drawarrow(xs, xe, filled, hsize, color)`` (manual 2.1.4).

    Parameters
    ----------
    xs, xe : array_like, shape (2,) or (3,)
        Start and end; only the first two elements (x, y in m) are used.
    filled : bool
        Filled (a patch) or open (two strokes) head.
    head_size : float
        Length of the head in m (its width is 0.8 times that).
    color : color
    ax : Axes, optional
    **kw
        Style keywords for the shaft and the head.

    Returns
    -------
    list of Artist
        ``[shaft (Line2D), head (Polygon if filled, else Line2D)]``.
    """
    ax = _axes(ax)
    a = _pose(xs, "xs", need_theta=False)
    b = _pose(xe, "xe", need_theta=False)
    if head_size < 0:
        raise ValueError(f"head_size must be >= 0 m, got {head_size}")
    d = b - a
    direction = float(np.arctan2(d[1], d[0])) if np.any(d) else 0.0
    shaft = _line(ax, np.vstack([a, b]), color, **kw)
    head_pts = _head_points(b, direction, head_size)
    if filled:  # a dashed outline would fray the filled head
        head: Artist = _polygon(ax, head_pts, color, True, **{**kw, "linestyle": "-"})
    else:
        head = _line(ax, head_pts, color, **kw)
    return [shaft, head]


def _ellipse_points(x: NDArray[np.float64], a: float, b: float, n: int) -> NDArray[np.float64]:
    t = np.linspace(0.0, 2.0 * np.pi, n + 1)
    local = np.column_stack([a * np.cos(t), b * np.sin(t)])
    return _to_world(x, local)


def draw_ellipse(x: ArrayLike, a: float, b: float, color: Any = "k", ax: Axes | None = None,
                 n: int = 100, **kw: Any) -> Line2D:
    """Draw an ellipse with half axes ``a`` and ``b`` centred at a pose.

    Toolbox name: ``drawellipse(x, a, b, color)`` (manual 2.1.5).

    Parameters
    ----------
    x : array_like, shape (3,)
        Centre and inclination ``(x, y, theta)``; ``theta`` is the inclination of the
        half axis ``a`` (whether ``a`` is the larger one or not).
    a, b : float
        Half axes in m, ``>= 0``.
    color : color
    ax : Axes, optional
    n : int
        Number of segments of the closed polyline.
    **kw
        Line style keywords.

    Returns
    -------
    Line2D
        The closed contour (``n + 1`` points, first == last).
    """
    ax = _axes(ax)
    p = _pose(x)
    if a < 0 or b < 0 or not np.isfinite([a, b]).all():
        raise ValueError(f"half axes must be finite and >= 0 m, got a={a}, b={b}")
    return _line(ax, _ellipse_points(p, float(a), float(b), int(n)), color, **kw)


def prob_ellipse_axes(C: ArrayLike, alpha: float = 0.95) -> tuple[float, float, float]:
    """Half axes and inclination of the ``alpha`` iso-probability ellipse of ``C``.

    The rule of the toolbox's ``drawprobellipse`` (``spec/ALGORITHMS.md`` section 9):
    unscaled half axes ``sqrt(1/2 (sxx + syy +- sqrt((sxx - syy)^2 + 4 sxy^2)))`` (a
    negative radicand gives 0, so an indefinite or negative-definite ``C`` collapses the
    ellipse to a line or a point), scaled by ``sqrt(chi2inv(alpha, 2))``; inclination
    ``1/2 atan(2 sxy / (sxx - syy))``, and the axes are swapped when ``sxx < syy``.

    Parameters
    ----------
    C : array_like, shape (2, 2) or larger
        Covariance; only the upper-left 2x2 block is used.
    alpha : float
        Probability level in (0, 1).

    Returns
    -------
    a, b : float
        Half axes in m; ``a`` lies along the inclination.
    angle : float
        Inclination of ``a`` in rad, in ``[-pi/4, pi/4]``.
    """
    M = np.asarray(C, dtype=float)
    if M.ndim != 2 or M.shape[0] < 2 or M.shape[1] < 2:
        raise ValueError(f"C must be a 2x2 (or 3x3) covariance matrix, got shape {M.shape}")
    sxx, syy, sxy = float(M[0, 0]), float(M[1, 1]), float(M[0, 1])
    if not np.isfinite([sxx, syy, sxy]).all():
        raise ValueError(f"C contains NaN or inf: {M.tolist()}")
    root = np.sqrt((sxx - syy) ** 2 + 4.0 * sxy**2)
    a = np.sqrt(max(0.5 * (sxx + syy + root), 0.0))
    b = np.sqrt(max(0.5 * (sxx + syy - root), 0.0))
    k = np.sqrt(chi2inv(alpha, 2))
    a, b = a * k, b * k
    if sxx < syy:
        a, b = b, a
    if sxx != syy:
        angle = 0.5 * np.arctan(2.0 * sxy / (sxx - syy))
    elif sxy == 0:
        angle = 0.0
    else:
        angle = np.pi / 4 if sxy > 0 else -np.pi / 4
    return float(a), float(b), float(angle)


def draw_prob_ellipse(x: ArrayLike, C: ArrayLike, alpha: float = 0.95, color: Any = "k",
                      ax: Axes | None = None, n: int = 100, **kw: Any) -> Line2D:
    """Draw the iso-probability ellipse of a bivariate Gaussian.

    Toolbox name: ``drawprobellipse(x, C, alpha, color)`` (manual 2.1.7). The geometry is
    :func:`prob_ellipse_axes`; when one half axis is 0 (``C`` not positive definite) the
    ellipse collapses to the line segment of the other axis, which is drawn instead.

    Parameters
    ----------
    x : array_like, shape (2,) or (3,)
        Mean ``(x, y)`` in m; a third element is ignored.
    C : array_like, shape (2, 2) or (3, 3)
        Covariance; the upper-left 2x2 block is used.
    alpha : float
        Probability level, e.g. 0.95.
    color : color
    ax : Axes, optional
    n : int
        Number of segments of the ellipse.
    **kw
        Line style keywords.

    Returns
    -------
    Line2D
        The closed contour, or a two-point segment for a degenerate ``C``.
    """
    ax = _axes(ax)
    c = _pose(x, "x", need_theta=False)
    a, b, angle = prob_ellipse_axes(C, alpha)
    pose = np.array([c[0], c[1], angle])
    if a == 0.0 or b == 0.0:
        half = max(a, b)
        ang = angle if a >= b else angle + np.pi / 2
        u = half * np.array([np.cos(ang), np.sin(ang)])
        return _line(ax, np.vstack([c - u, c + u]), color, **kw)
    return _line(ax, _ellipse_points(pose, a, b, int(n)), color, **kw)


_CAP_HEIGHT: float | None = None


def _cap_height() -> float:
    global _CAP_HEIGHT
    if _CAP_HEIGHT is None:
        _CAP_HEIGHT = float(TextPath((0, 0), "H", size=1.0, prop=_LABEL_FONT).get_extents().y1)
    return _CAP_HEIGHT


def label_path(x: ArrayLike, text: str, scale: float = 1.0, offset: float = 0.0) -> Path:
    """The outline of ``text`` placed as :func:`draw_label` places it (data coordinates)."""
    p = _pose(x)
    if scale <= 0:
        raise ValueError(f"scale (letter height in m) must be > 0, got {scale}")
    tp = TextPath((0, 0), text, size=1.0, prop=_LABEL_FONT)
    k = scale / _cap_height()
    tr = Affine2D().scale(k).translate(offset, offset).rotate(p[2]).translate(p[0], p[1])
    return tr.transform_path(tp)


def draw_label(x: ArrayLike, text: str, scale: float = 1.0, offset: float = 0.0,
               color: Any = "k", ax: Axes | None = None, **kw: Any) -> PathPatch | None:
    """Draw text that scales with the data, its capital letters ``scale`` m high.

    Toolbox name: ``drawlabel(x, str, scale, offset, color)`` (manual 2.1.6). The original
    strokes a few OCR-like glyphs (digits and W R S E F M P); here any text is drawn with
    the outlines of DejaVu Sans Mono (:class:`matplotlib.textpath.TextPath`), scaled so
    that the cap height is ``scale`` m. The baseline starts at ``offset`` m along the
    local x and y axes of the pose and runs along ``theta``.

    Parameters
    ----------
    x : array_like, shape (3,)
        Pose ``(x, y, theta)`` of the text.
    text : str
    scale : float
        Letter (cap) height in m.
    offset : float
        Shift of the text's lower-left corner in m, in +x and +y of the pose's frame.
    color : color
    ax : Axes, optional
    **kw
        Patch style keywords (``linewidth`` thickens the letters).

    Returns
    -------
    PathPatch or None
        The text outline in data coordinates; ``None`` for an empty ``text``.
    """
    ax = _axes(ax)
    if not text:
        _pose(x)
        return None
    path = label_path(x, text, scale, offset)
    kw = _patch_kw(kw)
    kw.setdefault("facecolor", color)
    kw.setdefault("edgecolor", color)
    kw.setdefault("linewidth", 0.0)
    patch = PathPatch(path, **kw)
    ax.add_patch(patch)
    return patch


def draw_reference(x: ArrayLike, label: str = "", size: float = 1.0, color: Any = "k",
                   ax: Axes | None = None, **kw: Any) -> list[Artist]:
    """Draw a coordinate frame: two arrows of length ``size`` and a label.

    Toolbox name: ``drawreference(x, label, size, color)`` (manual 2.1.9).

    Parameters
    ----------
    x : array_like, shape (3,)
        Pose of the frame ``(x, y, theta)``.
    label : str
        Frame name, drawn with :func:`draw_label` (cap height ``size/4``) in the
        quadrant between the axes; empty for none.
    size : float
        Length of the axes in m.
    color : color
    ax : Axes, optional
    **kw
        Style keywords for all parts.

    Returns
    -------
    list of Artist
        x-axis shaft and head, y-axis shaft and head, then the label if any.
    """
    ax = _axes(ax)
    p = _pose(x)
    if size <= 0:
        raise ValueError(f"size must be > 0 m, got {size}")
    o = p[:2]
    ex = _to_world(p, np.array([[size, 0.0]]))[0]
    ey = _to_world(p, np.array([[0.0, size]]))[0]
    hs = 0.2 * size
    out: list[Artist] = []
    out += draw_arrow(o, ex, True, hs, color, ax=ax, **kw)
    out += draw_arrow(o, ey, True, hs, color, ax=ax, **kw)
    lab = draw_label(p, label, 0.25 * size, 0.12 * size, color, ax=ax, **kw)
    if lab is not None:
        out.append(lab)
    return out


def rounded_rect_points(x: ArrayLike, w: float, h: float, r: float = 0.0,
                        n_arc: int = 10) -> NDArray[np.float64]:
    """Outline ``(m, 2)`` of the rounded rectangle of :func:`draw_rounded_rect`."""
    p = _pose(x)
    if w < 0 or h < 0 or r < 0:
        raise ValueError(f"w, h and r must be >= 0 m, got w={w}, h={h}, r={r}")
    if 2 * r > min(w, h) * (1 + 1e-12):
        raise ValueError(f"2r = {2 * r} must not exceed the smaller of w = {w} and h = {h}")
    cx, cy = w / 2 - r, h / 2 - r
    pts = []
    for (sx, sy), start in zip([(1, 1), (-1, 1), (-1, -1), (1, -1)],
                               [0.0, np.pi / 2, np.pi, 1.5 * np.pi], strict=True):
        if r > 0:
            t = np.linspace(start, start + np.pi / 2, n_arc + 1)
            pts.append(np.column_stack([sx * cx + r * np.cos(t), sy * cy + r * np.sin(t)]))
        else:
            pts.append(np.array([[sx * cx, sy * cy]]))
    return _to_world(p, np.vstack(pts))


def draw_rounded_rect(x: ArrayLike, w: float, h: float, r: float = 0.0, filled: bool = False,
                      color: Any = "k", ax: Axes | None = None, **kw: Any) -> Polygon:
    """Draw a rectangle with rounded corners centred at a pose.

    Toolbox name: ``drawroundedrect(x, w, h, r, filled, color)`` (manual 2.1.11).

    Parameters
    ----------
    x : array_like, shape (3,)
        Centre and orientation; ``w`` runs along ``theta``, ``h`` across it.
    w, h : float
        Width and height in m.
    r : float
        Corner radius in m; ``2 r <= min(w, h)`` (the manual states the inequality the
        wrong way round); ``2 r = w = h`` is a circle.
    filled : bool
        Fill with ``color`` or draw the contour only.
    color : color
    ax : Axes, optional
    **kw
        Patch style keywords.

    Returns
    -------
    Polygon
        The closed outline in data coordinates.
    """
    ax = _axes(ax)
    return _polygon(ax, rounded_rect_points(x, w, h, r), color, bool(filled), **kw)


def draw_robot(x: Any, formtype: int | None = None, width: float | None = None,
               length: float | None = None, *, color: Any = "k", ids: bool = False,
               contour: bool = True, ax: Axes | None = None, **kw: Any) -> list[Artist]:
    """Draw a robot whose frame {R} sits at the centre of the wheelbase, x forward.

    Toolbox names: ``drawrobot(x, color, type, w, l)`` (manual 2.1.10) and
    ``robotdd/draw(r, ids, color, contour)`` (2.11.3).

    Form types: 0 a cross; 1 a wheel pair with axle and heading arrow; 2 as 1 in a round
    contour; 3 a round contour with a heading line; 4 as 1 in a rectangular contour;
    5 a rectangular contour with a heading line.

    Parameters
    ----------
    x : array_like, shape (3,), or a robot
        The pose ``(x, y, theta)``, or a robot object (e.g.
        :class:`navbook.robots.DiffDriveRobot`) with attributes ``x`` (its pose) and
        optionally ``formtype``, ``id`` and ``name``.
    formtype : int, optional
        0..5; default the robot's ``formtype``, else 2.
    width, length : float, optional
        Robot width (across, wheel distance) and length (along ``theta``) in m; default
        0.4 and 0.6 (the toolbox's constants), for a robot object its wheelbase ``b``
        and ``b + 0.2``.
    color : color
    ids : bool
        Write the robot's id next to it (robots only).
    contour : bool
        ``False`` draws the cross of form type 0 (``robotdd/draw``'s flag).
    ax : Axes, optional
    **kw
        Style keywords for all parts.

    Returns
    -------
    list of Artist
        Type 0: the two strokes of the cross; 1: left wheel, right wheel, axle, arrow
        shaft and head; 2, 4: those plus the contour; 3, 5: contour and heading line;
        then the id text when ``ids``.
    """
    ax = _axes(ax)
    robot = None
    if not isinstance(x, np.ndarray | list | tuple) and hasattr(x, "x"):
        robot = x
        pose = _pose(robot.x)
        if formtype is None:
            formtype = getattr(robot, "formtype", None)
        b = getattr(robot, "b", None)
        if width is None and b is not None:
            width = float(b)
            if length is None:
                length = width + 0.2
    else:
        pose = _pose(x)
    if formtype is None:
        formtype = ROBOT_DEFAULT_TYPE
    if not contour:
        formtype = 0
    B = ROBOT_DEFAULT_WIDTH if width is None else float(width)
    L = ROBOT_DEFAULT_LENGTH if length is None else float(length)
    if B <= 0 or L <= 0:
        raise ValueError(f"width and length must be > 0 m, got {B}, {L}")
    ft = int(formtype)
    th = pose[2]
    T = pose[:2]
    out: list[Artist] = []

    def wheels_axle_arrow(arrow_len: float) -> None:
        left = np.array([*(T + B / 2 * np.array([-np.sin(th), np.cos(th)])), th])
        right = np.array([*(T - B / 2 * np.array([-np.sin(th), np.cos(th)])), th])
        for wp in (left, right):
            out.append(draw_rounded_rect(wp, _WHEEL_DIAMETER, _WHEEL_THICKNESS,
                                         _WHEEL_THICKNESS / 2, True, color, ax=ax, **kw))
        half = B / 2 - _WHEEL_THICKNESS / 2
        out.append(_line(ax, _to_world(pose, np.array([[0.0, -half], [0.0, half]])), color,
                         **kw))
        tip = _to_world(pose, np.array([[arrow_len, 0.0]]))[0]
        out.extend(draw_arrow(T, tip, True, _ROBOT_ARROW_HEAD, color, ax=ax, **kw))

    radius = (B + _WHEEL_THICKNESS) / 2
    heading_kw = {"linewidth": 2.0, **kw}
    if ft == 0:
        cs = _CROSS_SIZE
        out.append(_line(ax, _to_world(pose, np.array([[cs, 0.0], [-cs, 0.0]])), color, **kw))
        out.append(_line(ax, _to_world(pose, np.array([[0.0, -cs], [0.0, cs]])), color, **kw))
    elif ft == 1:
        wheels_axle_arrow(L / 2)
    elif ft == 2:
        wheels_axle_arrow(radius)
        out.append(draw_ellipse(pose, radius, radius, color, ax=ax, **kw))
    elif ft == 3:
        out.append(draw_ellipse(pose, radius, radius, color, ax=ax, **kw))
        out.append(_line(ax, _to_world(pose, np.array([[0.0, 0.0], [radius, 0.0]])), color,
                         **heading_kw))
    elif ft == 4:
        wheels_axle_arrow(L / 2)
        out.append(draw_rounded_rect(pose, L, B, _RECT_ROUNDNESS, False, color, ax=ax, **kw))
    elif ft == 5:
        out.append(draw_rounded_rect(pose, L, B, _RECT_ROUNDNESS, False, color, ax=ax, **kw))
        out.append(_line(ax, _to_world(pose, np.array([[0.0, 0.0], [L / 2, 0.0]])), color,
                         **heading_kw))
    else:
        raise ValueError(f"formtype must be an integer 0..5, got {formtype!r}")
    if ids and robot is not None:
        rid = getattr(robot, "id", None)
        if rid is not None:
            d = 0.5 * max(B, L)
            out.append(ax.text(T[0] + d, T[1] + d, str(rid), color=color, fontsize=8,
                               clip_on=True))
    return out


def transform_curve(xs: ArrayLike, xe: ArrayLike, shape: str = "/",
                    n: int = 60) -> NDArray[np.float64]:
    """Points ``(n + 1, 2)`` of :func:`draw_transform`'s curve from ``xs`` to ``xe``.

    With the chord ``d = xe - xs`` and its left normal ``m``, the curve is
    ``xs + t d + f(t) |d| m`` for ``t`` in [0, 1]: ``'('`` ``f = 0.2 sin(pi t)`` (bulges
    left), ``')'`` ``f = -0.2 sin(pi t)``, ``'/'`` ``f = -0.1 sin(2 pi t)`` (an S: first
    right, then left), ``'\\'`` ``f = 0.1 sin(2 pi t)`` (a Z, the mirror image).
    """
    a = _pose(xs, "xs", need_theta=False)
    b = _pose(xe, "xe", need_theta=False)
    d = b - a
    m = np.array([-d[1], d[0]])
    t = np.linspace(0.0, 1.0, n + 1)
    if shape == "(":
        f = 0.2 * np.sin(np.pi * t)
    elif shape == ")":
        f = -0.2 * np.sin(np.pi * t)
    elif shape == "/":
        f = -0.1 * np.sin(2 * np.pi * t)
    elif shape == "\\":
        f = 0.1 * np.sin(2 * np.pi * t)
    else:
        raise ValueError(f"shape must be one of '/', '\\\\', '(', ')'; got {shape!r}")
    pts = a + np.outer(t, d) + np.outer(f, m)
    pts[0], pts[-1] = a, b
    return pts


def draw_transform(xs: ArrayLike, xe: ArrayLike, shape: str = "/", label: str = "",
                   color: Any = "k", ax: Axes | None = None, head_size: float | None = None,
                   fontsize: float = 10.0, **kw: Any) -> list[Artist]:
    """Draw a curved arrow illustrating the spatial relationship from ``xs`` to ``xe``.

    Toolbox name: ``drawtransform(xs, xe, shape, label, color)`` (manual 2.1.12).

    Parameters
    ----------
    xs, xe : array_like, shape (2,) or (3,)
        Start and end locations (only x, y in m are used).
    shape : {'/', '\\\\', '(', ')'}
        S-shape, Z-shape, left arc, right arc (see :func:`transform_curve`).
    label : str
        Text next to the curve, at its largest bulge, on the outer side; MATLAB TeX
        subscripts such as ``'x_W_R'`` are rendered as ``x_{WR}``. Empty for none.
    color : color
    ax : Axes, optional
    head_size : float, optional
        Arrow head length in m; default a tenth of the chord, at most 0.15 m.
    fontsize : float
        Label size in points.
    **kw
        Line style keywords for the curve and the head.

    Returns
    -------
    list of Artist
        ``[curve (Line2D), head (Polygon)]`` plus the label ``Text`` if any.
    """
    ax = _axes(ax)
    pts = transform_curve(xs, xe, shape)
    d = pts[-1] - pts[0]
    L = float(np.hypot(*d))
    hs = min(0.1 * L, 0.15) if head_size is None else float(head_size)
    curve = _line(ax, pts, color, **kw)
    tang = pts[-1] - pts[-2]
    direction = float(np.arctan2(tang[1], tang[0])) if np.any(tang) else 0.0
    head = _polygon(ax, _head_points(pts[-1], direction, hs), color, True,
                    **{**kw, "linestyle": "-"})
    out: list[Artist] = [curve, head]
    if label:
        m = np.array([-d[1], d[0]]) / L if L > 0 else np.zeros(2)
        if shape in "()":
            i, side = len(pts) // 2, (1.0 if shape == "(" else -1.0)
        else:
            i, side = len(pts) // 4, (-1.0 if shape == "/" else 1.0)
        off = side * m * 1.1 * fontsize  # points, away from the bulge
        out.append(ax.annotate(_tex(label), tuple(pts[i]), xytext=tuple(off),
                               textcoords="offset points", color=color, fontsize=fontsize,
                               ha="center", va="center", clip_on=True))
    return out


# ------------------------------------------------------------------ features and maps
def clip_line(alpha: float, r: float, box: ArrayLike) -> NDArray[np.float64] | None:
    """Clip the infinite line ``x cos(alpha) + y sin(alpha) = r`` to a box.

    Parameters
    ----------
    alpha, r : float
        The line in rad and m.
    box : array_like, shape (4,)
        ``[xmin, xmax, ymin, ymax]`` in m (the toolbox's ``axisvec`` layout).

    Returns
    -------
    ndarray, shape (2, 2), or None
        The two endpoints of the visible part, or ``None`` when the line misses the box.
    """
    xmin, xmax, ymin, ymax = (float(v) for v in np.asarray(box, dtype=float).ravel()[:4])
    if not (xmin < xmax and ymin < ymax):
        raise ValueError(f"box must be [xmin, xmax, ymin, ymax] with min < max, got {box!r}")
    n = np.array([np.cos(alpha), np.sin(alpha)])
    u = np.array([-n[1], n[0]])
    p0 = r * n
    lo, hi = -np.inf, np.inf
    for k, (bmin, bmax) in enumerate(((xmin, xmax), (ymin, ymax))):
        if abs(u[k]) < 1e-15:
            if not bmin <= p0[k] <= bmax:
                return None
            continue
        t1, t2 = (bmin - p0[k]) / u[k], (bmax - p0[k]) / u[k]
        lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
    if lo > hi:
        return None
    return np.vstack([p0 + lo * u, p0 + hi * u])


def _frame_pose(frame: Any) -> NDArray[np.float64] | None:
    if frame is None or isinstance(frame, str):
        return None
    return _pose(frame, "frame")


def _point_in_frame(x: NDArray[np.float64], C: NDArray[np.float64],
                    pose: NDArray[np.float64] | None):
    if pose is None:
        return x, C
    R = _rot(pose[2])
    return R @ x + pose[:2], R @ C @ R.T


def _line_in_frame(x: NDArray[np.float64], pose: NDArray[np.float64] | None):
    if pose is None:
        return float(x[0]), float(x[1])
    beta = x[0] + pose[2]
    return float(beta), float(x[1] + pose[0] * np.cos(beta) + pose[1] * np.sin(beta))


def _id_text(ax: Axes, xy: ArrayLike, fid: Any, color: Any, fontsize: float = 8.0) -> Artist:
    p = np.asarray(xy, dtype=float)
    return ax.annotate(str(fid), (p[0], p[1]), xytext=(3, 3), textcoords="offset points",
                       color=color, fontsize=fontsize, clip_on=True)


def _view_box(ax: Axes) -> NDArray[np.float64]:
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    return np.array([min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1)])


def _draw_point(feature: Any, ax: Axes, pose, ids, ellipse, alpha, color, kw) -> list[Artist]:
    x = np.asarray(feature.x, dtype=float)[:2]
    C = np.asarray(feature.C, dtype=float)[:2, :2]
    x, C = _point_in_frame(x, C, pose)
    mkw = {"marker": "+", "markersize": 8, "markeredgewidth": 1.5, "linestyle": "none", **kw}
    out: list[Artist] = [_line(ax, x, color, **mkw)]
    if ellipse:
        lkw = {k: v for k, v in kw.items() if not k.startswith("marker")}
        out.append(draw_prob_ellipse(x, C, alpha, color, ax=ax, **lkw))
    if ids and getattr(feature, "id", None) is not None:
        out.append(_id_text(ax, x, feature.id, color))
    return out


def _project_on_line(pts: NDArray[np.float64], alpha: float, r: float) -> NDArray[np.float64]:
    n = np.array([np.cos(alpha), np.sin(alpha)])
    return pts - np.outer(pts @ n - r, n)


def _draw_arline(feature: Any, ax: Axes, pose, ids, segments, axisvec, color, kw,
                 seg_world: NDArray[np.float64] | None = None) -> list[Artist]:
    alpha, r = _line_in_frame(np.asarray(feature.x, dtype=float), pose)
    lkw = {k: v for k, v in kw.items() if not k.startswith("marker")}
    out: list[Artist] = []
    segs = seg_world
    if segs is None and segments:
        e = getattr(feature, "endpoints", None)
        if e is not None and len(e):
            e = np.asarray(e, dtype=float).reshape(-1, 2, 2)
            segs = e if pose is None else _to_world(pose, e.reshape(-1, 2)).reshape(-1, 2, 2)
    if segments and segs is not None and len(segs):
        proj = _project_on_line(np.asarray(segs, dtype=float).reshape(-1, 2), alpha, r)
        proj = proj.reshape(-1, 2, 2)
        xs = np.full((len(proj), 3), np.nan)
        ys = np.full((len(proj), 3), np.nan)
        xs[:, :2], ys[:, :2] = proj[:, :, 0], proj[:, :, 1]
        (h,) = ax.plot(xs.ravel(), ys.ravel(), color=color, **lkw)
        out.append(h)
        longest = proj[int(np.argmax(np.linalg.norm(proj[:, 1] - proj[:, 0], axis=1)))]
        anchor = longest.mean(axis=0)
    else:
        n = np.array([np.cos(alpha), np.sin(alpha)])
        u = np.array([-n[1], n[0]])
        p0 = r * n
        if axisvec is not None:
            seg = clip_line(alpha, r, axisvec)
            if seg is None:
                return out
            out.append(_line(ax, seg, color, **lkw))
            anchor = seg.mean(axis=0)
        else:
            out.append(ax.axline(tuple(p0), tuple(p0 + u), color=color, **lkw))
            seg = clip_line(alpha, r, _view_box(ax))
            anchor = seg.mean(axis=0) if seg is not None else p0
    if ids and getattr(feature, "id", None) is not None:
        out.append(_id_text(ax, anchor, feature.id, color))
    return out


@dataclass(frozen=True)
class Drawer:
    """How this module draws one kind of entity (a feature type or a robot type).

    Registered in :data:`DRAWERS` under the class's ``kind`` and found by class: an
    object is drawn by the drawer of the first class in its MRO that has one, so a
    subclass without a drawer of its own is drawn as its base class.

    Attributes
    ----------
    draw : callable
        ``draw(obj, ax, frame=None, ids=True, color='k', **kw) -> list[Artist]``
        (:func:`draw_feature`); it also receives the keywords named in ``options``.
    options : tuple of str
        Which of :func:`draw_feature`'s ``ellipse``, ``alpha``, ``segments``, ``axisvec``
        ``draw`` takes (default none: a drawer of :func:`register_feature_drawer`).
    in_map : callable, optional
        ``in_map(obj, extras, ax, style) -> list[Artist]``: how :func:`draw_map` draws it
        (``style``: ``ids``, ``ellipses``, ``alpha``, ``segments``, ``axisvec``,
        ``color``, ``kw``); default: ``draw`` as :func:`draw_feature` calls it.
    late : bool
        :func:`draw_map` draws it after setting the axes limits (a line spanning the view).
    extent : callable, optional
        ``extent(obj, extras) -> (k, 2) world points or None``: what a floor plan's
        default view must include (besides observed segments).
    infinite : callable, optional
        ``infinite(obj, ax, box) -> list[Artist]``: the faint infinite form of
        :func:`draw_floor_plan` (``infinite=True``).
    band : callable, optional
        ``band(obj, segments, ax) -> Artist or None``: the uncertainty band of
        :func:`draw_floor_plan` (``uncertainty=True``).
    """

    draw: Callable[..., list[Artist]]
    options: tuple[str, ...] = ()
    in_map: Callable[..., list[Artist]] | None = None
    late: bool = False
    extent: Callable[[Any, dict[str, Any]], Any] | None = None
    infinite: Callable[..., list[Artist]] | None = None
    band: Callable[..., Any] | None = None


#: The drawers by entity kind (a :class:`navbook.registry.Registry`: one case rule, an
#: error on a duplicate kind, :class:`navbook.registry.UnknownNameError` on lookup).
DRAWERS: Registry[Drawer] = Registry("drawer")


def register_drawer(kind: str, drawer: Drawer, *, replace: bool = False) -> Drawer:
    """Register a :class:`Drawer` for the entities of ``kind`` (a class's ``kind``).

    Registering a drawer whose ``draw`` is the same function again, or a re-definition
    of it (a re-run notebook cell), needs no ``replace``.
    """
    if not isinstance(drawer, Drawer):
        raise TypeError(f"drawer must be a navbook.plotting.Drawer, got {drawer!r}")
    old = DRAWERS.get(kind, None)
    same = old is not None and _same_definition(old.draw, drawer.draw)
    return DRAWERS.register(kind, drawer, replace=replace or same)


def register_feature_drawer(kind: str, fn: Callable[..., list[Artist]], *,
                            replace: bool = False) -> None:
    """Teach :func:`draw_feature` and :func:`draw_map` a new feature kind.

    Parameters
    ----------
    kind : str
        The feature class's ``kind``.
    fn : callable
        ``fn(feature, ax, frame=None, ids=True, color='k', **kw) -> list[Artist]``.
    replace : bool
        Allow replacing the drawer of a kind drawn by another function (also a built-in
        one, ``'point'``, ``'arline'``).

    Raises
    ------
    navbook.registry.DuplicateNameError
        For a kind another function draws, without ``replace``.
    """
    if not callable(fn):
        raise TypeError(f"a feature drawer must be callable, got {fn!r}")
    register_drawer(kind, Drawer(fn), replace=replace)


def drawer_for(obj: Any) -> Drawer:
    """The :class:`Drawer` of ``obj``: of the first class in its MRO with a registered
    ``kind``, else of ``obj.kind``.

    Raises
    ------
    TypeError
        When no drawer is registered for it.
    """
    for klass in type(obj).__mro__:
        kind = klass.__dict__.get("kind")
        if isinstance(kind, str) and kind in DRAWERS:
            return DRAWERS.get(kind)
    kind = getattr(obj, "kind", None)
    if isinstance(kind, str) and kind in DRAWERS:
        return DRAWERS.get(kind)
    raise TypeError(f"no drawer for {type(obj).__name__} (kind {kind!r}); register one "
                    "with navbook.plotting.register_feature_drawer")


def draw_feature(feature: Any, ax: Axes | None = None, frame: Any = None, ids: bool = True,
                 ellipse: bool = False, alpha: float = 0.95, color: Any = "k",
                 segments: bool = False, axisvec: ArrayLike | None = None,
                 **kw: Any) -> list[Artist]:
    """Draw one point or (α, r)-line feature.

    Toolbox names: ``pointfeature/draw(p, ids, color)`` and ``arlinefeature/draw(l, ids,
    color)`` (manual 2.7.4, 2.8.5).

    Parameters
    ----------
    feature : navbook.features.Feature
        A :class:`~navbook.features.PointFeature` (``x = (x, y)``) or an
        :class:`~navbook.features.ArLineFeature` (``x = (alpha, r)``); other kinds via
        :func:`register_feature_drawer` (dispatched by class, :func:`drawer_for`).
    ax : Axes, optional
    frame : None, str or array_like, shape (3,)
        ``None`` or a frame name (``'W'``, ``'R'``) draws the feature as it is; a pose
        ``(x, y, theta)`` is the pose of the feature's frame in the drawing frame (e.g. the
        robot pose, to show observations of a local map in the world).
    ids : bool
        Write the feature id.
    ellipse : bool
        Points only: also draw the ``alpha`` probability ellipse of ``C`` (lines never get
        one).
    alpha : float
        Probability level of the ellipse.
    color : color
    segments : bool
        Lines only: draw the observed segments in ``feature.endpoints`` (projected on the
        line) instead of the infinite line; lines without endpoints stay infinite.
    axisvec : array_like, shape (4,), optional
        ``[xmin, xmax, ymin, ymax]``: clip an infinite line to this box. Without it the
        line is an :meth:`~matplotlib.axes.Axes.axline`, clipped to whatever the axes
        show (and not counted by autoscaling).
    **kw
        Style keywords.

    Returns
    -------
    list of Artist
        Point: marker, ellipse (if asked), id text. Line: the line (or segments), id text.
    """
    ax = _axes(ax)
    d = drawer_for(feature)
    given = {"ellipse": ellipse, "alpha": alpha, "segments": segments, "axisvec": axisvec}
    opts = {k: given[k] for k in d.options}
    return d.draw(feature, ax, frame=frame, ids=ids, color=color, **opts, **kw)


# the built-in drawers: points, (α, r)-lines, the differential-drive robot
def _point_draw(feature: Any, ax: Axes, frame: Any = None, ids: bool = True,
                color: Any = "k", ellipse: bool = False, alpha: float = 0.95,
                **kw: Any) -> list[Artist]:
    return _draw_point(feature, ax, _frame_pose(frame), ids, ellipse, alpha, color, kw)


def _point_in_map(obj: Any, extras: dict[str, Any], ax: Axes, st: dict[str, Any]
                  ) -> list[Artist]:
    return _draw_point(obj, ax, None, st["ids"], st["ellipses"], st["alpha"], st["color"],
                       st["kw"])


def _point_extent(obj: Any, extras: dict[str, Any]) -> NDArray[np.float64]:
    return np.asarray(obj.x, dtype=float)[None, :2]


def _arline_draw(feature: Any, ax: Axes, frame: Any = None, ids: bool = True,
                 color: Any = "k", segments: bool = False, axisvec: ArrayLike | None = None,
                 **kw: Any) -> list[Artist]:
    return _draw_arline(feature, ax, _frame_pose(frame), ids, segments, axisvec, color, kw)


def _map_segments(extras: dict[str, Any]) -> NDArray[np.float64] | None:
    segs = extras.get("segments")
    if segs is None:
        segs = extras.get("endpoints")  # navbook.slam's key; map lines are world-frame
    if segs is None:
        return None
    segs = np.asarray(segs, dtype=float).reshape(-1, 2, 2)
    return segs if len(segs) else None


def _arline_in_map(obj: Any, extras: dict[str, Any], ax: Axes, st: dict[str, Any]
                   ) -> list[Artist]:
    segs = _map_segments(extras) if st["segments"] else None
    return _draw_arline(obj, ax, None, st["ids"], segs is not None, st["axisvec"],
                        st["color"], st["kw"], seg_world=segs)


def _arline_infinite(obj: Any, ax: Axes, box: NDArray[np.float64]) -> list[Artist]:
    return _draw_arline(obj, ax, None, False, False, box, "0.8", {"linewidth": 0.7})


def _arline_band(obj: Any, segs: Any, ax: Axes) -> Artist | None:
    return draw_line_uncertainty(obj, ax=ax, extent=segs, color="tab:blue")


def _robot_draw(robot: Any, ax: Axes, frame: Any = None, ids: bool = True,
                color: Any = "k", **kw: Any) -> list[Artist]:
    return draw_robot(robot, color=color, ids=ids, ax=ax, **kw)


def _robot_in_map(obj: Any, extras: dict[str, Any], ax: Axes, st: dict[str, Any]
                  ) -> list[Artist]:
    out = draw_robot(obj, color=st["color"], ids=st["ids"], ax=ax, **st["kw"])
    if st["ellipses"]:
        out.append(draw_prob_ellipse(obj.x, obj.C, st["alpha"], st["color"], ax=ax,
                                     **st["kw"]))
    return out


register_drawer("point", Drawer(_point_draw, ("ellipse", "alpha"), _point_in_map,
                                extent=_point_extent))
register_drawer("arline", Drawer(_arline_draw, ("segments", "axisvec"), _arline_in_map,
                                 late=True, infinite=_arline_infinite, band=_arline_band))
register_drawer("robotdd", Drawer(_robot_draw, (), _robot_in_map))


def _map_items(m: Any) -> Iterator[tuple[Any, dict[str, Any]]]:
    """``(object, extras)`` for every entity of a map in state order, robot first.

    Features come as stand-alone feature objects (``MapEntry.feature()``), the robot as
    the map's :class:`~navbook.robots.DiffDriveRobot` (``map.robot``).
    """
    from navbook.features import Feature

    ents = getattr(m, "entities", None)
    if ents is None:
        raise TypeError(f"draw_map needs a map with entities(), got {type(m).__name__}")
    if callable(ents):
        ents = ents()
    for e in ents:
        extras = dict(getattr(e, "extras", None) or {})
        cls = getattr(e, "cls", type(e))
        if isinstance(cls, type) and issubclass(cls, Feature):
            try:
                obj = e.feature() if callable(getattr(e, "feature", None)) else e
            except TypeError:
                # drawing-only extras (``segments``) are no constructor arguments
                rest = {k: v for k, v in extras.items() if k != "segments"}
                obj = cls.from_state(e.id, e.x, e.C, rest)
        else:
            robot = getattr(m, "robot", None)
            obj = robot if robot is not None else e
        yield obj, extras


def draw_map(m: Any, ax: Axes | None = None, frame: str | None = "W", ids: bool = True,
             ellipses: bool = True, segments: bool = False, axisvec: ArrayLike | None = None,
             color: Any = "k", alpha: float = 0.95, reference_size: float = 1.0,
             **kw: Any) -> list[Artist]:
    """Draw a stochastic map: its frame, the robot and every feature.

    Toolbox name: ``map/draw(m, ids, ellis, newfig, color)`` (manual 2.9.3).

    Parameters
    ----------
    m : navbook.map.StochasticMap
        The map; its entities are drawn as they are (world coordinates for a global
        map, robot coordinates for a local one).
    ax : Axes, optional
    frame : {'W', 'R', None}
        Name of the map's frame, drawn as a reference frame at the origin (``'W'`` for a
        global map, ``'R'`` for a local one); ``None`` for none.
    ids : bool
        Write entity ids.
    ellipses : bool
        ``alpha`` probability ellipses of the robot position and of point features (not
        of lines).
    segments : bool
        Draw each line feature as the finite segments observed on it (the entity's
        ``extras["segments"]``, or else ``extras["endpoints"]`` as :mod:`navbook.slam`
        keeps them; shape ``(k, 2, 2)``, world frame) projected on the line estimate, a
        floor plan instead of infinite lines; lines without them stay infinite.
    axisvec : array_like, shape (4,), optional
        ``[xmin, xmax, ymin, ymax]`` in m: infinite lines are clipped to it and the axes
        limits are set to it. Without it lines span whatever the axes show.
    color : color
        Colour of all entities.
    alpha : float
        Probability level of the ellipses (default 95 %).
    reference_size : float
        Axis length of the frame symbol in m.
    **kw
        Style keywords for all entities (not for the frame symbol).

    Returns
    -------
    list of Artist
        Everything drawn, frame symbol first.
    """
    ax = _axes(ax)
    out: list[Artist] = []
    if frame:
        out += draw_reference([0.0, 0.0, 0.0], str(frame), reference_size, color, ax=ax)
    style = {"ids": ids, "ellipses": ellipses, "alpha": alpha, "segments": segments,
             "axisvec": axisvec, "color": color, "kw": kw}
    late: list[tuple[Any, dict[str, Any], Drawer]] = []
    for obj, extras in _map_items(m):
        d = drawer_for(obj)         # dispatched by class: no entity type is named here
        if d.late:
            late.append((obj, extras, d))
        elif d.in_map is not None:
            out += d.in_map(obj, extras, ax, style)
        else:
            out += draw_feature(obj, ax=ax, ids=ids, ellipse=ellipses, alpha=alpha,
                                color=color, **kw)
    if axisvec is not None:
        box = np.asarray(axisvec, dtype=float).ravel()[:4]
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
    else:
        ax.autoscale_view()
    for obj, extras, d in late:
        if d.in_map is not None:
            out += d.in_map(obj, extras, ax, style)
        else:
            out += draw_feature(obj, ax=ax, ids=ids, ellipse=ellipses, alpha=alpha,
                                color=color, **kw)
    return out


def correlation_coefficients(C: ArrayLike) -> NDArray[np.float64]:
    """Correlation coefficients ``rho_ij = C_ij / sqrt(C_ii C_jj)`` of a covariance.

    Rows and columns of zero variance get ``rho = 0`` (also on the diagonal).

    Parameters
    ----------
    C : array_like, shape (n, n)

    Returns
    -------
    ndarray, shape (n, n)
    """
    M = np.asarray(C, dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"C must be square, got shape {M.shape}")
    if not np.isfinite(M).all():
        raise ValueError("C contains NaN or inf")
    d = np.sqrt(np.clip(np.diag(M), 0.0, None))
    den = np.outer(d, d)
    return np.divide(M, den, out=np.zeros_like(M), where=den > 0)


def draw_corr(m: Any, ax: Axes | None = None, color: bool = False, **kw: Any) -> AxesImage:
    """Show the absolute correlation coefficients ``|rho_ij|`` of a map as an image.

    Toolbox name: ``map/drawcorr(m, colormode)`` (manual 2.9.4). Gray mode (the default)
    is black for full correlation and white for none; ``color=True`` uses the default
    colormap. Pixel ``(i, j)`` is centred at state indices ``(j, i)``, 1-based as in the
    manual's figure.

    Parameters
    ----------
    m : navbook.map.StochasticMap or array_like, shape (n, n)
        The map (its ``C``) or a covariance matrix.
    ax : Axes, optional
    color : bool
        Colour (``True``) or gray values (``False``).
    **kw
        Passed to :meth:`~matplotlib.axes.Axes.imshow` (e.g. ``cmap``).

    Returns
    -------
    AxesImage
        Its data (``get_array()``) equals ``|rho|``; the value range is fixed to [0, 1].
    """
    ax = _axes(ax)
    C = getattr(m, "C", m)
    rho = np.abs(correlation_coefficients(C))
    n = rho.shape[0]
    kw.setdefault("cmap", None if color else "gray_r")
    kw.setdefault("interpolation", "nearest")
    kw.setdefault("vmin", 0.0)
    kw.setdefault("vmax", 1.0)
    return ax.imshow(rho, extent=(0.5, n + 0.5, n + 0.5, 0.5), **kw)


# ----------------------------------------------------------------- teaching figures
# Beyond the toolbox: the figures the book and the CLI use to show what SLAM does.
OBSERVATION_COLORS = {"matched": "tab:green", "new": "tab:orange", "ambiguous": "tab:purple"}


def _entity_blocks(m: Any) -> list[tuple[str, int, int]]:
    """``(label, start, stop)`` of every entity's block of the state (robot ``'R'``)."""
    from navbook.features import Feature

    ents = m.entities() if callable(getattr(m, "entities", None)) else []
    out = []
    for e in ents:
        cls = getattr(e, "cls", None)
        is_feature = isinstance(cls, type) and issubclass(cls, Feature)
        out.append((str(e.id) if is_feature else "R", e.slice.start, e.slice.stop))
    return out


def annotate_corr(m: Any, ax: Axes | None = None, max_labels: int = 24,
                  color: Any = "tab:blue", linewidth: float = 0.6) -> list[Artist]:
    """Mark the entities' blocks on a :func:`draw_corr` image.

    Ticks at the centre of every entity's block, labelled ``R`` for the robot and the
    feature id for the others (at most ``max_labels`` labels, every n-th beyond), and thin
    lines at the block boundaries.

    Parameters
    ----------
    m : navbook.map.StochasticMap
        The map whose correlations the axes show.
    ax : Axes, optional
    max_labels : int
    color : color
        Colour of the boundary lines.
    linewidth : float

    Returns
    -------
    list of Artist
        The boundary lines.
    """
    ax = _axes(ax)
    blocks = _entity_blocks(m)
    n = blocks[-1][2] if blocks else 0
    every = max(1, int(np.ceil(len(blocks) / max(int(max_labels), 1))))
    centres = [(a + b - 1) / 2 + 1 for _, a, b in blocks]        # 1-based pixel centres
    labels = [lab if (i % every == 0 or lab == "R") else "" for i, (lab, _, _) in enumerate(blocks)]
    ax.set_xticks(centres, labels, fontsize=7)
    ax.set_yticks(centres, labels, fontsize=7)
    out: list[Artist] = []
    for _, a, _b in blocks[1:]:
        edge = a + 0.5
        out.append(ax.axvline(edge, color=color, linewidth=linewidth, alpha=0.8))
        out.append(ax.axhline(edge, color=color, linewidth=linewidth, alpha=0.8))
    ax.set_xlim(0.5, n + 0.5)
    ax.set_ylim(n + 0.5, 0.5)
    ax.set_xlabel("entity (R = robot, numbers: feature ids)")
    ax.set_ylabel("entity")
    return out


def draw_corr_matrix(m: Any, ax: Axes | None = None, colorbar: bool = True,
                     title: str | None = None, **kw: Any) -> dict[str, Any]:
    """:func:`draw_corr` with a colour bar and the entities marked (:func:`annotate_corr`).

    Parameters
    ----------
    m : navbook.map.StochasticMap
    ax : Axes, optional
    colorbar : bool
        Add a colour bar labelled ``|rho|`` beside the axes.
    title : str, optional
    **kw
        Passed to :func:`draw_corr`.

    Returns
    -------
    dict
        ``"image"`` (AxesImage), ``"colorbar"`` (Colorbar or None), ``"boundaries"``
        (list of Line2D).
    """
    ax = _axes(ax)
    im = draw_corr(m, ax=ax, **kw)
    out: dict[str, Any] = {"image": im, "colorbar": None,
                           "boundaries": annotate_corr(m, ax=ax)}
    if colorbar:
        out["colorbar"] = ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.03,
                                             label=r"$|\rho_{ij}|$")
    if title is not None:
        ax.set_title(title)
    return out


def line_band(x: ArrayLike, C: ArrayLike, t: ArrayLike, alpha: float = 0.95
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``alpha`` band of an uncertain (α, r)-line, at positions along it.

    A point ``r n + t u`` of the line (``n = (cos α, sin α)``, ``u`` the direction) has
    the perpendicular distance ``d = t δα − δr`` to the perturbed line, so its standard
    deviation is ``σ_d(t) = sqrt(t² C_αα − 2 t C_αr + C_rr)``; the band is
    ``± k σ_d(t)`` with ``k`` the two-sided normal quantile of ``alpha``.

    Parameters
    ----------
    x : array_like, shape (2,)
        ``(alpha [rad], r [m])``.
    C : array_like, shape (2, 2)
        Its covariance.
    t : array_like, shape (m,)
        Positions along the line from its closest point to the origin [m].
    alpha : float
        Probability level.

    Returns
    -------
    lower, upper : ndarray, shape (m, 2)
        World points of the band's two edges.
    """
    from scipy.stats import norm

    a, r = (float(v) for v in np.asarray(x, dtype=float)[:2])
    C = np.asarray(C, dtype=float)[:2, :2]
    t = np.asarray(t, dtype=float).ravel()
    n = np.array([np.cos(a), np.sin(a)])
    u = np.array([-n[1], n[0]])
    sd = np.sqrt(np.clip(t**2 * C[0, 0] - 2 * t * C[0, 1] + C[1, 1], 0.0, None))
    k = float(norm.ppf(0.5 + alpha / 2))
    centre = r * n + np.outer(t, u)
    return centre - np.outer(k * sd, n), centre + np.outer(k * sd, n)


def draw_line_uncertainty(feature: Any, ax: Axes | None = None, alpha: float = 0.95,
                          extent: ArrayLike | None = None, color: Any = "tab:blue",
                          **kw: Any) -> Artist | None:
    """Shade the ``alpha`` band (:func:`line_band`) of an (α, r)-line feature.

    Parameters
    ----------
    feature : navbook.features.ArLineFeature
        World-frame line with covariance ``C`` (2, 2) and optionally ``endpoints``.
    ax : Axes, optional
    alpha : float
    extent : array_like, shape (2, 2), optional
        Two world points; the band spans their projections on the line. Default: the
        feature's observed segments (their overall extent), else nothing is drawn.
    color : color
    **kw
        Passed to :meth:`~matplotlib.axes.Axes.fill` (default ``alpha=0.25``, no edge).

    Returns
    -------
    Polygon or None
    """
    ax = _axes(ax)
    x = np.asarray(feature.x, dtype=float)
    pts = extent
    if pts is None:
        e = getattr(feature, "endpoints", None)
        if e is None or not len(e):
            return None
        pts = np.asarray(e, dtype=float).reshape(-1, 2)
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    u = np.array([-np.sin(x[0]), np.cos(x[0])])
    ts = pts @ u
    t = np.linspace(ts.min(), ts.max(), 32)
    lo, hi = line_band(x, feature.C, t, alpha)
    poly = np.vstack([lo, hi[::-1]])
    kw.setdefault("alpha", 0.25)
    kw.setdefault("linewidth", 0)
    (patch,) = ax.fill(poly[:, 0], poly[:, 1], color=color, **kw)
    return patch


def draw_path(poses: ArrayLike, ax: Axes | None = None, color: Any = "k",
              label: str | None = None, robot: bool = True, **kw: Any) -> list[Artist]:
    """Draw a robot path and, optionally, the robot at its last pose.

    Parameters
    ----------
    poses : array_like, shape (n, 3) or (n, 2)
        Poses ``(x [m], y [m], theta [rad])`` in order (or positions only).
    ax : Axes, optional
    color : color
    label : str, optional
        Legend label of the path line.
    robot : bool
        Draw the robot (``draw_robot``) at the last pose (needs theta).
    **kw
        Style keywords of the path line.

    Returns
    -------
    list of Artist
        The path line first, then the robot's artists.
    """
    ax = _axes(ax)
    P = np.asarray(poses, dtype=float)
    if P.ndim != 2 or P.shape[1] not in (2, 3) or not len(P):
        raise ValueError(f"poses must have shape (n, 3) or (n, 2), got {P.shape}")
    out: list[Artist] = [_line(ax, P[:, :2], color, label=label, **kw)]
    if robot and P.shape[1] == 3:
        out += draw_robot(P[-1], color=color, ax=ax, linewidth=0.8)
    return out


def _floor_box(m: Any, path: NDArray[np.float64] | None, margin: float) -> NDArray[np.float64]:
    pts = [np.asarray(m.x[0:2], dtype=float)[None]]
    for obj, extras in _map_items(m):
        segs = extras.get("segments", extras.get("endpoints"))
        if segs is not None and len(segs):
            pts.append(np.asarray(segs, dtype=float).reshape(-1, 2))
            continue
        d = drawer_for(obj)
        ext = d.extent(obj, extras) if d.extent is not None else None
        if ext is not None and len(ext):
            pts.append(np.asarray(ext, dtype=float).reshape(-1, 2))
    if path is not None and len(path):
        pts.append(path[:, :2])
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return np.array([lo[0], hi[0], lo[1], hi[1]])


def draw_floor_plan(m: Any, path: ArrayLike | None = None, ax: Axes | None = None,
                    infinite: bool = False, ids: bool = True, ellipses: bool = True,
                    uncertainty: bool = False, axisvec: ArrayLike | None = None,
                    color: Any = "k", path_color: Any = "tab:blue",
                    dead_reckoning: ArrayLike | None = None, margin: float = 1.0,
                    title: str | None = None) -> dict[str, Any]:
    """A map as a floor plan: finite segments, the path, the robot; labelled axes.

    What ``navbook slam --plot`` draws (and ``navbook localize --plot`` can reuse):
    every line feature as the segments observed on it (:func:`draw_map` with
    ``segments=True``), point features with their ellipses, the robot at its final pose
    with its ellipse, the estimated path, optionally the dead-reckoned path and the
    toolbox's infinite lines (faint).

    Parameters
    ----------
    m : navbook.map.StochasticMap
        A global (world-frame) map.
    path : array_like, shape (n, 3), optional
        The estimated robot poses, drawn as a line.
    ax : Axes, optional
    infinite : bool
        Also draw the infinite lines (light gray, under the segments).
    ids, ellipses : bool
        As :func:`draw_map`.
    uncertainty : bool
        Shade every line's 95 % band along its segments (:func:`draw_line_uncertainty`).
    axisvec : array_like, shape (4,), optional
        ``[xmin, xmax, ymin, ymax]`` in m; default: the segments, points and path plus
        ``margin``.
    color, path_color : color
    dead_reckoning : array_like, shape (n, 3), optional
        The odometry-only path, drawn dashed for comparison.
    margin : float
        Margin of the default view [m].
    title : str, optional

    Returns
    -------
    dict
        ``"map"`` (artists of the segments map), ``"infinite"`` (list), ``"path"``,
        ``"dead_reckoning"`` (Line2D or None), ``"bands"`` (list), ``"box"`` (the view
        ``[xmin, xmax, ymin, ymax]``).
    """
    ax = _axes(ax)
    P = None if path is None else np.asarray(path, dtype=float).reshape(-1, 3)
    box = (np.asarray(axisvec, dtype=float).ravel()[:4] if axisvec is not None
           else _floor_box(m, P, margin))
    out: dict[str, Any] = {"infinite": [], "path": None, "dead_reckoning": None,
                           "bands": [], "box": box}
    if infinite:                       # the lines only, clipped to the view, faint
        for obj, _extras in _map_items(m):
            d = drawer_for(obj)
            if d.infinite is not None:
                out["infinite"] += d.infinite(obj, ax, box)
    if dead_reckoning is not None:
        D = np.asarray(dead_reckoning, dtype=float).reshape(-1, 3)
        (out["dead_reckoning"],) = ax.plot(D[:, 0], D[:, 1], "--", color="tab:red",
                                           linewidth=1.0, label="dead reckoning")
    if P is not None and len(P):
        (out["path"],) = ax.plot(P[:, 0], P[:, 1], color=path_color, linewidth=1.2,
                                 label="SLAM estimate")
    if uncertainty:
        for obj, extras in _map_items(m):
            d = drawer_for(obj)
            if d.band is not None:
                segs = extras.get("segments", extras.get("endpoints"))
                if segs is not None and len(segs):
                    band = d.band(obj, segs, ax)
                    if band is not None:
                        out["bands"].append(band)
    out["map"] = draw_map(m, ax=ax, ids=ids, ellipses=ellipses, segments=True,
                          axisvec=box, color=color, linewidth=1.6)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if out["path"] is not None or out["dead_reckoning"] is not None:
        ax.legend(loc="best", fontsize=8)
    if title is not None:
        ax.set_title(title)
    return out


def draw_observations(observations: Any, pose: ArrayLike, matching: Any = None,
                      ax: Axes | None = None, alpha: float = 0.95,
                      colors: dict[str, Any] | None = None, **kw: Any) -> dict[str, list[Artist]]:
    """Draw one step's observations in the world, coloured by what matching made of them.

    Parameters
    ----------
    observations : sequence of Feature
        The local map of the step (robot frame), e.g. ``StepResult.observations``.
    pose : array_like, shape (3,)
        The robot pose they are seen from (e.g. the step's updated pose).
    matching : navbook.slam.Matching, optional
        Its ``pairings`` (matched), ``new`` and ``ambiguous`` observation indices; without
        it every observation counts as new.
    ax : Axes, optional
    alpha : float
        Probability level of the points' ellipses.
    colors : dict, optional
        ``{"matched": c, "new": c, "ambiguous": c}`` (default
        :data:`OBSERVATION_COLORS`).
    **kw
        Style keywords.

    Returns
    -------
    dict
        ``{"matched": [...], "new": [...], "ambiguous": [...]}``: the artists per class.
    """
    ax = _axes(ax)
    colors = {**OBSERVATION_COLORS, **(colors or {})}
    status = ["new"] * len(observations)
    if matching is not None:
        for p in getattr(matching, "pairings", []):
            status[p.observation] = "matched"
        for i in getattr(matching, "ambiguous", []):
            status[i] = "ambiguous"
    out: dict[str, list[Artist]] = {k: [] for k in colors}
    pose = _pose(pose, "pose")
    kw.setdefault("linewidth", 2.5)
    for obs, st in zip(observations, status, strict=True):
        out[st] += draw_feature(obs, ax=ax, frame=pose, ids=False, ellipse=True, alpha=alpha,
                                color=colors[st], segments=True, **kw)
    return out


def legend_observations(ax: Axes | None = None, counts: dict[str, int] | None = None,
                        colors: dict[str, Any] | None = None, **kw: Any) -> Artist:
    """A legend for :func:`draw_observations` (with counts if given)."""
    ax = _axes(ax)
    colors = {**OBSERVATION_COLORS, **(colors or {})}
    handles = [Line2D([], [], color=c, linewidth=2.5,
                      label=k if counts is None else f"{k} ({counts.get(k, 0)})")
               for k, c in colors.items()]
    kw.setdefault("fontsize", 8)
    return ax.legend(handles=handles, **kw)

# ------------------------------------------------------------------------- raw data
def _sensor_points(reading: Any) -> NDArray[np.float64] | None:
    """``(m, 2)`` Cartesian sensor-frame points of a scan or beacon reading (data2, data3)."""
    data = getattr(reading, "data", None)
    if data is None or len(data) < 3:
        return None
    xs = np.asarray(data[1], dtype=float).ravel()
    ys = np.asarray(data[2], dtype=float).ravel()
    if xs.size != ys.size or xs.size == 0:
        return None
    return np.column_stack([xs, ys])


def _is_beacon_sensor(s: Any) -> bool:
    name = f"{getattr(s, 'name', '')} {getattr(s, 'extractionfnc', '')}".lower()
    return "beacon" in name or getattr(s, "label", "") == "B"


def _encoder_only(exp: Any, sid: int) -> Any:
    """The experiment reduced to its odometry sensor ``sid``, which becomes the master."""
    import dataclasses

    sensors = {sid: exp.sensors[sid]}
    return dataclasses.replace(exp, sensors=sensors, master=sid)


def dead_reckoning_poses(experiment: Any, start: int = 1, steps: int | None = None,
                         compat: bool = False) -> NDArray[np.float64]:
    """The robot pose after every step from the wheel encoders alone.

    The same odometry the SLAM filter predicts with (the robot class's dead reckoning,
    :func:`navbook.robots.dead_reckoning`, over each step's readings of its odometry
    sensor), without any update: what the robot believes without a map.

    Parameters
    ----------
    experiment : navbook.io.Experiment or path-like
    start, steps : int
        As :func:`navbook.io.iter_steps`.
    compat : bool
        The original's odometry quirks (they change the covariance only, and steps with
        fewer than three readings).

    Returns
    -------
    ndarray, shape (n + 1, 3)
        Row 0 the initial pose, row ``i`` the pose after the ``i``-th step [m, m, rad].
    """
    from navbook import io as nio
    from navbook.robots import dead_reckoning, setup_robot

    exp = experiment
    if isinstance(exp, str | FilePath):
        exp = nio.read_setup(exp)
    start_robot = setup_robot(exp)
    poses = [start_robot.x.copy()]
    for _step, robot, _path in dead_reckoning(exp, start=start, steps=steps,
                                              robot=start_robot, compat=compat, chain=False):
        poses.append(robot.x.copy())
    return np.asarray(poses, dtype=float)


def scan_points(experiment: Any, poses: ArrayLike, start: int = 1,
                every: int = 1) -> NDArray[np.float64]:
    """Every step's range-scan points placed in the world with the given robot poses.

    ``pose_k ⊕ x_S ⊕ p`` for the points ``p`` (``data2``, ``data3``, sensor frame) of
    every scan sensor (not beacon sensors) of step ``start + k``: the same scans drawn
    from SLAM poses or from dead-reckoned poses show how well each knows where the robot
    was.

    Parameters
    ----------
    experiment : navbook.io.Experiment or path-like
    poses : array_like, shape (n, 3)
        The robot pose at each of ``n`` steps from ``start`` on.
    start : int
        First step (1-based).
    every : int
        Keep every ``every``-th point of a scan.

    Returns
    -------
    ndarray, shape (m, 2)
        World points [m].
    """
    from navbook import io as nio
    from navbook.geometry import compound

    exp = experiment
    if isinstance(exp, str | FilePath):
        exp = nio.read_setup(exp)
    from navbook.robots import odometry_sensor

    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    odo = odometry_sensor(exp)
    out: list[NDArray[np.float64]] = []
    for i, step in enumerate(nio.iter_steps(exp, start=start, steps=len(P))):
        for sid, readings in step.sensors.items():
            s = exp.sensors[sid]
            if sid == odo or not readings or _is_beacon_sensor(s):
                continue
            xs = getattr(s, "xs", None)
            xs = np.zeros(3) if xs is None else np.asarray(xs, dtype=float).ravel()
            xs = np.pad(xs, (0, 3 - xs.size)) if xs.size < 3 else xs[:3]
            xws = compound(P[i], xs)
            for rd in readings:
                pts = _sensor_points(rd)
                if pts is not None:
                    out.append(_to_world(xws, pts[:: max(int(every), 1)]))
    return np.vstack(out) if out else np.zeros((0, 2))

def draw_raw_data(experiment: Any, start: int = 1, steps: int | None = None,
                  ax: Axes | None = None, robot_every: int = 50,
                  path_color: Any = "k", robot_color: Any = (0.15, 0.35, 0.75),
                  scan_color: Any = (0.45, 0.45, 0.45), beacon_color: Any = "r",
                  **kw: Any) -> dict[str, Any]:
    """Plot an experiment's raw data in the world frame, as dead reckoning sees it.

    Toolbox name: ``drawrawdata(setupfilename, startstep, nsteps)`` (manual 2.1.8). The
    odometry path (:func:`navbook.robots.dead_reckoning`: the robot class's own dead
    reckoning over its odometry sensor, the encoders, sensor 1) with the robot drawn every
    ``robot_every`` encoder readings (corrected odometry model; the original's quirks
    change only the covariance, not the path), and every other sensor's points (``data2``,
    ``data3``: Cartesian, sensor frame) transformed to W by ``pose ⊕ xs ⊕ p``: range scans
    as small gray dots, beacon readings as red markers. When sensor files other than the
    encoders are missing (atrium's scan file), the encoders alone become the master and
    only the path is drawn. Sets equal aspect and labels the axes in metres.

    Parameters
    ----------
    experiment : navbook.io.Experiment or path-like
        The experiment, or the path of its setup file.
    start : int
        First step (1-based, ``navbook.io.iter_steps`` semantics).
    steps : int, optional
        Number of steps; all by default.
    ax : Axes, optional
    robot_every : int
        Draw the robot every this many encoder readings (and at the end). The toolbox
        draws one every 50; with sjursflat's ~80 readings a step that is a robot every
        step, so pick a larger value for a readable plot.
    path_color, robot_color, scan_color, beacon_color : color
    **kw
        Style keywords for the path line.

    Returns
    -------
    dict
        ``"path"`` (Line2D; its data are the poses after every reading), ``"poses"``
        (ndarray ``(n, 3)``), ``"robots"`` (list of the robot drawings' artist lists),
        ``"scans"`` and ``"beacons"`` (Line2D or None).
    """
    from navbook import io as nio
    from navbook.geometry import compound
    from navbook.robots import dead_reckoning, odometry_sensor, setup_robot

    ax = _axes(ax)
    exp = experiment
    if isinstance(exp, str | FilePath):
        exp = nio.read_setup(exp, check_files=False)
    odo = odometry_sensor(exp)
    missing = [i for i, s in exp.sensors.items()
               if i != odo and not FilePath(s.datafile).is_file()]
    if missing:
        exp = _encoder_only(exp, odo)
    start_robot = setup_robot(exp)
    poses: list[NDArray[np.float64]] = [start_robot.x.copy()]
    scan_pts: list[NDArray[np.float64]] = []
    beacon_pts: list[NDArray[np.float64]] = []
    # encoder-only stepping gives one reading per step: dead_reckoning chains them
    for step, robot, path in dead_reckoning(exp, start=start, steps=steps,
                                            robot=start_robot):
        poses.extend(path.x[1:])
        for sid, readings in step.sensors.items():
            if sid == odo or not readings:
                continue
            s = exp.sensors[sid]
            xs = np.asarray(getattr(s, "xs", np.zeros(3)) if getattr(s, "xs", None) is not None
                            else np.zeros(3), dtype=float).ravel()
            xs = np.pad(xs, (0, 3 - xs.size)) if xs.size < 3 else xs[:3]
            xws = compound(robot.x, xs)
            for rd in readings:
                pts = _sensor_points(rd)
                if pts is None:
                    continue
                pw = _to_world(xws, pts)
                (beacon_pts if _is_beacon_sensor(s) else scan_pts).append(pw)
    P = np.asarray(poses, dtype=float)
    out: dict[str, Any] = {"poses": P}
    kw.setdefault("zorder", 3)  # over the scan points
    out["path"] = _line(ax, P[:, :2], path_color, **kw)
    idx = list(range(0, len(P), max(int(robot_every), 1)))
    if idx[-1] != len(P) - 1:
        idx.append(len(P) - 1)
    ft = getattr(exp.robot, "formtype", None)
    out["robots"] = [draw_robot(P[i], ft, color=robot_color, ax=ax, linewidth=0.8, zorder=4)
                     for i in idx]
    out["scans"] = None
    out["beacons"] = None
    if scan_pts:
        S = np.vstack(scan_pts)
        (out["scans"],) = ax.plot(S[:, 0], S[:, 1], ".", color=scan_color, markersize=1.5,
                                  linestyle="none")
    if beacon_pts:
        Bp = np.vstack(beacon_pts)
        (out["beacons"],) = ax.plot(Bp[:, 0], Bp[:, 1], "o", color=beacon_color,
                                    markersize=3, markerfacecolor="none", linestyle="none")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return out


# ---------------------------------------------------------------------------- consistency
def draw_error_bands(bands: Any, axes: Any = None, *, color: Any = "tab:blue",
                     band_color: Any = "tab:red", **kw: Any) -> dict[str, list[Any]]:
    """Pose error against truth with its ±3σ band, one panel per component (x, y, θ).

    navbook's addition (the toolbox has no ground truth). The data come from
    :func:`navbook.consistency.error_bands`; an error leaving the band is a 3σ miss.

    Parameters
    ----------
    bands : navbook.consistency.ErrorBands
        ``steps (n,)``, ``error (n, 3)`` [m, m, rad], ``sigma3 (n, 3)``.
    axes : sequence of three Axes, optional
        Default: a new figure with three stacked panels.
    color, band_color
        Of the error curve and of the ±3σ lines.
    **kw
        Passed to the error curves' ``plot``.

    Returns
    -------
    dict
        ``{"error": [Line2D] * 3, "band": [(Line2D, Line2D)] * 3}``.
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    axes = list(axes)
    if len(axes) != 3:
        raise ValueError(f"draw_error_bands needs three axes (x, y, θ), got {len(axes)}")
    k = np.asarray(bands.steps)
    out: dict[str, list[Any]] = {"error": [], "band": []}
    for i, (ax, name) in enumerate(zip(axes, ("x [m]", "y [m]", "θ [rad]"), strict=True)):
        (ln,) = ax.plot(k, bands.error[:, i], color=color, **kw)
        (hi,) = ax.plot(k, bands.sigma3[:, i], color=band_color, linestyle="--", linewidth=0.8)
        (lo,) = ax.plot(k, -bands.sigma3[:, i], color=band_color, linestyle="--", linewidth=0.8)
        ax.set_ylabel(f"error {name}")
        out["error"].append(ln)
        out["band"].append((lo, hi))
    axes[-1].set_xlabel("step")
    return out


__all__.append("draw_error_bands")


def draw_particles(history: Any, ax: Axes | None = None, steps: Any = None, n_show: int = 4,
                   max_points: int = 2000, cmap: str = "viridis", **kw: Any) -> list[Any]:
    """Draw the particle clouds of a Monte Carlo localization run at a few steps.

    Parameters
    ----------
    history : sequence of navbook.mcl.ParticleStep
        ``run_localization(..., filter="pf").history`` (steps without ``particles`` are
        skipped).
    ax : matplotlib Axes, optional
        Default: the current axes.
    steps : sequence of int, optional
        Step numbers ``k`` to draw; default ``n_show`` steps spread over the run, the
        first included (where a global localization starts).
    n_show : int
    max_points : int
        At most this many particles per step (an even subsample), to keep files small.
    cmap : str
        Colours run from the first step drawn to the last.
    **kw
        Passed to ``ax.scatter``.

    Returns
    -------
    list
        One ``PathCollection`` per step drawn.
    """
    import matplotlib

    if ax is None:
        import matplotlib.pyplot as plt

        ax = plt.gca()
    with_particles = [h for h in history if getattr(h, "particles", None) is not None
                      and len(h.particles)]
    if not with_particles:
        return []
    if steps is None:
        idx = np.unique(np.linspace(0, len(with_particles) - 1, max(1, n_show)).round()
                        .astype(int))
        chosen = [with_particles[i] for i in idx]
    else:
        want = {int(k) for k in steps}
        chosen = [h for h in with_particles if h.k in want]
    colors = matplotlib.colormaps[cmap](np.linspace(0, 1, max(len(chosen), 2)))
    out = []
    style = {"s": 2, "alpha": 0.5, "linewidths": 0}
    style.update(kw)
    for h, c in zip(chosen, colors, strict=False):
        P = np.asarray(h.particles)
        if len(P) > max_points:
            P = P[np.linspace(0, len(P) - 1, max_points).astype(int)]
        out.append(ax.scatter(P[:, 0], P[:, 1], color=c, label=f"particles, step {h.k}",
                              **style))
    return out


__all__.append("draw_particles")
