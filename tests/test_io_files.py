"""The small input files (map and world JSON, history and truth CSV) are checked before
they are read: a FIFO or ``/dev/zero`` is a one-line error, never a hang."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from navbook import consistency, sim
from navbook.io.files import MAX_TEXT_BYTES, read_numeric_csv, read_text
from navbook.map import MapFileError, StochasticMap


@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "pipe.json"
    os.mkfifo(p)
    return p


@pytest.mark.parametrize("reader, error", [
    (StochasticMap.load, MapFileError),
    (sim.read_world, sim.WorldFileError),
    (consistency.read_history, consistency.HistoryFileError),
    (sim.read_truth, sim.TruthFileError),
])
def test_fifos_devices_and_folders_are_refused_before_reading(reader, error, fifo, tmp_path):
    with pytest.raises(error, match=r"pipe\.json.*not a regular file"):
        reader(fifo)
    with pytest.raises(error, match="not a regular file"):
        reader("/dev/zero")
    with pytest.raises(error, match="is a folder"):
        reader(tmp_path)
    with pytest.raises(error, match="not found"):
        reader(tmp_path / "missing.csv")


def test_a_file_over_the_cap_is_refused_and_text_must_be_utf8(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(MAX_TEXT_BYTES + 1)          # sparse: no disk used
    with pytest.raises(MapFileError, match="too large"):
        read_text(big, MapFileError)
    bad = tmp_path / "bad.json"
    bad.write_bytes(b"\xff\xfe{}")
    with pytest.raises(MapFileError, match="not UTF-8"):
        read_text(bad, MapFileError)
    bom = tmp_path / "bom.json"
    bom.write_bytes(b"\xef\xbb\xbf{}")
    assert read_text(bom, MapFileError) == "{}"


def test_numeric_csv_rows_are_finite_and_steps_increase(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("step,x\n1,0.5\n2,1e3\n")
    np.testing.assert_array_equal(read_numeric_csv(p, ("step", "x"), sim.TruthFileError),
                                  [[1, 0.5], [2, 1000]])
    p.write_text("step,x\n1,0.5\n2,inf\n")
    with pytest.raises(sim.TruthFileError, match=r"t\.csv, line 3, field row"):
        read_numeric_csv(p, ("step", "x"), sim.TruthFileError)
    p.write_text("step,x\n2,0.5\n2,1\n")
    with pytest.raises(sim.TruthFileError, match=r"line 3, field step: steps must increase"):
        read_numeric_csv(p, ("step", "x"), sim.TruthFileError)
    p.write_text("step,y\n1,0.5\n")
    with pytest.raises(sim.TruthFileError, match=r"line 1, field header"):
        read_numeric_csv(p, ("step", "x"), sim.TruthFileError)


@pytest.mark.parametrize("args", [
    ["consistency", "/dev/zero", "/dev/zero"],
    ["localize", "sim-corridor", "--map", "FIFO"],
    ["simulate", "OUT", "--world", "FIFO"],
])
def test_cli_refuses_a_fifo_or_device_in_one_line(args, fifo, tmp_path):
    args = [str(fifo) if a == "FIFO" else str(tmp_path / "out") if a == "OUT" else a
            for a in args]
    r = subprocess.run([sys.executable, "-m", "navbook", *args], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "not a regular file" in r.stderr
    assert len(r.stderr.strip().splitlines()) <= 4
