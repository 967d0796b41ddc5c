"""``navbook slam --method ekf|graph|fastslam``: one map JSON and one history format for
every method, read back by ``navbook localize`` and ``navbook consistency`` (issue 25,
item 4)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from navbook.cli import main
from navbook.map import StochasticMap
from navbook.slam import HISTORY_HEADER


@pytest.fixture(scope="module")
def sim_setup(tmp_path_factory):
    import navbook.sim as sim

    run = sim.simulate(sim.shipped_world("beacons"), steps=40, seed=9)
    return sim.write_experiment(run, tmp_path_factory.mktemp("cli") / "run")


@pytest.mark.parametrize("method", ["ekf", "graph", "fastslam"])
def test_every_method_writes_the_same_files(sim_setup, tmp_path, capsys, method) -> None:
    mp, hist = tmp_path / "m.json", tmp_path / "h.csv"
    rc = main(["slam", str(sim_setup), "--method", method, "--particles", "30", "--seed", "2",
               "--save-map", str(mp), "--history", str(hist), "--quiet"])
    assert rc == 0
    rows = list(csv.reader(hist.open()))
    assert tuple(rows[0]) == HISTORY_HEADER and len(rows) == 41
    m = StochasticMap.load(mp)
    assert len(m) >= 5 and m.robot is not None
    assert np.all(np.isfinite(m.C))
    capsys.readouterr()
    rc = main(["consistency", str(hist), str(sim_setup.parent / "truth.csv")])
    out, _ = capsys.readouterr()
    assert rc == 0 and "NEES" in out
    rc = main(["localize", str(sim_setup), "--map", str(mp), "--quiet", "--steps", "10"])
    assert rc == 0


def test_fastslam_seed_gives_one_history(sim_setup, tmp_path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p in (a, b):
        assert main(["slam", str(sim_setup), "--method", "fastslam", "--particles", "10",
                     "--seed", "5", "--history", str(p), "--quiet"]) == 0
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("args, words", [
    (["--method", "graph", "--compat"], "--compat"),
    (["--method", "fastslam", "--filterpy"], "--filterpy"),
    (["--method", "fastslam", "--particles", "0"], "--particles"),
    (["--method", "ukf"], "invalid choice"),
])
def test_bad_method_settings_exit_2(sim_setup, capsys, args, words) -> None:
    with pytest.raises(SystemExit) as e:
        rc = main(["slam", str(sim_setup), "--quiet", *args])
        raise SystemExit(rc)
    assert e.value.code == 2
    _, err = capsys.readouterr()
    assert words in err and "Traceback" not in err
