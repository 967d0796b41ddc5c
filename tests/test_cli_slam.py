"""The ``navbook slam`` and ``navbook rawdata`` commands, run in-process."""

from __future__ import annotations

import argparse
import csv
import json
import os

import numpy as np
import pytest

from navbook import cli
from navbook.cli import main
from navbook.slam import HISTORY_HEADER, run_slam

pytestmark = pytest.mark.data


def test_slam_writes_map_history_and_plot(data_dir, tmp_path, capsys):
    mp, hist, png = tmp_path / "m.json", tmp_path / "h.csv", tmp_path / "m.png"
    rc = main(["slam", "bakery3", "--steps", "12", "--compat", "--save-map", str(mp),
               "--history", str(hist), "--plot", str(png)])
    out, err = capsys.readouterr()
    assert rc == 0
    assert "12 steps" in out and "features" in out and "pairings" in out and " s." in out
    assert err == ""   # stderr is no terminal here: no progress bar
    assert f"map written to {mp}" in out and f"history written to {hist}" in out
    assert f"figure written to {png}" in out
    rows = list(csv.reader(hist.open()))
    assert tuple(rows[0]) == HISTORY_HEADER
    ref = run_slam("bakery3", steps=12, compat=True)
    got = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(got, ref.history_array())
    d = json.loads(mp.read_text())
    np.testing.assert_array_equal(d["state"], ref.map.x)
    assert png.stat().st_size > 10_000
    assert not list(tmp_path.glob("*.part"))


def test_the_progress_bar_on_a_terminal_has_a_total_and_stays(data_dir, capsys, monkeypatch):
    """On a terminal: the bar goes to stderr, knows its total (the steps the run takes) and
    is left as a one-line summary (the last line, ending at 100 %)."""
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    monkeypatch.setenv("COLUMNS", "100")
    assert main(["slam", "bakery3", "--steps", "12"]) == 0
    err = capsys.readouterr().err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith("slam: 100%") and "12/12" in last, err
    assert main(["slam", "bakery3", "--start", "70"]) == 0  # 72 steps in bakery3: 3 left
    last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert "3/3" in last, last


def test_history_matches_reference_steps(data_dir, reference_dir, tmp_path):
    hist = tmp_path / "h.csv"
    assert main(["slam", "bakery3", "--compat", "--steps", "72", "--quiet",
                 "--history", str(hist)]) == 0
    got = np.loadtxt(hist, delimiter=",", skiprows=1)
    ref = np.loadtxt(reference_dir / "bakery3_steps.txt")
    np.testing.assert_array_equal(got[:, :4], ref[:, :4])
    np.testing.assert_allclose(got[:, 4:], ref[:, 4:], rtol=0, atol=1e-7)


