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


# ------------------------------------------------------------------ 6. closed streams
def _navbook(args, *, close=(), cwd=None, timeout=120):
    """Run ``python -m navbook ARGS`` in a child with the file descriptors ``close``
    closed (as the shell's ``>&-``, ``2>&-``)."""
    import os
    import subprocess
    import sys

    def pre():
        for fd in close:
            os.close(fd)

    return subprocess.run([sys.executable, "-m", "navbook", *map(str, args)], cwd=cwd,
                          preexec_fn=pre, capture_output=not close, timeout=timeout,
                          env={**os.environ, "MPLBACKEND": "Agg"})


@pytest.mark.parametrize("close", [(1,), (2,), (1, 2)])
def test_closed_standard_streams_still_write_the_files(small_run, tmp_path, close):
    setup, _ = small_run
    out = tmp_path / "m.json"
    r = _navbook(["slam", setup, "--steps", "2", "--save-map", out], close=close)
    assert r.returncode == 0
    assert json.loads(out.read_text())["format"] == "navbook-map"
    r = _navbook(["slam", setup, "--steps", "2", "--quiet"], close=close)
    assert r.returncode == 0


def test_error_with_closed_stdout_is_exit_2(tmp_path):
    r = _navbook(["slam", tmp_path / "nosuch.m", "--steps", "2"], close=(1,))
    assert r.returncode == 2


