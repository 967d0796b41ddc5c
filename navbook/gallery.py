"""The manual's example figures, re-drawn with :mod:`navbook.plotting`.

Run ``python -m navbook.gallery OUTDIR [NAME ...]`` to write one PNG per figure into
``OUTDIR`` (headless: it never opens a window and uses no pyplot state). Each figure
function below reproduces the MATLAB commands of one manual example, quoted in its
docstring, with axes in metres, equal aspect and a title.

With ``NAVBOOK_DATA`` pointing at the CAS datasets, the raw-data plots of section 1.3
(``drawrawdata``, ``rawdata_*``) and two line maps built by :mod:`navbook.slam` and drawn
as floor plans of their observed segments (``slam_*``) are available too (``--rawdata``;
not in the default set).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from navbook import plotting as P
from navbook.geometry import compound, icompound
from navbook.stats import meanwm

__all__ = ["FIGURES", "RAWDATA", "SLAMMAPS", "make_figure", "make_gallery", "main"]

pi = np.pi


def _finish(ax: Axes, title: str, limits: Sequence[float] | None = None) -> None:
    ax.set_aspect("equal", adjustable="box" if limits is not None else "datalim")
    if limits is not None:
        ax.set_xlim(limits[0], limits[1])
        ax.set_ylim(limits[2], limits[3])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    ax.grid(True, color="0.9", linewidth=0.6)
    ax.set_axisbelow(True)


def _plus(ax: Axes, x: float, y: float, color: object = "k") -> None:
    ax.plot([x], [y], "+", color=color)


def fig_drawarrow(ax: Axes) -> None:
    """Manual 2.1.4::

        drawarrow([1 3 -pi/1.8],[2 0 pi/30],0,1,'k');
        drawarrow([-3 2 -pi/8],[-2 1 3*pi/2],0,0.3,'b');
        drawarrow([0.5 -0.5],[0 2.2],1,1,[0.4 0.9 0.1]);
        drawarrow([-1 2], [-2 -1],1,0.2,[0.6 0.6 0.2]);
        h = drawarrow([0 -1],[-1 -1.6],1,0.5,'r'); set(h,'LineWidth',3);
    """
    P.draw_arrow([1, 3, -pi / 1.8], [2, 0, pi / 30], False, 1, "k", ax=ax)
    P.draw_arrow([-3, 2, -pi / 8], [-2, 1, 3 * pi / 2], False, 0.3, "b", ax=ax)
    P.draw_arrow([0.5, -0.5], [0, 2.2], True, 1, (0.4, 0.9, 0.1), ax=ax)
    P.draw_arrow([-1, 2], [-2, -1], True, 0.2, (0.6, 0.6, 0.2), ax=ax)
    P.draw_arrow([0, -1], [-1, -1.6], True, 0.5, "r", ax=ax, linewidth=3)
    _finish(ax, "drawarrow (manual 2.1.4)")


def fig_drawellipse(ax: Axes) -> None:
    """Manual 2.1.5::

        plot(1,-0.4,'k+'); drawellipse([1 -0.4 pi/6],1,0.5,'k')
        plot(0.5,0,'k+'); drawellipse([0.5 0 pi/6],0.25,0.5,'b');
        plot(1.8,-0.8,'k+'); h = drawellipse([1.8 -0.8 pi/6],0.2,0.2,[0 0.7 0.3]);
        set(h,'LineStyle','-.');
    """
    _plus(ax, 1, -0.4)
    P.draw_ellipse([1, -0.4, pi / 6], 1, 0.5, "k", ax=ax)
    _plus(ax, 0.5, 0)
    P.draw_ellipse([0.5, 0, pi / 6], 0.25, 0.5, "b", ax=ax)
    _plus(ax, 1.8, -0.8)
    P.draw_ellipse([1.8, -0.8, pi / 6], 0.2, 0.2, (0, 0.7, 0.3), ax=ax, linestyle="-.")
    _finish(ax, "drawellipse (manual 2.1.5)")


def fig_drawlabel(ax: Axes) -> None:
    """Manual 2.1.6::

        plot(-3,2,'k+'); drawlabel([-3 2 0],'123',0.5,0.0,'k');
        plot(-3,1,'k+'); drawlabel([-3 1 0],'123',0.5,0.1,'k');
        plot(-3,0,'k+'); drawlabel([-3 0 0],'123',0.5,0.2,'k');
        plot(-1,2,'k+'); drawlabel([-1,2 -2.8],'R1',0.2,0.1,[.5 .5 .5]);
        plot( 1,3,'k+'); drawlabel([ 1 3 -pi/1.8],'F30493',0.8,0.3,'g');
        plot(-2,-1,'k+'); h = drawlabel([-2 -1 2.6],'S04',0.3,0.1,'r');
        plot(-1,-2,'k+'); h = drawlabel([-1 -2 pi/3],'REF',0.3,0.1,'m');
    """
    for y, off in ((2, 0.0), (1, 0.1), (0, 0.2)):
        _plus(ax, -3, y)
        P.draw_label([-3, y, 0], "123", 0.5, off, "k", ax=ax)
    _plus(ax, -1, 2)
    P.draw_label([-1, 2, -2.8], "R1", 0.2, 0.1, (0.5, 0.5, 0.5), ax=ax)
    _plus(ax, 1, 3)
    P.draw_label([1, 3, -pi / 1.8], "F30493", 0.8, 0.3, "g", ax=ax)
    _plus(ax, -2, -1)
    P.draw_label([-2, -1, 2.6], "S04", 0.3, 0.1, "r", ax=ax, linewidth=1.5)
    _plus(ax, -1, -2)
    P.draw_label([-1, -2, pi / 3], "REF", 0.3, 0.1, "m", ax=ax, linewidth=1.0)
    ax.autoscale_view()
    _finish(ax, "drawlabel (manual 2.1.6): letter height in metres")


def fig_drawprobellipse(ax: Axes) -> None:
    """Manual 2.1.7::

        x1 = [ 1,2]; C1 = [0.25 -0.2; -0.2 0.3]; drawprobellipse(x1,C1,0.95,'k');
        x2 = [-1,0]; C2 = [0.3 -0.03; -0.03 0.01]; drawprobellipse(x2,C2,0.95,'k');
        x3 = [-2,3]; C3 = [0.01 0.005; 0.005 0.015]; drawprobellipse(x3,C3,0.95,'k');
    """
    for x, C in (([1, 2], [[0.25, -0.2], [-0.2, 0.3]]),
                 ([-1, 0], [[0.3, -0.03], [-0.03, 0.01]]),
                 ([-2, 3], [[0.01, 0.005], [0.005, 0.015]])):
        P.draw_prob_ellipse(x, C, 0.95, "k", ax=ax)
        _plus(ax, *x)
    _finish(ax, "drawprobellipse (manual 2.1.7): 95 % regions")


def fig_drawreference(ax: Axes) -> None:
    """Manual 2.1.9::

        drawreference([0 2 pi/8],'W',1,'k');
        drawreference([0 0 pi/3],'R2',0.4,'b');
        drawreference([0.8 1.3 -1.8],'S43',0.5,[.8 .5 .1]);
        drawreference([2 2.3 -0.3],'',0.6,[.6 .6 .6]);
        h = drawreference([2 0.7 pi/9],'98',0.8,[.3 .7 .3]); set(h,'LineWidth',2);
    """
    P.draw_reference([0, 2, pi / 8], "W", 1, "k", ax=ax)
    P.draw_reference([0, 0, pi / 3], "R2", 0.4, "b", ax=ax)
    P.draw_reference([0.8, 1.3, -1.8], "S43", 0.5, (0.8, 0.5, 0.1), ax=ax)
    P.draw_reference([2, 2.3, -0.3], "", 0.6, (0.6, 0.6, 0.6), ax=ax)
    P.draw_reference([2, 0.7, pi / 9], "98", 0.8, (0.3, 0.7, 0.3), ax=ax, linewidth=2)
    ax.autoscale_view()
    _finish(ax, "drawreference (manual 2.1.9)")


def fig_drawrobot(ax: Axes) -> None:
    """Manual 2.1.10::

        drawrobot([0 1 1.5],'k',0); ... drawrobot([5 1 1.0],'k',5);
        drawrobot([0 -0.8 2.0],'r',2,0.6,0.6);
        drawrobot([1 -1.2 1.9],[.5 .5 .4],4,0.5,0.3);
        drawrobot([2 -0.8 1.8],[.7 .5 .4],1,0.2,0.8);
        drawrobot([3 -1.2 1.7],[.9 .5 .4],5,0.3,0.7);
        h = drawrobot([4 -0.8 1.6],'g',3,0.4,0.1); set(h,'LineWidth',3);
        h = drawrobot([5 -1.2 1.5],'k',0,0.4,0.1); set(h,'LineWidth',2,'LineStyle',':');
    """
    for t in range(6):
        P.draw_robot([t, 1, 1.5 - 0.1 * t], t, color="k", ax=ax)
        ax.text(t, 1.55, f"type {t}", ha="center", fontsize=8)
    P.draw_robot([0, -0.8, 2.0], 2, 0.6, 0.6, color="r", ax=ax)
    P.draw_robot([1, -1.2, 1.9], 4, 0.5, 0.3, color=(0.5, 0.5, 0.4), ax=ax)
    P.draw_robot([2, -0.8, 1.8], 1, 0.2, 0.8, color=(0.7, 0.5, 0.4), ax=ax)
    P.draw_robot([3, -1.2, 1.7], 5, 0.3, 0.7, color=(0.9, 0.5, 0.4), ax=ax)
    P.draw_robot([4, -0.8, 1.6], 3, 0.4, 0.1, color="g", ax=ax, linewidth=3)
    P.draw_robot([5, -1.2, 1.5], 0, 0.4, 0.1, color="k", ax=ax, linewidth=2, linestyle=":")
    _finish(ax, "drawrobot (manual 2.1.10): form types 0-5", [-0.7, 5.7, -2.2, 2.0])


def fig_drawroundedrect(ax: Axes) -> None:
    """Manual 2.1.11::

        drawroundedrect([0.4 1 2.6],1,0.6,0.2,0,'b');
        drawroundedrect([1.9 2 2.5],1,1.2,0.1,1,[.4 .9 .0]);
        drawroundedrect([1.9 2 2.5],1,1.2,0.1,0,[.2 .7 .0]);
        drawroundedrect([3.0 1 2.4],0.2,1.7,0.0,0,'r');
        drawroundedrect([4.0 0 2.3],0.4,0.4,0.2,1,[.8 .8 .8]);
        h = drawroundedrect([4 0 2.3],0.4,0.4,0.2,0,'k'); set(h,'LineWidth',2);
        h = drawroundedrect([5 1 0.6],0.3,0.7,0.15,0,[.9 .7 .0]); set(h,'LineWidth',4);
    """
    P.draw_rounded_rect([0.4, 1, 2.6], 1, 0.6, 0.2, False, "b", ax=ax)
    P.draw_rounded_rect([1.9, 2, 2.5], 1, 1.2, 0.1, True, (0.4, 0.9, 0.0), ax=ax)
    P.draw_rounded_rect([1.9, 2, 2.5], 1, 1.2, 0.1, False, (0.2, 0.7, 0.0), ax=ax)
    P.draw_rounded_rect([3.0, 1, 2.4], 0.2, 1.7, 0.0, False, "r", ax=ax)
    P.draw_rounded_rect([4.0, 0, 2.3], 0.4, 0.4, 0.2, True, (0.8, 0.8, 0.8), ax=ax)
    P.draw_rounded_rect([4, 0, 2.3], 0.4, 0.4, 0.2, False, "k", ax=ax, linewidth=2)
    P.draw_rounded_rect([5, 1, 0.6], 0.3, 0.7, 0.15, False, (0.9, 0.7, 0.0), ax=ax,
                        linewidth=4)
    ax.autoscale_view()
    _finish(ax, "drawroundedrect (manual 2.1.11)")


def fig_drawtransform(ax: Axes) -> None:
    """Manual 2.1.12::

        drawtransform([0 0],[0.2 1.5],'/','x1',[.9 .8 .0]);
        drawtransform([1 0],[1.2 1.5],'\\','x2',[.7 .6 .0]);
        drawtransform([2 0],[2.2 1.5],'(','x3',[.5 .3 .0]);
        drawtransform([3 0],[3.2 1.5],')','x4',[.3 .0 .0]);
        h = drawtransform([0 0],[2 0],')','','k'); set(h,'LineStyle','--');
        h = drawtransform([1 0],[3 0],')','','k'); set(h,'LineStyle',':');
    """
    for i, (shape, col) in enumerate(zip("/\\()", [(0.9, 0.8, 0.0), (0.7, 0.6, 0.0),
                                                   (0.5, 0.3, 0.0), (0.3, 0.0, 0.0)],
                                         strict=True)):
        _plus(ax, i, 0)
        _plus(ax, i + 0.2, 1.5)
        P.draw_transform([i, 0], [i + 0.2, 1.5], shape, f"x{i + 1}", col, ax=ax)
        ax.text(i + 0.1, 1.75, f"'{shape}'", ha="center", fontsize=9, family="monospace")
    P.draw_transform([0, 0], [2, 0], ")", "", "k", ax=ax, linestyle="--")
    P.draw_transform([1, 0], [3, 0], ")", "", "k", ax=ax, linestyle=":")
    _finish(ax, "drawtransform (manual 2.1.12)", [-0.5, 3.7, -0.7, 2.0])


def fig_icompound(ax: Axes) -> None:
    """Manual 2.1.13::

        xwr = [1.0, 2, -1.4]; xwf = [3.2, 1, pi/9];
        drawreference([0 0 -pi/19],'W',0.7,'k');
        drawreference(xwr,'R',0.7,[0.7 0 0]); drawrobot(xwr,'k');
        drawtransform(zeros(3,1),xwr,'\\','x_W_R','k');
        drawreference(xwf,'F',0.7,[0 0.7 0]);
        drawtransform(zeros(3,1),xwf,'/','x_W_F','k');
        drawtransform(xwr,xwf,'/','x_R_F','k');

    The title gives ``x_RF = (⊖x_WR) ⊕ x_WF``; the faint frame drawn at
    ``x_WR ⊕ x_RF`` coincides with F.
    """
    xwr = np.array([1.0, 2.0, -1.4])
    xwf = np.array([3.2, 1.0, pi / 9])
    xrf = compound(icompound(xwr), xwf)
    P.draw_reference([0, 0, -pi / 19], "W", 0.7, "k", ax=ax)
    P.draw_reference(xwr, "R", 0.7, (0.7, 0, 0), ax=ax)
    P.draw_robot(xwr, color="k", ax=ax)
    P.draw_transform(np.zeros(3), xwr, "\\", "x_W_R", "k", ax=ax, fontsize=12)
    P.draw_reference(xwf, "F", 0.7, (0, 0.7, 0), ax=ax)
    P.draw_transform(np.zeros(3), xwf, "/", "x_W_F", "k", ax=ax, fontsize=12)
    P.draw_transform(xwr, xwf, "/", "x_R_F", "k", ax=ax, fontsize=12)
    P.draw_reference(compound(xwr, xrf), "", 0.7, (0, 0.7, 0), ax=ax, alpha=0.3,
                     linewidth=5)
    _finish(ax, "icompound (manual 2.1.13)\n$x_{RF} = \\ominus x_{WR} \\oplus x_{WF}$ = "
            f"({xrf[0]:.3f} m, {xrf[1]:.3f} m, {xrf[2]:.3f} rad)", [-0.6, 4.2, -0.9, 2.7])


def fig_meanwm(ax: Axes) -> None:
    """Manual 2.1.18: two and three 95 % regions (coloured) and their information-filter
    fusion with ``meanwm`` (black)."""
    groups = [
        [([1.5, 1], [[0.08, -0.082], [-0.082, 0.1]], (0.9, 0.5, 0)),
         ([1, 0], [[0.18, -0.02], [-0.02, 0.01]], (0.9, 0.2, 0))],
        [([3, 3], [[0.01, 0.005], [0.005, 0.015]], (0, 0.9, 0.7)),
         ([3.2, 2.3], [[0.03, -0.005], [-0.005, 0.015]], (0, 0.9, 0.4)),
         ([2.5, 2.4], [[0.005, -0.002], [-0.002, 0.008]], (0, 0.9, 0.1))],
    ]
    for g in groups:
        for x, C, col in g:
            P.draw_prob_ellipse(x, C, 0.95, col, ax=ax)
            _plus(ax, x[0], x[1], col)
        xs = np.array([x for x, _, _ in g], dtype=float).T
        Cs = np.stack([np.asarray(C, dtype=float) for _, C, _ in g], axis=2)
        xw, Cw = meanwm(xs, Cs)
        P.draw_prob_ellipse(xw, Cw, 0.95, "k", ax=ax, linewidth=1.5)
        _plus(ax, xw[0], xw[1], "k")
    _finish(ax, "meanwm (manual 2.1.18): information-filter fusion")


def _mini_map():
    from navbook.features import ArLineFeature, PointFeature
    from navbook.map import StochasticMap
    from navbook.robots import DiffDriveRobot

    G = StochasticMap("global map", 0)
    G.add(DiffDriveRobot("Piggy", [1, 2, pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 4, 0))
    G.add(PointFeature(101, [-2, 2], [[0.01, 0.002], [0.002, 0.03]]))
    G.add(ArLineFeature(201, [-pi / 3, 2], 0.001 * np.eye(2)))
    return G


def fig_minimap(ax: Axes) -> None:
    """Manual 1.2.3, figure 1.3::

        G = map('global map',0);
        r = robotdd('Piggy',[1;2;pi/6],0.001*eye(3),0.2,0.2,0.5,4,0); G = addentity(G,r);
        p = pointfeature(101,[-2;2],[0.01 0.002; 0.002 0.03]); G = addentity(G,p)
        l = arlinefeature(201,[-pi/3;2],0.001*eye(2)); G = addentity(G,l)
        figure(1); clf; hold on; axis equal;
        draw(G,1,1,0,'b'); axis([-3 3 -3 3]);
    """
    G = _mini_map()
    ax.set_xlim(-3, 3)
    ax.set_ylim(-3, 3)
    P.draw_map(G, ax=ax, ids=True, ellipses=True, color="b", axisvec=[-3, 3, -3, 3])
    _finish(ax, "map draw (manual 1.2.3, fig. 1.3): robot, point 101, line 201",
            [-3, 3, -3, 3])


def fig_pointfeature(ax: Axes) -> None:
    """Manual 2.7.4: three point features with their 99 % regions; ``p2`` and ``p3`` with
    changed marker size and line width."""
    from navbook.features import PointFeature

    p1 = PointFeature(201, [1, 2], 0.003 * np.eye(2))
    p2 = PointFeature(102, [-2, 0], [[0.02, 0.01], [0.01, 0.008]])
    p3 = PointFeature(203, [0, -1], [[0.004, -0.004], [-0.004, 0.008]])
    for p in (p1, p2, p3):
        P.draw_prob_ellipse(p.x, p.C, 0.99, (0.3, 0.3, 0.3), ax=ax)
    p1.draw(ax=ax, ids=True, color="r")
    p2.draw(ax=ax, ids=True, color=(1, 0.5, 0), markersize=15)
    p3.draw(ax=ax, ids=True, color=(1, 0.7, 0), markeredgewidth=3)
    _finish(ax, "pointfeature draw (manual 2.7.4)", [-2.7, 1.7, -1.6, 2.6])


def fig_arlinefeature(ax: Axes) -> None:
    """Manual 2.8.5: three (alpha, r)-lines, ``l3`` with a negative r (not visible from
    the origin), ``axis([-2 2 -2 2])``."""
    from navbook.features import ArLineFeature

    l1 = ArLineFeature(11, [-pi / 3, 1], 0.001 * np.eye(2))
    l2 = ArLineFeature(12, [pi / 6, 1.1], [[0.02, 0.001], [0.001, 0.008]])
    l3 = ArLineFeature(13, [-pi / 3, -0.8], [[0.001, 0], [0, 0.033]])
    box = [-2, 2, -2, 2]
    l1.draw(ax=ax, ids=True, color="r", axisvec=box)
    l2.draw(ax=ax, ids=True, color=(1, 0.5, 0), axisvec=box)
    l3.draw(ax=ax, ids=True, color=(1, 0.7, 0), axisvec=box, linewidth=2)
    P.draw_reference([0, 0, 0], "W", 0.5, "k", ax=ax)
    _finish(ax, "arlinefeature draw (manual 2.8.5)", box)


def fig_robotdd(ax: Axes) -> None:
    """Manual 2.11.3: two robots; the second recoloured red through its artists."""
    from navbook.robots import DiffDriveRobot

    r1 = DiffDriveRobot("Donald Duck", [0.5, 1, pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 4,
                        0, id=1)
    r2 = DiffDriveRobot("Daffy Duck", [-1, 0, -pi / 10], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 2,
                        0, id=2)
    r1.draw(ax=ax, ids=True, color="k")
    for h in r2.draw(ax=ax, ids=False, color="k"):
        h.set_color("r")
    _finish(ax, "robotdd draw (manual 2.11.3)", [-1.5, 1.1, -0.5, 1.5])


FIGURES: dict[str, Callable[[Axes], None]] = {
    "drawarrow": fig_drawarrow,
    "drawellipse": fig_drawellipse,
    "drawlabel": fig_drawlabel,
    "drawprobellipse": fig_drawprobellipse,
    "drawreference": fig_drawreference,
    "drawrobot": fig_drawrobot,
    "drawroundedrect": fig_drawroundedrect,
    "drawtransform": fig_drawtransform,
    "icompound": fig_icompound,
    "meanwm": fig_meanwm,
    "minimap": fig_minimap,
    "pointfeature": fig_pointfeature,
    "arlinefeature": fig_arlinefeature,
    "robotdd": fig_robotdd,
}

# drawrawdata examples of manual section 1.3: (setup file relative to NAVBOOK_DATA, steps)
# (atrium: its scan file is missing, so the steps cannot be formed; the whole encoder
# file is drawn instead.) The last number draws a robot every that many encoder readings.
RAWDATA: dict[str, tuple[str, int | None, int]] = {
    "rawdata_sjursflatbeacon": ("sjursflat/sjursflatbeaconsetup.m", 280, 2000),
    "rawdata_atrium": ("atrium/atriumsetup.m", None, 300),
    "rawdata_bakery1": ("bakery/bakery1setup.m", 160, 500),
    "rawdata_bakery3": ("bakery/bakery3setup.m", 72, 300),
    "rawdata_sjursflatline": ("sjursflat/sjursflatlinesetup.m", 280, 2000),
}


def _rawdata_figure(name: str, data_dir: Path) -> Callable[[Axes], None]:
    setup, nsteps, every = RAWDATA[name]

    def fig(ax: Axes) -> None:
        P.draw_raw_data(data_dir / setup, 1, nsteps, ax=ax, robot_every=every)
        what = (f"drawrawdata('{Path(setup).stem}', 1, {nsteps})" if nsteps is not None
                else f"drawrawdata('{Path(setup).stem}'): encoders only (no scan file)")
        _finish(ax, f"{what}\nodometry, a robot every {every} readings")

    return fig


# Line maps built by navbook.slam, drawn as floor plans (plotting.draw_floor_plan): the
# finite segments observed on every line and the estimated path (beyond the toolbox), over
# the toolbox's infinite lines (light).
SLAMMAPS: dict[str, tuple[str, int]] = {
    "slam_sjursflatline": ("sjursflat/sjursflatlinesetup.m", 280),
    "slam_bakery3": ("bakery/bakery3setup.m", 72),
}


def _slam_figure(name: str, data_dir: Path) -> Callable[[Axes], None]:
    setup, nsteps = SLAMMAPS[name]

    def fig(ax: Axes) -> None:
        from navbook.io import read_setup
        from navbook.slam import run_slam

        exp = read_setup(data_dir / setup)
        poses: list[np.ndarray] = []
        res = run_slam(exp, 1, nsteps, on_step=lambda r, m: poses.append(m.x[0:3].copy()))
        box = exp.params.axisvec
        box = None if box is None else np.asarray(box, dtype=float).ravel()
        out = P.draw_floor_plan(res.map, np.array(poses), ax=ax, infinite=True, axisvec=box,
                                color="b")
        _finish(ax, f"slam('{Path(setup).stem}', 1, {nsteps}): {len(res.map)} lines\n"
                "observed segments (blue), path; the toolbox's infinite lines (gray)",
                out["box"])

    return fig


def make_figure(name: str, data_dir: str | os.PathLike[str] | None = None) -> Figure:
    """Build one gallery figure (a pyplot-free :class:`~matplotlib.figure.Figure`).

    Parameters
    ----------
    name : str
        A key of :data:`FIGURES` or :data:`RAWDATA`.
    data_dir : path-like, optional
        The CAS datasets, for ``rawdata_*`` figures (default ``$NAVBOOK_DATA``).
    """
    if name in FIGURES:
        fn = FIGURES[name]
    elif name in RAWDATA or name in SLAMMAPS:
        d = data_dir or os.environ.get("NAVBOOK_DATA")
        if not d:
            raise ValueError(f"figure {name!r} needs the CAS datasets: set NAVBOOK_DATA")
        fn = (_rawdata_figure if name in RAWDATA else _slam_figure)(name, Path(d))
    else:
        known = ", ".join([*FIGURES, *RAWDATA, *SLAMMAPS])
        raise ValueError(f"unknown figure {name!r}; known: {known}")
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    fn(fig.add_subplot())
    return fig


def make_gallery(outdir: str | os.PathLike[str], names: Sequence[str] | None = None,
                 dpi: int = 110, data_dir: str | os.PathLike[str] | None = None
                 ) -> list[Path]:
    """Write figures as ``OUTDIR/<name>.png``.

    Parameters
    ----------
    outdir : path-like
        Created if missing.
    names : sequence of str, optional
        Figures to make; default all of :data:`FIGURES`.
    dpi : int
    data_dir : path-like, optional
        For ``rawdata_*`` figures.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names or list(FIGURES):
        fig = make_figure(name, data_dir)
        path = out / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        written.append(path)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m navbook.gallery OUTDIR [NAME ...] [--rawdata]``."""
    ap = argparse.ArgumentParser(prog="python -m navbook.gallery", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("outdir", help="folder for the PNG files")
    ap.add_argument("names", nargs="*", help="figures to make (default: all manual examples)")
    ap.add_argument("--rawdata", action="store_true",
                    help="also the drawrawdata plots of section 1.3 and two SLAM line maps "
                         "(needs NAVBOOK_DATA)")
    ap.add_argument("--dpi", type=int, default=110)
    args = ap.parse_args(argv)
    names = list(args.names) or list(FIGURES)
    if args.rawdata:
        names += [n for n in [*RAWDATA, *SLAMMAPS] if n not in names]
    try:
        for p in make_gallery(args.outdir, names, dpi=args.dpi):
            print(p)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
