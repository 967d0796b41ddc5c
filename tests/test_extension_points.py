"""Extension points that don't leak (issue 14, item 2).

A registered robot subclass and a toy feature type -- with its extractor, its map hooks
and its drawer, each plugged in through a registry -- run through ``run_slam``,
``compare_modes``, ``draw_map``, ``draw_raw_data``, ``navbook rawdata`` and ``navbook
slam --plot`` without any change to navbook.
"""

from __future__ import annotations

import numpy as np
import pytest

from navbook import extraction, features, plotting, robots, sim
from navbook.cli import main
from navbook.extraction import extract_beacons, register_extractor
from navbook.features import Feature, PointFeature
from navbook.io import read_setup
from navbook.robots import DiffDriveRobot
from navbook.slam import compare_modes, run_slam


class _Fixture:
    """The plug-ins, defined inside a fixture so that the registries are cleaned up."""


@pytest.fixture
def plugins():
    calls: dict[str, int] = {"world_extras": 0, "merge_extras": 0, "draw": 0}

    class MyBot(DiffDriveRobot):
        """A differential-drive robot of another kind (the setup's params.robot.class)."""

        kind = "mybot"

    class Landmark(Feature):
        """A point landmark that counts how often it was observed (in its extras)."""

        dim = 2
        kind = "landmark"
        typename = "landmark"

        def __init__(self, id, x, C=None, seen=0):
            super().__init__(id, x, C)
            self.seen = int(seen)

        def extras(self):
            return {"seen": self.seen}

        @classmethod
        def predict(cls, x_f, x_r):
            return PointFeature.predict(x_f, x_r)

        @classmethod
        def integrate(cls, z, C_z, x_r, C_r):
            return PointFeature.integrate(z, C_z, x_r, C_r)

        @classmethod
        def innovation(cls, z_obs, z_pred):
            return PointFeature.innovation(z_obs, z_pred)

        def world_extras(self, x_r):
            calls["world_extras"] += 1
            return {"seen": 1}

        def merge_extras(self, extras, x_r, x_f):
            calls["merge_extras"] += 1
            extras["seen"] = extras.get("seen", 0) + 1

    def extract_landmarks(readings, sensor, params):
        return [Landmark(f.id, f.x, f.C) for f in extract_beacons(readings, sensor, params)]

    def draw_landmark(feature, ax, frame=None, ids=True, color="k", **kw):
        calls["draw"] += 1
        return ax.plot(*feature.x, "s", color=color)

    register_extractor("extractlandmarks", extract_landmarks)
    plotting.register_feature_drawer("landmark", draw_landmark)
    ns = _Fixture()
    ns.MyBot, ns.Landmark, ns.calls = MyBot, Landmark, calls
    try:
        yield ns
    finally:
        robots.ROBOT_TYPES.unregister("mybot")
        features.FEATURE_TYPES.unregister("landmark")
        extraction.EXTRACTORS.unregister("extractlandmarks")
        plotting.DRAWERS.unregister("landmark")


@pytest.fixture
def setups(tmp_path):
    """A simulated experiment (walls and beacons), as written and with the plug-ins."""
    run = sim.simulate(sim.shipped_world("beacons"), steps=25, seed=4)
    plain = sim.write_experiment(run, tmp_path / "run", "simb")
    text = plain.read_text()
    assert "params.robot.class = 'robotdd';" in text
    assert "params.sensor3.extractionfnc = 'extractbeacons';" in text
    text = (text.replace("params.robot.class = 'robotdd';", "params.robot.class = 'mybot';")
            .replace("'extractbeacons'", "'extractlandmarks'"))
    mine = plain.with_name("minesetup.m")
    mine.write_text(text)
    return plain, mine


