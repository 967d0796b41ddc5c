"""navbook slam --manage, --associate and --fej: the same runs as run_slam's options."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import navbook.sim as sim
from navbook.cli import main
from navbook.slam import run_slam


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    run = sim.simulate(sim.shipped_world("beacons"), steps=25, seed=0)
    return sim.write_experiment(run, tmp_path_factory.mktemp("cli") / "e", "simb")


def _history(path):
    with open(path) as f:
        rows = list(csv.reader(f))[1:]
    return np.array(rows, dtype=float)


@pytest.mark.parametrize("flags, kw", [
    (["--manage"], {"manage": True}),
    (["--associate", "jcbb"], {"associate": "jcbb"}),
    (["--associate", "labels", "--fej"], {"associate": "labels",
                                          "jacobians": "first-estimates"}),
])
def test_cli_flags_are_run_slam_options(setup, tmp_path, flags, kw):
    h = tmp_path / "h.csv"
    assert main(["slam", str(setup), "--quiet", "--history", str(h), *flags]) == 0
    ref = run_slam(setup, **kw)
    np.testing.assert_array_equal(_history(h), ref.history_array())


def test_cli_rejects_an_unknown_association(setup, capsys):
    assert main(["slam", str(setup), "--associate", "nearest"]) != 0
    assert "invalid choice" in capsys.readouterr().err
