"""The ``navbook datasets`` and ``navbook import`` commands, and error handling of main."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from test_io_data import CORPUS, make_case  # tests/ is on sys.path (rootdir mode)

from navbook import cli, datasets
from navbook.io import iter_steps


@pytest.mark.data
def test_datasets_table(data_dir, capsys):
    assert cli.main(["datasets", "--root", str(data_dir)]) == 0
    out = capsys.readouterr().out
    for name in datasets.names():
        assert name in out
    table = out.split("\n\n")[0].splitlines()  # the experiments; then the files
    first = next(i for i, line in enumerate(table) if line.startswith("---")) + 1
    rows = {line.split()[0]: line for line in table[first:]}
    assert set(rows) == set(datasets.names())
    assert rows["bakery1"].split()[2:5] == ["3/3", "3/3", "156"]
    assert "sjursflat/sjursflatbeaconsetup.m" in rows["sjursflat-beacons"]
    if not (data_dir / "atrium" / "atrium.scn").exists():
        assert "missing: atrium.scn" in rows["atrium"]
        assert rows["atrium"].split()[2:5] == ["2/3", "2/3", "-"]


@pytest.mark.data
def test_import_json_is_the_steps(data_dir, capsys):
    assert cli.main(["import", "testdata", "--root", str(data_dir), "--json"]) == 0
    cap = capsys.readouterr()
    got = json.loads(cap.out)
    exp = datasets.load("testdata", root=data_dir)
    assert got == [s.as_dict() for s in iter_steps(exp)]
    assert [s["step"] for s in got] == [1, 2, 3, 4]
    assert list(got[1]["sensors"]) == ["1", "2", "3"]
    r = got[0]["sensors"]["2"][0]
    assert r == {"label": "LASER", "time": 1, "data1": 10, "data2": [1, 2, 3, 4],
                 "data3": [9] * 10}
    assert "end of file of sensor 2" in cap.err


@pytest.mark.data
def test_import_start_steps_and_setup_path(data_dir, capsys):
    setup = data_dir / "bakery" / "bakery3setup.m"
    assert cli.main(["import", str(setup), "--start", "3", "--steps", "2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert [s["step"] for s in got] == [3, 4]
    assert set(got[0]["sensors"]) == {"1", "2"}
    assert isinstance(got[0]["sensors"]["2"][0]["data2"], list)
    assert cli.main(["import", str(setup), "--steps", "2"]) == 0
    out = capsys.readouterr().out
    assert "step 1:" in out and "step 2:" in out and "step 3:" not in out
    assert cli.main(["import", str(setup), "--steps", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == []


@pytest.mark.parametrize("name", CORPUS)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, name):
    setup, culprit, _ = make_case(tmp_path, name)
    assert cli.main(["import", str(setup), "--json"]) == 2
    cap = capsys.readouterr()
    lines = cap.err.splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("navbook: error: ") and culprit in lines[0]
    assert "Traceback" not in cap.err


def test_other_errors_exit_2(tmp_path, capsys):
    assert cli.main(["import", str(tmp_path / "missing.m")]) == 2
    assert capsys.readouterr().err.startswith("navbook: error: setup file")
    assert cli.main(["import", "kitchen"]) == 2
    assert "unknown experiment 'kitchen'" in capsys.readouterr().err
    assert cli.main(["import", "testdata", "--start", "0"]) == 2
    assert "--start" in capsys.readouterr().err
    assert cli.main([]) == 2
    assert cli.main(["--help"]) == 0
    assert cli.main(["import"]) == 2  # argparse usage error
    capsys.readouterr()


def test_subcommand_registry_is_extensible(capsys, monkeypatch):
    monkeypatch.setattr(cli, "_REGISTRY", list(cli._REGISTRY))

    @cli.subcommand
    def _add_hello(sub):
        p = sub.add_parser("hello")
        p.set_defaults(handler=lambda args: print("hi") or 0)

    assert cli.main(["hello"]) == 0
    assert capsys.readouterr().out == "hi\n"


def test_python_dash_m_navbook(tmp_path):
    r = subprocess.run([sys.executable, "-m", "navbook", "import", str(tmp_path / "x.m")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("navbook: error:")
    r = subprocess.run([sys.executable, "-m", "navbook", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "datasets" in r.stdout and "import" in r.stdout


def test_unreadable_setup_exits_2_with_one_line(tmp_path, capsys, monkeypatch):
    """Review A9: a PermissionError on the setup or a data file was a traceback."""
    from pathlib import Path

    setup, _, _ = make_case(tmp_path, "truncated line")
    (tmp_path / "enc.txt").write_text("".join(f"E {t} 0 0\n" for t in range(1, 11)))
    real, real_open = Path.read_bytes, Path.open
    for victim in (setup, tmp_path / "enc.txt"):

        def denied(self, victim=victim):
            if self == victim:
                raise PermissionError(13, "Permission denied", str(self))
            return real(self)

        def denied_open(self, *a, victim=victim, **kw):  # data files are streamed
            if self == victim:
                raise PermissionError(13, "Permission denied", str(self))
            return real_open(self, *a, **kw)

        monkeypatch.setattr(Path, "read_bytes", denied)
        monkeypatch.setattr(Path, "open", denied_open)
        assert cli.main(["import", str(setup), "--json"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("navbook: error: ")
        assert str(victim) in err and "cannot be read (Permission denied" in err


@pytest.mark.data
def test_set_with_a_typo_is_an_error_before_the_run(data_dir, capsys):
    """Review B4: ``--set aplha=0.5`` ran with alpha unchanged and exited 0."""
    rc = cli.main(["slam", "sjursflat-beacons", "--root", str(data_dir), "--steps", "1",
                   "--set", "aplha=0.5"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.err.count("\n") == 1
    assert "params.aplha" in cap.err and "did you mean 'alpha'?" in cap.err


@pytest.mark.data
def test_import_json_into_a_closed_pipe_exits_quietly(data_dir):
    """Issue 13.10: `navbook import ... --json | head` printed 'Broken pipe' and exited 2
    (the OSError branch shadowed BrokenPipeError)."""
    p = subprocess.Popen([sys.executable, "-m", "navbook", "import", "bakery1", "--root",
                          str(data_dir), "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()  # like `head -1` exiting
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0
    assert "error" not in err and "Broken pipe" not in err and "Traceback" not in err


def test_import_of_a_device_or_fifo_setup_is_one_line_at_once(tmp_path, capsys):
    """Issue 13.1: `navbook import /dev/zero` read until memory ran out, a FIFO hung."""
    import os

    fifo = tmp_path / "x.m"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo)):
        assert cli.main(["import", path]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and path in err and "not a regular file" in err


@pytest.mark.data
@pytest.mark.parametrize("setting", ["robot.C=1e300*eye(3)", "robot.formtype=6",
                                     "sensor1.kl=1e300", "sensor2.stdrho=1e300",
                                     "robot.b=1e-320", "robot.x=[1e300;1e300;0]"])
def test_slam_refuses_values_outside_sensible_ranges(data_dir, tmp_path, capsys, setting):
    """Issue 13.6: these crashed (or wrote invalid JSON) later, without file or line."""
    m = tmp_path / "m.json"
    assert cli.main(["slam", "sjursflat-lines", "--root", str(data_dir), "--steps", "2",
                     "--quiet", "--set", setting, "--save-map", str(m)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "params." + setting.split("=")[0] in err
    assert not m.exists()