def test_run_slam_uses_the_robot_and_feature_hooks(plugins, setups):
    plain, mine = setups
    a = run_slam(read_setup(plain))
    b = run_slam(read_setup(mine))
    assert type(b.map.robot) is plugins.MyBot
    # the same estimates: the subclass and the toy type compute what robotdd and points do
    np.testing.assert_array_equal(a.history_array(), b.history_array())
    np.testing.assert_array_equal(a.map.x, b.map.x)
    kinds_a = [e.kind for e in a.map]
    kinds_b = [e.kind for e in b.map]
    assert kinds_b == ["landmark" if k == "point" else k for k in kinds_a]
    assert "landmark" in kinds_b and "arline" in kinds_b
    # the hooks ran: one world_extras per new landmark, one merge_extras per pairing
    lm = [e for e in b.map if e.kind == "landmark"]
    assert plugins.calls["world_extras"] == len(lm)
    assert plugins.calls["merge_extras"] > 0
    assert sum(e.extras["seen"] for e in lm) == len(lm) + plugins.calls["merge_extras"]
    # the lines still get their segments through the same hooks
    assert all(e.extras.get("endpoints") is not None for e in b.map if e.kind == "arline")


def test_compare_modes_reports_a_new_type_by_its_own_names(plugins, setups):
    _, mine = setups
    c = compare_modes(read_setup(mine), steps=15)
    assert c.features_compat == c.features_default > 0
    assert "landmark" in c.feature_differences        # Feature.differences' default name
    assert c.point_position is None                    # no PointFeature in this map
    assert c.line_alpha is not None and c.line_r is not None


def test_draw_map_dispatches_by_class(plugins, setups):
    from matplotlib.figure import Figure

    _, mine = setups
    res = run_slam(read_setup(mine), steps=15)
    n = sum(e.kind == "landmark" for e in res.map)
    ax = Figure().add_subplot()
    artists = plotting.draw_map(res.map, ax=ax, segments=True)
    assert artists and plugins.calls["draw"] == n > 0


def test_draw_raw_data_replays_a_registered_robot(plugins, setups):
    from matplotlib.figure import Figure

    plain, mine = setups
    a = plotting.draw_raw_data(read_setup(plain), ax=Figure().add_subplot())
    b = plotting.draw_raw_data(read_setup(mine), ax=Figure().add_subplot())
    np.testing.assert_array_equal(a["poses"], b["poses"])
    assert len(b["poses"]) > 25


def test_cli_rawdata_and_slam_plot_with_the_plugins(plugins, setups, tmp_path, capsys):
    _, mine = setups
    raw, fig = tmp_path / "raw.png", tmp_path / "map.png"
    assert main(["rawdata", str(mine), "--plot", str(raw)]) == 0
    assert main(["slam", str(mine), "--quiet", "--plot", str(fig)]) == 0
    assert raw.stat().st_size > 0 and fig.stat().st_size > 0
    assert plugins.calls["draw"] > 0


def test_the_odometry_sensor_is_declared_by_the_robot_class(plugins, setups, tmp_path):
    """A robot whose odometry is sensor 2: SLAM, its check and the raw-data replay read
    that sensor, not sensor 1."""
    plain, _ = setups
    text = plain.read_text()
    # swap the numbers of the encoder and laser sensors
    text = (text.replace("params.sensor1.", "params.sensorX.")
            .replace("params.sensor2.", "params.sensor1.")
            .replace("params.sensorX.", "params.sensor2.")
            .replace("params.mastersensid = 2;", "params.mastersensid = 1;")
            .replace("params.robot.class = 'robotdd';", "params.robot.class = 'swapbot';"))
    swapped = plain.with_name("swappedsetup.m")
    swapped.write_text(text)

    class SwapBot(DiffDriveRobot):
        kind = "swapbot"
        odometry_sensor = 2

    try:
        exp = read_setup(swapped)
        assert robots.odometry_sensor(exp) == 2
        from navbook.slam import slam_problems

        assert slam_problems(exp) == []
        a = run_slam(read_setup(plain))
        b = run_slam(exp)
        np.testing.assert_array_equal(a.map.x, b.map.x)
        from matplotlib.figure import Figure

        ra = plotting.draw_raw_data(read_setup(plain), ax=Figure().add_subplot())
        rb = plotting.draw_raw_data(exp, ax=Figure().add_subplot())
        np.testing.assert_array_equal(ra["poses"], rb["poses"])
        bad = exp.with_overrides({"sensor2.indexstr": "1,2,3"})
        assert [e.field for e in slam_problems(bad)] == ["params.sensor2.indexstr"]
    finally:
        robots.ROBOT_TYPES.unregister("swapbot")
