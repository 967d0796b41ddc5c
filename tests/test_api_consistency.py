"""API consistency (issue 14, item 7)."""

from __future__ import annotations

import inspect

import numpy as np

import navbook
from navbook import extraction, robots, slam
from navbook.features import PointFeature
from navbook.map import StochasticMap


def test_the_lazy_run_slam_is_listed_by_dir():
    assert "run_slam" in dir(navbook)
    assert navbook.run_slam is slam.run_slam


def test_every_public_slam_name_exists_and_check_map_covariance_is_one():
    assert "check_map_covariance" in slam.__all__
    for name in slam.__all__:
        assert hasattr(slam, name), name


def test_a_feature_prediction_has_names():
    m = StochasticMap()
    m.add(robots.DiffDriveRobot("r", [1.0, 0.5, 0.3], 0.01 * np.eye(3)))
    m.add(PointFeature(None, [4.0, 2.0], 0.01 * np.eye(2)))
    fp = slam.predict_measurements(m).feature(0)
    assert isinstance(fp, slam.FeaturePrediction)
    z, C, H_r, H_m, idx = fp                     # still unpacks as before
    assert fp.z is z and fp.C is C and fp.H_r is H_r and fp.H_m is H_m and fp.idx is idx
    assert H_r.shape == (2, 3) and H_m.shape == (2, 2) and list(idx) == [3, 4]


def test_extract_lines_has_one_return_type():
    assert "return_tables" not in inspect.signature(extraction.extract_lines).parameters
    assert inspect.signature(extraction.extract_line_tables).return_annotation in (
        "LineTables", extraction.LineTables)


def test_robots_do_not_shadow_pathlib_path():
    assert not hasattr(robots, "Path") and "Path" not in robots.__all__
    assert "Trajectory" in robots.__all__


def test_sim_names_resolve_once_navbook_sim_is_imported(tmp_path):
    """datasets does not import sim (a higher floor): sim registers its experiments, and a
    fresh process that has not imported it is told how to get them."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "NAVBOOK_CACHE": str(tmp_path / "cache")}
    code = ("import navbook.datasets as d\n"
            "try:\n    d.load('sim-beacons')\nexcept d.DatasetNotFoundError as e:\n"
            "    print('ERR', e)\n"
            "import navbook.sim\nprint('OK', d.load('sim-beacons').name)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env).stdout
    assert "ERR" in out and "once navbook.sim is imported" in out
    assert "OK sim-beacons" in out