def test_broken_pipes_do_not_stop_the_run(small_run, tmp_path):
    import os
    import subprocess
    import sys

    setup, _ = small_run
    out = tmp_path / "m.json"
    p = subprocess.Popen([sys.executable, "-m", "navbook", "slam", str(setup),
                          "--save-map", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, env={**os.environ, "MPLBACKEND": "Agg"})
    p.stdout.close()                       # the reader is gone before the first byte
    assert p.wait(timeout=120) in (0, 120)
    assert out.is_file()


# ------------------------------------------------------------------ 5. consistency input
@pytest.fixture(scope="module")
def history_csv(small_run, tmp_path_factory):
    setup, _ = small_run
    out = tmp_path_factory.mktemp("hist") / "h.csv"
    navbook.run_slam(setup).write_history_csv(out)
    return out


def _history_edit(src: Path, dst: Path, fn) -> Path:
    import csv

    rows = list(csv.reader(src.open()))
    fn(rows[0], rows[1:])
    with dst.open("w", newline="") as f:
        csv.writer(f).writerows(rows)
    return dst


def _all_variances(h, rows, v="-1"):
    for r in rows:
        for c in ("Cxx", "Cyy", "Cthetatheta"):
            r[h.index(c)] = v


HISTORY_CASES = {
    "negative": (_all_variances, 2, "positive semi-definite"),
    "indefinite": (lambda h, rows: rows[2].__setitem__(h.index("Cxy"), "10"), 4,
                   "positive semi-definite"),
    "huge_x": (lambda h, rows: rows[1].__setitem__(h.index("x"), "1e308"), 3, "pose"),
    "asymmetric_big": (lambda h, rows: _all_variances(h, rows, "1e300"), 2, "beyond"),
}


@pytest.mark.parametrize("case", sorted(HISTORY_CASES))
def test_consistency_refuses_bad_covariances_naming_the_row(small_run, history_csv,
                                                            tmp_path, case):
    from navbook.consistency import HistoryFileError, check

    setup, _ = small_run
    fn, line, words = HISTORY_CASES[case]
    bad = _history_edit(history_csv, tmp_path / "h.csv", fn)
    with pytest.raises(HistoryFileError, match=words) as ei:
        check(bad, setup.parent / "truth.csv")
    assert ei.value.line == line
    check(history_csv, setup.parent / "truth.csv")        # the original is fine


def test_consistency_refuses_files_that_are_not_text(small_run, tmp_path, capsys):
    from navbook import cli

    setup, _ = small_run
    f = tmp_path / "environ"
    f.write_bytes(b"HOME=/root\x00PATH=/bin\x00")
    assert cli.main(["consistency", str(f), str(setup.parent / "truth.csv")]) == 2
    err = capsys.readouterr().err
    assert "NUL" in err and "HOME" not in err and "PATH" not in err


def test_check_arrays_explains_bad_shapes_and_values():
    from navbook.consistency import check_arrays
    from navbook.io import NavbookInputError

    x = np.zeros((4, 3))
    C = np.tile(np.eye(3), (4, 1, 1))
    assert check_arrays(np.arange(1, 5), x, C, x).verdict == "pessimistic"
    with pytest.raises(NavbookInputError, match="one row per step"):
        check_arrays(np.arange(1, 4), x, C, x)
    with pytest.raises(NavbookInputError, match="shape"):
        check_arrays(np.arange(1, 5), x, C[:, :2], x)
    with pytest.raises(NavbookInputError, match="complex"):
        check_arrays(np.arange(1, 5), x + 1j, C, x)
    C2 = C.copy()
    C2[2] = -np.eye(3)
    with pytest.raises(NavbookInputError, match="row 2"):
        check_arrays(np.arange(1, 5), x, C2, x)
    with pytest.raises(NavbookInputError, match="row 1"):
        check_arrays(np.arange(1, 5), np.array([[0, 0, 0], [1e308, 0, 0], [0] * 3, [0] * 3]),
                     C, x)


# ------------------------------------------------------------------ 4. names become code
@pytest.mark.parametrize("name", ["evil'; params.robot.b = 50; %", "it''s % a \"name\"",
                                  "é ü 中 – ok"])
def test_world_names_are_quoted_in_the_setup(tmp_path, name):
    from navbook.io import read_setup
    from navbook.sim import shipped_world, simulate, write_experiment

    w = shipped_world("beacons")
    d = w.to_dict()
    d["name"] = name
    (tmp_path / "w.json").write_text(json.dumps(d))
    from navbook.sim import read_world

    world = read_world(tmp_path / "w.json")
    setup = write_experiment(simulate(world, 3, seed=1), tmp_path / "run")
    exp = read_setup(setup)
    assert exp.robot.b == 0.4 and exp.robot.name == f"simulated ({name})"
    assert setup.parent == tmp_path / "run" and "'" not in setup.name


@pytest.mark.parametrize("name", ["a\nparams.robot.b = 50;", "x" * 5000, "", 7, "\x00"])
def test_world_names_that_cannot_be_names_are_refused(tmp_path, name):
    from navbook.sim import WorldFileError, read_world, shipped_world

    d = shipped_world("beacons").to_dict()
    d["name"] = name
    (tmp_path / "w.json").write_text(json.dumps(d))
    if name == "":                               # no name: the file's stem
        assert read_world(tmp_path / "w.json").name == "w"
        return
    with pytest.raises(WorldFileError, match="field name") as ei:
        read_world(tmp_path / "w.json")
    assert len(str(ei.value)) < 200 + len(str(tmp_path))


# ------------------------------------------------------------------ 3. world JSON, simulate
def _world(tmp_path, d, name="w.json"):
    from navbook.sim import read_world

    (tmp_path / name).write_text(json.dumps(d))
    return read_world(tmp_path / name)


def test_a_short_open_path_ends_the_run_cleanly_saying_so(tmp_path):
    from navbook.sim import simulate, write_experiment

    w = _world(tmp_path, {"path": [[0, 0], [0.05, 0]]})
    run = simulate(w, 20, seed=1)
    assert 1 <= run.n_steps < 20 and "open path" in run.note
    w = _world(tmp_path, {"path": [[0, 0], [2, 0]], "walls": [[-1, -1, 3, -1]]}, "o.json")
    run = simulate(w, 200, seed=1)
    assert run.n_steps < 200 and "open path" in run.note
    setup = write_experiment(run, tmp_path / "run")
    navbook.run_slam(setup)                      # what was written is a usable experiment


def test_a_closed_path_is_driven_again(tmp_path):
    from navbook.sim import shipped_world, simulate

    w = shipped_world("beacons")
    once = simulate(w, seed=2).n_steps
    run = simulate(w, 2 * once + 5, seed=2)
    assert run.n_steps == 2 * once + 5 and run.note == ""


@pytest.mark.parametrize("setting", [
    {"b": 1e300}, {"dt": 1e300}, {"windowsize": 4}, {"fusealpha": 5}, {"minlength": -1},
    {"C0": 1e300}, {"stdrho": 1e9}, {"alpha": 1}, {"xs": (1e9, 0, 0)}, {"Cb": 1e-300},
    {"rs": 1e300}, {"v": 1e300}, {"w_max": 1e300}, {"reach": 1e300}, {"kl": 1e300},
    {"anglereso": 1e-7}, {"beacon_hits": 10**8}, {"scan_every": 10**8}, {"rl": 1e-300},
])
def test_every_simulation_setting_is_checked_as_the_setup_it_writes(setting):
    from navbook.io import NavbookInputError
    from navbook.sim import SimConfig

    with pytest.raises(NavbookInputError) as ei:
        SimConfig().with_fields(setting)
    assert f"--set {next(iter(setting))}" in str(ei.value)


def test_the_cost_of_a_simulation_is_refused_before_it_starts():
    from navbook.io import NavbookInputError
    from navbook.sim import SimConfig, shipped_world, simulate

    cfg = SimConfig().with_fields({"anglereso": 1e-4, "beacon_hits": 1000})
    with pytest.raises(NavbookInputError, match="at most .* steps"):
        simulate(shipped_world("corridor"), 20000, config=cfg)


def test_twenty_thousand_walls_in_memory_proportional_to_size(tmp_path):
    import subprocess
    import sys

    rng = np.random.default_rng(1)
    x, y = rng.uniform(-20, 20, 20000), rng.uniform(3, 40, 20000)
    walls = np.column_stack([x, y, x + 0.5, y + 0.2]).round(3).tolist()
    (tmp_path / "w.json").write_text(json.dumps(
        {"name": "many", "walls": walls, "path": [[0, 0], [6, 0], [6, 2], [0, 2], [0, 0]]}))
    code = (
        "import resource, sys, navbook.sim as s\n"
        "w = s.read_world(sys.argv[1])\n"
        "setup = s.write_experiment(s.simulate(w, 5, seed=1), sys.argv[2])\n"
        "a = s.known_association(setup)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "w.json"),
                        str(tmp_path / "run")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) < 400_000           # KB: no dense 40 003² covariance
    size = (tmp_path / "run" / "world.json").stat().st_size
    assert size < 5_000_000
    from navbook.map import StochasticMap

    assert json.loads((tmp_path / "run" / "world.json").read_text())["covariance"] == "zero"
    small = tmp_path / "small"
    from navbook.sim import shipped_world, simulate, write_experiment

    write_experiment(simulate(shipped_world("beacons"), 3, seed=1), small)
    m = StochasticMap.load(small / "world.json")
    assert len(m) == 12 and not m.C.any()


def test_stale_temporary_folders_are_removed_and_errors_leave_none(tmp_path, monkeypatch):
    from navbook import sim

    stale = tmp_path / ".run.navbook-tmp-999999999-abc"
    stale.mkdir()
    (stale / "big.scn").write_text("x")
    run = sim.simulate(sim.shipped_world("beacons"), 3, seed=1)
    sim.write_experiment(run, tmp_path / "run")
    assert not stale.exists()

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "_write_world_map", boom)
    with pytest.raises(KeyboardInterrupt):
        sim.write_experiment(run, tmp_path / "run2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_killed_simulate_leaves_no_temporary_folder(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    code = (
        "import sys, time, navbook.sim as s\n"
        "run = s.simulate(s.shipped_world('beacons'), 3, seed=1)\n"
        "orig = s._write_world_map\n"
        "def slow(*a):\n"
        "    orig(*a); print('writing', flush=True); time.sleep(60)\n"
        "s._write_world_map = slow\n"
        "from navbook.cli import _terminate_cleanly\n"
        "with _terminate_cleanly():\n"
        "    s.write_experiment(run, sys.argv[1])\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "run")],
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing"
    os.kill(p.pid, signal.SIGTERM)
    p.wait(timeout=60)
    time.sleep(0.1)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ 9. state between runs
def test_one_known_association_serves_two_runs_like_fresh_ones():
    from navbook.datasets import load
    from navbook.sim import known_association

    exp = load("sim-beacons")
    shared = known_association(exp)
    first = navbook.run_slam(exp, steps=60, associate=shared)
    second = navbook.run_slam(exp, steps=60, associate=shared)
    fresh = navbook.run_slam(exp, steps=60, associate=known_association(exp))
    assert len(second.map) == len(fresh.map) == len(first.map)
    assert np.array_equal(second.map.x, fresh.map.x)
    assert np.array_equal(second.map.C, fresh.map.C)


def test_localization_keeps_summaries_unless_asked(small_run):
    import pickle

    from navbook.localization import run_localization

    setup, _ = small_run
    world = setup.parent / "world.json"
    seen = []
    short = run_localization(setup, world, on_step=lambda s, m: seen.append(s))
    full = run_localization(setup, world, keep="full")
    assert all(s.observations is None for s in short.history)
    assert all(s.observations is not None for s in seen)     # on_step sees the full step
    assert np.array_equal(short.history_array(), full.history_array())
    assert [s.n_obs for s in short.history] == [s.n_obs for s in full.history]
    assert len(pickle.dumps(short.history)) < len(pickle.dumps(full.history))
    with pytest.raises(ValueError, match="keep"):
        run_localization(setup, world, keep="all")


# ------------------------------------------------------------------ 7. messages
LONG = "k" * 3000


def _longest_run(text: str) -> int:
    return max((len(w) for w in text.split()), default=0)


@pytest.mark.parametrize("argv", [
    ["slam", "SETUP", "--set", f"{LONG}=1"],
    ["slam", "SETUP", "--set", f"alpha={LONG}"],
    ["simulate", "OUT", "--world", "beacons", "--set", f"{LONG}=1"],
    [LONG],
    ["slam", "SETUP", "--compat", f"--{LONG}"],
    ["datasets", "--root", f"/{LONG}"],
    ["slam", LONG],
    ["localize", "SETUP", "--map", f"/{LONG}/m.json"],
    ["slam", "SETUP", "--save-map", f"/{LONG}/m.json"],
])
def test_no_message_echoes_more_than_an_excerpt(small_run, tmp_path, capsys, argv):
    from navbook import cli

    setup, _ = small_run
    argv = [str(setup) if a == "SETUP" else str(tmp_path / "o") if a == "OUT" else a
            for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("navbook: error:") and err.count("\n") == 1
    assert _longest_run(err) <= 120 and len(err) < 1000


def test_a_long_world_name_does_not_show_the_temporary_folder(tmp_path, capsys):
    from navbook import cli
    from navbook.sim import shipped_world

    d = shipped_world("beacons").to_dict()
    d["name"] = "n" * 5000
    (tmp_path / "w.json").write_text(json.dumps(d))
    assert cli.main(["simulate", str(tmp_path / "run"), "--world", str(tmp_path / "w.json"),
                     "--steps", "2"]) == 2
    err = capsys.readouterr().err
    assert "navbook-tmp" not in err and _longest_run(err) <= 120
    assert list(tmp_path.iterdir()) == [tmp_path / "w.json"]


def test_matrices_are_not_printed_in_messages():
    from navbook.stats import check_covariance, mahalanobis

    C = np.eye(300)
    C[0, 1] = 0.5
    with pytest.raises(ValueError) as ei:
        check_covariance(C)
    assert len(str(ei.value)) < 200 and "C[0, 1]" in str(ei.value)
    with pytest.raises(ValueError) as ei:
        check_covariance(-np.eye(300))
    assert len(str(ei.value)) < 200 and "eigenvalue" in str(ei.value)
    with pytest.raises(ValueError) as ei:
        mahalanobis(np.ones(300), -np.eye(300))
    assert len(str(ei.value)) < 200


def test_geometry_refuses_complex_and_ragged_input():
    from navbook.geometry import (
        compound,
        diffangleunwrap,
        icompound,
        j1comp,
        setangletorange,
        wrap_angle,
    )

    with pytest.raises(TypeError, match="complex"):
        compound([1 + 1j, 0, 0], [0, 0, 0])
    with pytest.raises(TypeError, match="complex"):
        icompound(np.array([1, 2, 3], dtype=complex))
    with pytest.raises(TypeError, match="complex"):
        j1comp([0, 0, 0], [0, 0, 1j])
    with pytest.raises(TypeError, match="complex"):
        setangletorange(np.complex128(1 + 2j))
    with pytest.raises(TypeError, match="complex"):
        wrap_angle([1j, 2])
    with pytest.raises(TypeError, match="complex"):
        diffangleunwrap(1j, 0.5)
    with pytest.raises(ValueError, match="ragged"):
        compound([[0, 0, 0], [1, 2]], [0, 0, 0])
    with pytest.raises(TypeError, match="numbers"):
        compound(["a", "b", "c"], [0, 0, 0])
    assert np.allclose(compound([1, 2, 0.5], [1, 0, 0]),
                       [1 + np.cos(0.5), 2 + np.sin(0.5), 0.5])


def test_map_extras_unknown_to_the_robot_are_named(small_run, tmp_path):
    from navbook.map import MapFileError, StochasticMap

    _, good = small_run
    bad = _edited(good, tmp_path / "m.json", _set(["entities", 0, "extras", "wheels"], 3))
    with pytest.raises(MapFileError, match="unknown key 'wheels'") as ei:
        StochasticMap.load(bad)
    assert "unexpected keyword" not in str(ei.value)


def test_localization_refuses_a_map_in_code_with_a_feature_at_1e15(small_run):
    from navbook.localization import run_localization
    from navbook.map import MapFileError, StochasticMap

    setup, good = small_run
    m = StochasticMap.load(good)
    e = next(e for e in m if e.cls.kind == "point")
    m.x[e.slice] = [1e15, 1e15]
    with pytest.raises(MapFileError, match=r"state\[\d+\]"):
        run_localization(setup, m, steps=3)