def test_quiet_prints_nothing(data_dir, capsys):
    assert main(["slam", "bakery3", "--steps", "3", "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")


def test_set_overrides_parameters(data_dir, tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["slam", "bakery3", "--steps", "20", "--quiet", "--history", str(a)]) == 0
    assert main(["slam", "bakery3", "--steps", "20", "--quiet", "--history", str(b),
                 "--set", "alpha=0.5", "--set", "windowsize=9"]) == 0
    assert a.read_text() != b.read_text()


@pytest.mark.parametrize(("args", "words"), [
    (["--set", "alpha=2"], "params.alpha"),
    (["--set", "windowsize=10"], "windowsize"),
    (["--set", "alpha"], "KEY=VALUE"),
    (["--start", "0"], "--start"),
])
def test_bad_arguments_exit_2_with_one_line(data_dir, tmp_path, capsys, args, words):
    mp = tmp_path / "m.json"
    rc = main(["slam", "bakery3", "--steps", "2", "--save-map", str(mp), *args])
    out, err = capsys.readouterr()
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("navbook: error:") and words in lines[0]
    assert "Traceback" not in err
    assert not mp.exists()


def test_slam_atrium_without_scans_says_what_to_do(data_dir, capsys):
    if (data_dir / "atrium" / "atrium.scn").exists():
        pytest.skip("atrium.scn is present here; the message is for copies without it")
    rc = main(["slam", "atrium"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "atrium.scn is missing" in err
    assert str(data_dir / "atrium" / "atrium.scn") in err
    assert "navbook rawdata atrium" in err
    assert "'navbook datasets fetch atrium' gets the file" in err


def test_rawdata_atrium_works_with_encoders_alone(data_dir, tmp_path, capsys):
    png = tmp_path / "raw.png"
    assert main(["rawdata", "atrium", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "odometry" in out and png.stat().st_size > 10_000


def test_rawdata_sjursflat(data_dir, tmp_path, capsys):
    png = tmp_path / "raw.png"
    assert main(["rawdata", "sjursflat-beacons", "--steps", "30", "--plot", str(png)]) == 0
    assert "scans and beacons" in capsys.readouterr().out
    assert png.is_file()


@pytest.mark.parametrize(("option", "name", "words"), [
    ("--plot", "map.xyz", "unknown figure format 'xyz'"),
    ("--history", "nodir/h.csv", "does not exist"),
    ("--save-map", ".", "is a folder"),
])
def test_bad_output_paths_are_refused_before_the_run(data_dir, tmp_path, capsys, monkeypatch,
                                                     option, name, words):
    import navbook.slam

    def no_run(*a, **k):
        raise AssertionError("run_slam must not start")

    monkeypatch.setattr(navbook.slam, "run_slam", no_run)
    ok = tmp_path / "ok.json"
    rc = main(["slam", "bakery3", "--save-map", str(ok), option, str(tmp_path / name)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and words in err
    assert not ok.exists()


def test_a_failing_output_leaves_no_output_at_all(data_dir, tmp_path, capsys, monkeypatch):
    from navbook.slam import SlamResult

    def broken(self, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SlamResult, "write_history_csv", broken)
    mp, hist = tmp_path / "m.json", tmp_path / "h.csv"
    rc = main(["slam", "bakery3", "--steps", "3", "--quiet", "--save-map", str(mp),
               "--history", str(hist)])
    err = capsys.readouterr().err
    assert rc == 2 and "--history" in err and "No space left" in err
    assert list(tmp_path.iterdir()) == []


def test_usage_errors_are_one_line(capsys):
    assert main(["slam", "bakery3", "--steps", "many"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("navbook: error:") and "--steps" in err[0]


# ------------------------------------------------------------- issue 13.10: CLI edges


@pytest.mark.data
def test_same_file_for_two_outputs_is_refused_and_leaves_nothing(data_dir, tmp_path, capsys):
    o = tmp_path / "o"
    o.mkdir()
    setup = str(data_dir / "sjursflat" / "sjursflatlinesetup.m")
    assert cli.main(["slam", setup, "--steps", "3", "--quiet", "--save-map", str(o / "x"),
                     "--history", str(o / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the same file as --save-map" in err
    assert list(o.iterdir()) == []


@pytest.mark.data
def test_rawdata_counts_the_poses_it_draws(data_dir, tmp_path, capsys):
    setup = str(data_dir / "sjursflat" / "sjursflatlinesetup.m")
    assert cli.main(["rawdata", setup, "--steps", "3", "--plot", str(tmp_path / "r.png")]) == 0
    out = capsys.readouterr().out
    assert "? odometry" not in out
    n = int(out.split(": ", 1)[1].split()[0])
    assert n > 3


def _copy_setup(data_dir, tmp_path, replace=()):
    text = (data_dir / "sjursflat" / "sjursflatlinesetup.m").read_text()
    for a, b in replace:
        text = text.replace(a, b)
    text = text.replace("'sjursflat.enc'", f"'{data_dir / 'sjursflat' / 'sjursflat.enc'}'")
    p = tmp_path / "s.m"
    p.write_text(text)
    return p


@pytest.mark.data
@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_rawdata_and_slam_name_an_unreadable_scan_file(data_dir, tmp_path, capsys, kind):
    scan = {"fifo": tmp_path / "scan.fifo", "folder": tmp_path / "scandir",
            "device": "/dev/null"}[kind]
    if kind == "fifo":
        os.mkfifo(scan)
    elif kind == "folder":
        scan.mkdir()
    p = _copy_setup(data_dir, tmp_path, [("'sjursflat.scn'", f"'{scan}'")])
    for cmd in (["rawdata", str(p), "--plot", str(tmp_path / "r.png")],
                ["slam", str(p), "--quiet"]):
        assert cli.main(cmd) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(scan) in err and "missing" not in err
        assert ("folder" in err) if kind == "folder" else ("not a regular file" in err)
    assert not (tmp_path / "r.png").exists()


@pytest.mark.data
def test_rawdata_checks_the_encoder_settings_like_slam(data_dir, tmp_path, capsys):
    p = _copy_setup(data_dir, tmp_path, [("'1,2,4,3'", "'1,2,3:end'")])
    assert cli.main(["rawdata", str(p), "--plot", str(tmp_path / "r.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "params.sensor1.indexstr" in err
    p = _copy_setup(data_dir, tmp_path, [("'robotdd'", "'nosuchrobot'")])
    assert cli.main(["rawdata", str(p), "--plot", str(tmp_path / "r.png")]) == 2
    assert "params.robot.class" in capsys.readouterr().err


def test_numerical_warnings_are_one_note_line(monkeypatch, capsys):
    def handler(args):
        for _ in range(5):
            np.float64(1e300) * np.float64(1e300)
        print("done")
        return 0

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    monkeypatch.setattr(parser, "parse_args",
                        lambda argv=None: argparse.Namespace(handler=handler))
    assert cli.main([]) == 0
    cap = capsys.readouterr()
    assert cap.out == "done\n"
    assert cap.err.count("\n") == 1 and "5 numerical warnings" in cap.err
    assert "RuntimeWarning" not in cap.err and ".py" not in cap.err
