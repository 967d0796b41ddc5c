"""Data files and master-sensor stepping, against the original importer's reference output."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from navbook import datasets
from navbook.io import (
    DataFileError,
    Experiment,
    IndexStringError,
    NavbookInputError,
    Reading,
    SetupFileError,
    iter_steps,
    read_setup,
    read_steps,
)

FULL = {  # experiment -> reference name
    "sjursflat-beacons": "sjursflat-beacons",
    "sjursflat-lines": "sjursflat-lines",
    "bakery1": "bakery1",
    "bakery3": "bakery3",
}
_REF_LINE = re.compile(r"^sensors\((\d+)\)\.steps\((\d+)\)\.(\w+) = (.*)$")


def parse_testdata_reference(path: Path) -> tuple[list[dict[int, list[dict]]], int]:
    """Steps of ``import/testdata_steps.txt``: a list of {sensor: [reading fields]}."""
    steps: list[dict[int, list[dict]]] = []
    last_sensor = None
    n_eof = 0
    for line in path.read_text().splitlines():
        if "end-of-file" in line:
            n_eof += 1
            continue
        m = _REF_LINE.match(line)
        assert m, line
        sensor, j, field, value = int(m[1]), int(m[2]), m[3], m[4].strip()
        if last_sensor is None or sensor < last_sensor:
            steps.append({})
        last_sensor = sensor
        readings = steps[-1].setdefault(sensor, [])
        if j > len(readings):
            readings.append({})
        readings[j - 1][field] = value if field == "label" else [float(v) for v in value.split()]
    return steps, n_eof


@pytest.fixture(scope="module")
def testdata(data_dir):
    return datasets.load("testdata", root=data_dir)


# --------------------------------------------------------------------- reference checks


@pytest.mark.data
@pytest.mark.reference
def test_testdata_every_field_of_every_reading(testdata, reference_dir):
    ref, n_eof = parse_testdata_reference(reference_dir / "import" / "testdata_steps.txt")
    assert len(ref) == 4 and n_eof == 2
    it = iter_steps(testdata, start=1, steps=6)  # six asked, four returned, as the original
    got = list(it)
    assert [s.k for s in got] == [1, 2, 3, 4]
    assert it.eof == (5, 2)  # the fifth read hits end of file on the master
    n_fields = 0
    for step, rstep in zip(got, ref, strict=True):
        assert sorted(step.sensors) == sorted(rstep) == [1, 2, 3]
        for sid, rreadings in rstep.items():
            readings = step.sensors[sid]
            assert len(readings) == len(rreadings), (step.k, sid)
            for r, rr in zip(readings, rreadings, strict=True):
                assert isinstance(r, Reading)
                assert set(r.keys()) == set(rr), (step.k, sid)
                assert r.label == rr["label"]
                assert [r.time] == rr["time"]
                for key, want in rr.items():
                    if key in ("label", "time"):
                        continue
                    assert np.atleast_1d(r[key]).tolist() == want, (step.k, sid, key)
                    n_fields += 1
    # 13 encoder readings x 2 fields + 4 scans x 3 + 9 IMU readings x 4
    assert n_fields == 13 * 2 + 4 * 3 + 9 * 4


@pytest.mark.data
def test_testdata_scalar_and_vector_fields(testdata):
    step = next(iter_steps(testdata))
    enc, laser, imu = step.sensors[1][0], step.sensors[2][0], step.sensors[3][0]
    assert isinstance(enc["data1"], float) and isinstance(laser["data1"], float)
    assert isinstance(laser["data2"], np.ndarray) and laser["data2"].tolist() == [1, 2, 3, 4]
    assert isinstance(imu["data1"], np.ndarray) and imu["data1"].shape == (2,)
    assert isinstance(imu["data3"], float)  # '9' is a scalar element
    assert imu.line == 1 and laser.line == 1 and enc.line == 1
    with pytest.raises(KeyError):
        enc["data3"]


@pytest.mark.data
@pytest.mark.reference
def test_start_skips_start_minus_one_steps(testdata, reference_dir):
    ref, _ = parse_testdata_reference(reference_dir / "import" / "testdata_steps.txt")
    got = read_steps(testdata, start=3)
    assert [s.k for s in got] == [3, 4]
    assert [r.time for r in got[0].sensors[1]] == [t for d in ref[2][1] for t in d["time"]]
    assert [s.k for s in read_steps(testdata, start=2, steps=2)] == [2, 3]
    assert read_steps(testdata, start=9) == []
    assert read_steps(testdata, steps=0) == []
    with pytest.raises(ValueError):
        iter_steps(testdata, start=0)
    with pytest.raises(ValueError):
        iter_steps(testdata, steps=-1)


@pytest.mark.data
@pytest.mark.reference
@pytest.mark.parametrize("name", sorted(FULL))
def test_encoder_readings_per_step_equal_reference(data_dir, reference_dir, name):
    ref = np.loadtxt(reference_dir / f"{FULL[name]}_predicted.txt")
    exp = datasets.load(name, root=data_dir)
    it = iter_steps(exp, steps=len(ref))
    counts = [(s.k, s.count(1)) for s in it]
    assert [k for k, _ in counts] == ref[:, 0].astype(int).tolist()
    assert [c for _, c in counts] == ref[:, 1].astype(int).tolist()


@pytest.mark.data
@pytest.mark.parametrize("name, n", [("sjursflat-lines", 283), ("bakery1", 156), ("bakery3", 72)])
def test_runs_end_at_end_of_file(data_dir, name, n):
    exp = datasets.load(name, root=data_dir)
    it = iter_steps(exp)
    assert sum(1 for _ in it) == n
    assert it.eof[0] == n + 1


@pytest.mark.data
def test_boundary_reading_shared_by_consecutive_steps(data_dir):
    exp = datasets.load("sjursflat-lines", root=data_dir)
    steps = read_steps(exp, steps=20)
    for a, b in zip(steps, steps[1:], strict=False):
        ea, eb = a.sensors[1], b.sensors[1]
        assert ea[-1] is eb[0]  # isrelative: the boundary line is read again
        assert ea[-1].time >= a.time and eb[0].time < b.time
        assert all(r.time < a.time for r in ea[:-1])
    # the fast path agrees with the readings
    s = steps[5]
    arr = s.array(1)
    assert arr.shape == (s.count(1), 2)
    np.testing.assert_array_equal(arr, [[r["data1"], r["data2"]] for r in s.sensors[1]])
    np.testing.assert_array_equal(s.times(1), [r.time for r in s.sensors[1]])
    with pytest.raises(ValueError, match="vector fields"):
        s.array(2)


@pytest.mark.data
def test_sjursflat_scan_fields_and_spatial_downsampling(data_dir):
    lines = datasets.load("sjursflat-lines", root=data_dir)
    beacons = datasets.load("sjursflat-beacons", root=data_dir)
    full = next(iter_steps(lines)).sensors[2][0]
    down = next(iter_steps(beacons)).sensors[2][0]
    raw = (data_dir / "sjursflat" / "sjursflat.scn").read_text().split("\n")[0].split()
    assert full.label == "S" and full.time == float(raw[1]) and full["data1"] == float(raw[2])
    np.testing.assert_array_equal(full["data2"], [float(v) for v in raw[3::2]])
    np.testing.assert_array_equal(full["data3"], [float(v) for v in raw[4::2]])
    np.testing.assert_array_equal(down["data2"], full["data2"][::20])  # sdownsample = 20
    np.testing.assert_array_equal(down["data3"], full["data3"][::20])
    bcn = next(iter_steps(beacons)).sensors[3]
    assert all(r.label == "B" for r in bcn)


# ------------------------------------------------------------------ rules on small files


def _exp(tmp_path: Path, files: dict[str, str | bytes], sensors: dict[int, dict],
         master: int) -> Experiment:
    for name, content in files.items():
        p = tmp_path / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
    return Experiment.from_dict(
        {**{f"sensor{i}": s for i, s in sensors.items()}, "mastersensid": master},
        base_dir=tmp_path,
    )


def times(steps, sid):
    return [[r.time for r in s.sensors[sid]] for s in steps]


def test_master_tdownsample_skips_raw_lines_before_each_read(tmp_path):
    scan = "".join(f"S {t} 1\n" if t % 2 else f"X {t} 9\n" for t in range(1, 21))
    enc = "".join(f"E {t} 0 0\n" for t in range(0, 22))
    exp = _exp(tmp_path, {"s.txt": scan, "e.txt": enc},
               {1: {"datafile": "e.txt", "label": "E", "indexstr": "1,2,3,4", "isrelative": 1},
                2: {"datafile": "s.txt", "label": "S", "indexstr": "1,2,3", "tdownsample": 3}},
               master=2)
    steps = read_steps(exp)
    # physical lines: skip 2, read S at line >= 3 (t=3); then skip 2 raw lines after it...
    assert [s.time for s in steps] == [3, 7, 11, 15, 19]


def test_other_sensor_tdownsample_skips_after_each_read(tmp_path):
    scan = "S 5 1\nS 10 1\n"
    enc = "".join(f"E {t} 0 0\n" for t in range(0, 16))
    exp = _exp(tmp_path, {"s.txt": scan, "e.txt": enc},
               {1: {"datafile": "e.txt", "label": "E", "indexstr": "1,2,3,4",
                    "tdownsample": 3},
                2: {"datafile": "s.txt", "label": "S", "indexstr": "1,2,3"}},
               master=2)
    # not relative: the boundary (6 > 5) is dropped and re-read next step
    assert times(read_steps(exp), 1) == [[0, 3], [6, 9]]
    # with fewer lines, step 2 reads E6, E9, then finds no line at or after line 12: end
    (tmp_path / "e.txt").write_text("".join(f"E {t} 0 0\n" for t in range(0, 12)))
    it = iter_steps(exp)
    assert times(list(it), 1) == [[0, 3]] and it.eof == (2, 1)


def test_not_relative_keeps_equal_boundary_and_allows_empty_steps(tmp_path):
    scan = "S 5 1\nS 6 1\nS 10 1\n"
    imu = "I 1 0\nI 5 0\nI 8 0\nI 12 0\n"
    exp = _exp(tmp_path, {"s.txt": scan, "i.txt": imu},
               {1: {"datafile": "i.txt", "label": "I", "indexstr": "1,2,3"},
                2: {"datafile": "s.txt", "label": "S", "indexstr": "1,2,3"}},
               master=2)
    assert times(read_steps(exp), 1) == [[1, 5], [], [8]]


def test_sensor_end_of_file_ends_the_run(tmp_path):
    scan = "S 5 1\nS 10 1\nS 15 1\n"
    enc = "E 1 0 0\nE 6 0 0\nE 11 0 0\n"
    exp = _exp(tmp_path, {"s.txt": scan, "e.txt": enc},
               {1: {"datafile": "e.txt", "label": "E", "indexstr": "1,2,3,4", "isrelative": 1},
                2: {"datafile": "s.txt", "label": "S", "indexstr": "1,2,3"}},
               master=2)
    it = iter_steps(exp)
    assert times(list(it), 1) == [[1, 6], [6, 11]]
    assert it.eof == (3, 1)  # step 3 needs an encoder line >= 15


def test_unlabelled_lines_cr_endings_and_blank_lines(tmp_path):
    # one file, two sensors: labelled scans and unlabelled range readings
    content = b"S 5 1 2\r\n 1 9.5 0.1\r\r3 9.6 0.2\nS 10 3 4\r7 9.7 0.3\n12 9.8 0.4"
    exp = _exp(tmp_path, {"mixed.txt": content},
               {1: {"datafile": "mixed.txt", "label": "", "indexstr": "1,2,3"},
                2: {"datafile": "mixed.txt", "label": "S", "indexstr": "1,2,3:end"}},
               master=2)
    steps = read_steps(exp)
    assert times(steps, 1) == [[1, 3], [7]]
    r = steps[0].sensors[1][0]
    assert r.label is None and r["data1"] == 9.5 and r["data2"] == 0.1 and r.line == 2
    assert "label" not in r.keys()
    assert steps[1].sensors[2][0].line == 5  # the empty line between two CRs counts
    np.testing.assert_array_equal(steps[1].sensors[2][0]["data1"], [3, 4])


def test_last_line_without_newline_and_empty_range(tmp_path):
    exp = _exp(tmp_path, {"b.txt": "B 1 0\nB 2 2 0.5 0.6 0.7 0.8"},
               {1: {"datafile": "b.txt", "label": "B", "indexstr": "1,2,3,4:2:end,5:2:end"}},
               master=1)
    steps = read_steps(exp)
    assert len(steps) == 2
    assert steps[0].sensors[1][0]["data2"].shape == (0,)
    np.testing.assert_array_equal(steps[1].sensors[1][0]["data3"], [0.6, 0.8])
    assert steps[1].as_dict() == {"step": 2, "sensors": {"1": [
        {"label": "B", "time": 2, "data1": 2, "data2": [0.5, 0.7], "data3": [0.6, 0.8]}]}}


# ----------------------------------------------------------------- the malformed corpus

SETUP = """\
params.sensor1.datafile = 'enc.txt';
params.sensor1.label = 'E';
params.sensor1.isrelative = 1;
params.sensor1.indexstr = '1,2,4,3';
params.sensor2.datafile = 'scan.txt';
params.sensor2.label = 'S';
params.sensor2.indexstr = '1,2,3,4:2:end,5:2:end';
params.mastersensid = 2;
"""
ENC = "".join(f"E {t} {t * 0.1:.1f} {t * 0.2:.1f}\n" for t in range(1, 11))
SCAN = "S 2 2 1.0 2.0 3.0 4.0\nS 5 1 1.5 2.5\nS 8 0\n"


def _corpus(name: str) -> tuple[dict[str, str], str, str, int | None]:
    """(files, setup extra, file the error must name, line it must name)."""
    enc_lines = ENC.splitlines(keepends=True)
    cases = {
        "truncated line": ({"enc.txt": "".join(enc_lines[:6]) + "E 7 0.7"}, "", "enc.txt", 7),
        "non-numeric token": (
            {"enc.txt": "".join(enc_lines[:3]) + "E 4 0.4 O.8\n" + "".join(enc_lines[4:])},
            "", "enc.txt", 4),
        "missing label": (
            {"enc.txt": "".join(enc_lines[:2]) + "3 0.3 0.6\n" + "".join(enc_lines[3:])},
            "", "enc.txt", 3),
        "label without timestamp": (
            {"enc.txt": "".join(enc_lines[:5]) + "E\n" + "".join(enc_lines[6:])},
            "", "enc.txt", 6),
        "missing timestamp expression": ({}, "params.sensor1.indexstr = '1,4,3';\n",
                                         "exp.m", 9),
        "index beyond the line": ({}, "params.sensor2.indexstr = '1,2,3,6';\n", "scan.txt", 2),
        "empty file": ({"enc.txt": ""}, "", "enc.txt", None),
        "blank file": ({"scan.txt": "\n  \n"}, "", "scan.txt", None),
        "label absent from file": ({"enc.txt": ENC.replace("E ", "F ")}, "", "enc.txt", None),
        "bad setup syntax": ({}, "params.alpha = 0.9 0.8;\n", "exp.m", 9),
        "unknown master sensor": ({}, "params.mastersensid = 3;\n", "exp.m", 9),
        "missing data file": ({}, "params.sensor1.datafile = 'gone.enc';\n", "gone.enc", None),
        "non-monotonic master timestamps": (
            {"scan.txt": "S 2 0\nS 5 0\nS 4 0\nS 8 0\n"}, "", "scan.txt", 3),
        "setup with code": ({}, "system('rm -rf /tmp/nothing')\n", "exp.m", 9),
        # review A1-A3, A9, B3, B8 (each a traceback or silently accepted before)
        "infinite index": ({}, "params.sensor1.indexstr = '1,2,4,1e400';\n", "exp.m", 9),
        "infinite range bound": (
            {}, "params.sensor2.indexstr = '1,2,3,end-1e400:end';\n", "exp.m", 9),
        "index overflowing on a line": (
            {}, "params.sensor1.indexstr = '1,2,4,end*1e300*1e300';\n", "enc.txt", 1),
        "deeply nested index string": (
            {}, "params.sensor1.indexstr = '1,2,4," + "(" * 3000 + "3" + ")" * 3000 + "';\n",
            "exp.m", 9),
        "deeply nested setup value": (
            {}, "params.alpha = " + "(" * 3000 + "0.5" + ")" * 3000 + ";\n", "exp.m", 9),
        "long sign chain in the setup": ({}, "params.alpha = " + "-" * 5000 + "0.5;\n",
                                          "exp.m", 9),
        "singular beacon covariance": ({}, "params.Cb = zeros(2);\n", "exp.m", 9),
        "data file under a file": (
            {}, "params.sensor2.datafile = 'enc.txt/scan.txt';\n", "scan.txt", None),
        "digit separator in a number": (
            {"enc.txt": "".join(enc_lines[:3]) + "E 4 0.4 0_8\n" + "".join(enc_lines[4:])},
            "", "enc.txt", 4),
        "digit separator in a scan": ({"scan.txt": SCAN.replace("1.5", "1_5")}, "",
                                      "scan.txt", 2),
        "infinite wheel angle": (
            {"enc.txt": "".join(enc_lines[:3]) + "E 4 inf 0.8\n" + "".join(enc_lines[4:])},
            "", "enc.txt", 4),
        "nan wheel angle": (
            {"enc.txt": "".join(enc_lines[:4]) + "E 5 0.5 NaN\n" + "".join(enc_lines[5:])},
            "", "enc.txt", 5),
        "infinity wheel angle": (
            {"enc.txt": "".join(enc_lines[:4]) + "E 5 -Infinity 1\n" + "".join(enc_lines[5:])},
            "", "enc.txt", 5),
    }
    return cases[name]


CORPUS = [
    "truncated line", "non-numeric token", "missing label", "label without timestamp",
    "missing timestamp expression", "index beyond the line", "empty file", "blank file",
    "label absent from file", "bad setup syntax", "unknown master sensor", "missing data file",
    "non-monotonic master timestamps", "setup with code",
    "infinite index", "infinite range bound", "index overflowing on a line",
    "deeply nested index string", "deeply nested setup value", "long sign chain in the setup",
    "singular beacon covariance", "data file under a file", "digit separator in a number",
    "digit separator in a scan", "infinite wheel angle", "nan wheel angle",
    "infinity wheel angle",
]


def make_case(tmp_path: Path, name: str) -> tuple[Path, str, int | None]:
    files, extra, culprit, line = _corpus(name)
    base = {"enc.txt": ENC, "scan.txt": SCAN}
    base.update(files)
    for fname, content in base.items():
        (tmp_path / fname).write_text(content)
    setup = tmp_path / "exp.m"
    setup.write_text(SETUP + extra)
    return setup, culprit, line


def test_corpus_baseline_is_valid(tmp_path):
    setup, _, _ = make_case(tmp_path, "truncated line")
    (tmp_path / "enc.txt").write_text(ENC)
    steps = read_steps(read_setup(setup))
    assert times(steps, 1) == [[1, 2], [2, 3, 4, 5], [5, 6, 7, 8]]


@pytest.mark.parametrize("name", CORPUS)
def test_malformed_input_gives_one_clear_error(tmp_path, name):
    setup, culprit, line = make_case(tmp_path, name)
    with pytest.raises(NavbookInputError) as e:
        exp = read_setup(setup)
        list(iter_steps(exp))
    err = e.value
    assert isinstance(err, (SetupFileError, DataFileError, IndexStringError))
    msg = str(err)
    assert "\n" not in msg
    assert culprit in msg and Path(err.file).name == culprit
    if line is not None:
        assert err.line == line and f"line {line}" in msg
    else:
        assert err.line is None


def test_error_messages_are_specific(tmp_path):
    def msg(name):
        setup, _, _ = make_case(tmp_path / name.replace(" ", "_"), name)
        with pytest.raises(NavbookInputError) as e:
            list(iter_steps(read_setup(setup)))
        return str(e.value)

    for name in CORPUS:
        (tmp_path / name.replace(" ", "_")).mkdir()
    assert "index 4 is beyond the end of the line (3 tokens)" in msg("truncated line")
    assert "token 4 'O.8' is not a number" in msg("non-numeric token")
    assert "no label" in msg("missing label")
    assert "no timestamp" in msg("label without timestamp")
    assert "no timestamp element" in msg("missing timestamp expression")
    assert "empty" in msg("empty file")
    assert "no line with the label 'E'" in msg("label absent from file")
    assert "earlier than 5 on line 2" in msg("non-monotonic master timestamps")
    m = msg("missing data file")
    assert "params.sensor1.datafile" in m and "exp.m, line 9" in m
    assert "names sensor 3, which is not defined" in msg("unknown master sensor")
    assert "element '1e400': the number 1e400 is not finite" in msg("infinite index")
    assert "'end-1e400:end'" in msg("infinite range bound")
    m = msg("index overflowing on a line")
    assert "'end*1e300*1e300'" in m and "overflows" in m and "params.sensor1.indexstr" in m
    assert "nested too deeply" in msg("deeply nested index string")
    assert "nested too deeply" in msg("deeply nested setup value")
    assert "nested too deeply" in msg("long sign chain in the setup")
    assert "must be positive definite" in msg("singular beacon covariance")
    assert "cannot be read (Not a directory)" in msg("data file under a file")
    assert "token 4 '0_8' is not a number" in msg("digit separator in a number")
    assert "token 4 '1_5' is not a number" in msg("digit separator in a scan")
    m = msg("infinite wheel angle")
    assert "token 3 'inf' (field data2 of sensor 1, the wheel encoders) is not a finite" in m
    assert "token 4 'NaN' (field data1" in msg("nan wheel angle")  # '1,2,4,3': data1 = token 4
    assert "token 3 '-Infinity' (field data2" in msg("infinity wheel angle")
    for name in CORPUS:
        assert len(msg(name)) < 600, name


def test_non_finite_values_outside_the_encoders_are_errors(tmp_path):
    """Issue 13.7 reverses the earlier choice (only sensor 1's fields had to be finite):
    every token of every line a sensor reads must be a finite number."""
    setup, _, _ = make_case(tmp_path, "truncated line")
    (tmp_path / "enc.txt").write_text(ENC)
    (tmp_path / "scan.txt").write_text(SCAN.replace("3.0", "inf"))
    with pytest.raises(DataFileError) as e:
        read_steps(read_setup(setup))
    assert e.value.line == 1 and "token 6 'inf' (field data2 of sensor 2) is not a finite" \
        in str(e.value)


def test_non_finite_encoder_fields_with_vector_fields(tmp_path):
    exp = _exp(tmp_path, {"e.txt": "E 1 0 0 0\nE 2 0 nan 0\n"},
               {1: {"datafile": "e.txt", "label": "E", "indexstr": "1,2,3:end"}}, master=1)
    with pytest.raises(DataFileError) as e:
        read_steps(exp)
    assert e.value.line == 2 and "token 4 'nan' (field data1" in str(e.value)
    exp = _exp(tmp_path, {"e.txt": "1 0 0\n2 0 -inf\n"},
               {1: {"datafile": "e.txt", "label": "", "indexstr": "1,3,2"}}, master=1)
    with pytest.raises(DataFileError) as e:
        read_steps(exp)
    assert e.value.line == 2 and "token 3 '-inf' (field data1" in str(e.value)
    # issue 13.7: unmapped tokens must be finite numbers too
    exp = _exp(tmp_path, {"e.txt": "E 1 0 0 nan\n"},
               {1: {"datafile": "e.txt", "label": "E", "indexstr": "1,2,3,4"}}, master=1)
    with pytest.raises(DataFileError, match="token 5 'nan' is not a finite number"):
        read_steps(exp)


def test_unreadable_data_file_names_file_and_reason(tmp_path, monkeypatch):
    """Review A9: a PermissionError while reading a data file was a traceback."""
    setup, _, _ = make_case(tmp_path, "truncated line")
    (tmp_path / "enc.txt").write_text(ENC)
    exp = read_setup(setup)
    real, real_open = Path.read_bytes, Path.open
    scan = tmp_path / "scan.txt"

    def denied(self):
        if self == scan:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    def denied_open(self, *a, **kw):  # the reader streams the file (issue 22.8)
        if self == scan:
            raise PermissionError(13, "Permission denied", str(self))
        return real_open(self, *a, **kw)

    monkeypatch.setattr(Path, "read_bytes", denied)
    monkeypatch.setattr(Path, "open", denied_open)
    with pytest.raises(DataFileError) as e:
        list(iter_steps(exp))
    assert e.value.file == str(scan)
    assert "cannot be read (Permission denied; params.sensor2.datafile)" in str(e.value)


def test_data_file_replaced_by_a_folder_after_load(tmp_path):
    setup, _, _ = make_case(tmp_path, "truncated line")
    (tmp_path / "enc.txt").write_text(ENC)
    exp = read_setup(setup)
    (tmp_path / "scan.txt").unlink()
    (tmp_path / "scan.txt").mkdir()
    with pytest.raises(DataFileError, match="is a folder"):
        list(iter_steps(exp))
