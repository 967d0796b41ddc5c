"""The gallery (navbook.gallery) runs headless and writes one readable PNG per figure."""

from __future__ import annotations

import os
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import pytest

from navbook import gallery

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MANUAL = {"drawrobot", "drawprobellipse", "drawtransform", "meanwm", "icompound",
          "drawarrow", "drawellipse", "drawlabel", "drawreference", "drawroundedrect",
          "minimap"}


def test_the_manual_examples_are_all_there():
    assert MANUAL <= set(gallery.FIGURES)


@pytest.mark.parametrize("name", sorted(gallery.FIGURES))
def test_figure_has_title_metre_axes_and_equal_aspect(name):
    fig = gallery.make_figure(name)
    (ax,) = fig.axes
    assert ax.get_title()
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert ax.get_aspect() == 1.0
    assert ax.lines or ax.patches


def test_make_gallery_writes_pngs(tmp_path):
    import matplotlib.pyplot as plt

    paths = gallery.make_gallery(tmp_path / "out", dpi=40)
    assert {p.stem for p in paths} == set(gallery.FIGURES)
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 2000
    assert plt.get_fignums() == []  # no pyplot figures left behind


def test_command_line(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-m", "navbook.gallery", str(tmp_path), "minimap",
                        "drawrobot", "--dpi", "40"], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "minimap.png").is_file() and (tmp_path / "drawrobot.png").is_file()
    r = subprocess.run([sys.executable, "-m", "navbook.gallery", str(tmp_path), "nosuch"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 2 and "unknown figure 'nosuch'" in r.stderr


def test_rawdata_figure(tmp_path, data_dir):
    (p,) = gallery.make_gallery(tmp_path, ["rawdata_atrium"], dpi=40, data_dir=data_dir)
    assert p.read_bytes()[:8] == PNG_MAGIC


def test_rawdata_needs_the_data(monkeypatch):
    monkeypatch.delenv("NAVBOOK_DATA", raising=False)
    with pytest.raises(ValueError, match="NAVBOOK_DATA"):
        gallery.make_figure("rawdata_atrium")


def test_slam_floor_plan_figure(data_dir):
    from matplotlib.lines import Line2D

    fig = gallery.make_figure("slam_bakery3", data_dir)
    (ax,) = fig.axes
    # finite segments: NaN-separated polylines, one per line feature that was observed
    seg_lines = [h for h in ax.lines if isinstance(h, Line2D)
                 and any(x != x for x in h.get_xdata())]
    assert len(seg_lines) >= 10
    assert "lines" in ax.get_title()
    # the estimated path: the robot's pose after every step, ending at the final map's robot
    from navbook.slam import run_slam

    res = run_slam(data_dir / "bakery" / "bakery3setup.m", 1, 72)
    paths = [h for h in ax.lines if h.get_label() == "SLAM estimate"]
    assert len(paths) == 1
    xy = paths[0].get_xydata()
    assert len(xy) == 72 and abs(xy[-1] - res.map.x[0:2]).max() < 1e-12
    # the infinite lines are there too, faint, clipped to the view
    assert ax.get_xlim() == tuple(res.experiment.params.axisvec[:2])
