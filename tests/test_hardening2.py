"""Hardening, second round (issue 22): large covariances, map JSON, closed streams,
consistency input, names that become code, simulate's bounds, messages, state between
runs. Each test is one of the issue's reproductions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import navbook
import navbook.sim  # noqa: F401  (registers the sim-* datasets)
from navbook.slam import SlamNumericalError


# ------------------------------------------------------------------ 1. large robot.C
@pytest.mark.parametrize("scale", [1e6, 1e8])
def test_large_initial_covariance_runs_and_stays_symmetric(scale):
    res = navbook.run_slam("sim-beacons", overrides={"robot.C": scale * np.eye(3)})
    C = res.map.C
    assert len(res.map) > 0
    assert np.array_equal(C, C.T)                     # symmetric by construction
    assert np.linalg.eigvalsh(C).min() >= -1e-9 * np.abs(C).max()


def test_integrate_new_symmetrises_the_new_block():
    from navbook.features import PointFeature
    from navbook.map import StochasticMap
    from navbook.robots import DiffDriveRobot
    from navbook.slam import integrate_new

    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 3)) * 1e4
    m = StochasticMap()
    m.add(DiffDriveRobot(x=[1.0, 2.0, 0.7], C=A @ A.T))
    obs = [PointFeature(None, rng.normal(size=2) * 5, np.diag([1e-3, 2e-3]))
           for _ in range(6)]
    integrate_new(m, obs, range(6))
    assert np.array_equal(m.C, m.C.T)


def test_filterpy_with_a_large_covariance_succeeds_or_says_why():
    pytest.importorskip("filterpy")
    try:
        navbook.run_slam("sim-beacons", update="filterpy",
                         overrides={"robot.C": 1e6 * np.eye(3)})
    except SlamNumericalError as e:
        assert "filterpy" in str(e) and "robot.C" in str(e)


# ------------------------------------------------------------------ 2. map JSON
@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """``navbook simulate run1 --world beacons --steps 12 --seed 5`` and its SLAM map."""
    from navbook.sim import shipped_world, simulate, write_experiment

    base = tmp_path_factory.mktemp("run")
    setup = write_experiment(simulate(shipped_world("beacons"), 12, seed=5), base / "run1")
    res = navbook.run_slam(setup)
    res.map.save(base / "map.json")
    return setup, base / "map.json"


def _edited(src: Path, dst: Path, fn) -> Path:
    d = json.loads(src.read_text())
    fn(d)
    dst.write_text(json.dumps(d))
    return dst


def _set(path, value):
    def fn(d):
        *head, last = path
        for k in head:
            d = d[k]
        d[last] = value
    return fn


MAP_CASES = {
    "huge_int": ("state", None),
    "time_abc": ("time", _set(["time"], "abc")),
    "time_null": ("time", _set(["time"], None)),
    "formtype_inf": ("entities[0].extras.formtype",
                     _set(["entities", 0, "extras", "formtype"], float("inf"))),
    "deep": (None, None),
    "far": ("state[3]", _set(["state", 3], 1e15)),
    "negative_variance": ("covariance[3][3]", _set(["covariance", 3, 3], -1.0)),
    "asymmetric": ("covariance[3][4]", _set(["covariance", 3, 4], 1.0)),
    "long_format": ("format", _set(["format"], "x" * 200000)),
    "long_id": ("entities[1].id", _set(["entities", 1, "id"], "x" * 200000)),
    "long_index": ("entities[1].index", _set(["entities", 1, "index"], ["x" * 200000])),
    "long_extra": ("entities[0].extras", _set(["entities", 0, "extras", "y" * 200000], 1)),
    "long_type": ("entities[1].type", _set(["entities", 1, "type"], "y" * 200000)),
}


@pytest.mark.parametrize("case", sorted(MAP_CASES))
def test_bad_map_files_are_one_line_errors_naming_file_and_field(small_run, tmp_path,
                                                                 case):
    from navbook.map import MapFileError, StochasticMap

    _, good = small_run
    field, fn = MAP_CASES[case]
    bad = tmp_path / f"{case}.json"
    if case == "huge_int":
        bad.write_text(good.read_text().replace('"state": [', '"state": [1' + "0" * 400 + ", ",
                                                1))
    elif case == "deep":
        bad.write_text("[" * 100000 + "]" * 100000)
    else:
        _edited(good, bad, fn)
    with pytest.raises(MapFileError) as ei:
        StochasticMap.load(bad)
    msg = str(ei.value)
    assert "\n" not in msg and str(bad) in msg and len(msg) < 400 + len(str(bad))
    if field is not None:
        assert f"field {field}" in msg


def test_indefinite_map_covariance_is_refused(small_run, tmp_path):
    from navbook.map import MapFileError, StochasticMap

    _, good = small_run
    d = json.loads(good.read_text())
    C = np.array(d["covariance"])
    C[3, 4] = C[4, 3] = 10 * np.sqrt(C[3, 3] * C[4, 4]) + 1.0    # symmetric, indefinite
    d["covariance"] = C.tolist()
    (tmp_path / "m.json").write_text(json.dumps(d))
    with pytest.raises(MapFileError, match="positive semi-definite"):
        StochasticMap.load(tmp_path / "m.json")
    StochasticMap.load(good)                                        # the good one loads


def test_localize_with_a_bad_map_exits_2_with_one_line(small_run, tmp_path, capsys):
    from navbook import cli

    setup, good = small_run
    bad = _edited(good, tmp_path / "far.json", _set(["state", 3], 1e15))
    assert cli.main(["localize", str(setup), "--map", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "state[3]" in err[0]
    assert cli.main(["localize", str(setup), "--map", str(good)]) == 0


def test_deep_world_file_is_an_error(tmp_path):
    from navbook.sim import WorldFileError, read_world

    (tmp_path / "w.json").write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(WorldFileError, match="nested"):
        read_world(tmp_path / "w.json")
