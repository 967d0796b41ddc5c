"""Regression tests of issue 13 (hardening), input side: each bad input is a clear error
naming the file (and line and field), found in bounded time and memory."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from navbook.io import (
    DataFileError,
    Experiment,
    IndexString,
    SetupFileError,
    load_sensor_data,
    parse_matlab_setup,
    read_setup,
    read_steps,
)
from navbook.io.errors import IndexStringError, excerpt
from navbook.io.indexstr import _IndexFit
from navbook.io.matlab import MAX_STORED, MAX_WORK
from navbook.io.setup import MAX_SETUP_BYTES

ENC = "".join(f"E {t} {0.01 * t:.3f} {0.02 * t:.3f}\n" for t in range(1, 40))
SCAN = "".join(f"S {t} 3 1.0 2.0 1.5 2.5 2.0 3.0\n" for t in range(3, 40, 3))

SETUP = """\
params.sensor1.datafile = 'enc.txt';
params.sensor1.label = 'E';
params.sensor1.isrelative = 1;
params.sensor1.indexstr = '1,2,4,3';
params.sensor1.kl = 0.0001;
params.sensor1.kr = 0.0001;
params.sensor2.datafile = 'scan.txt';
params.sensor2.label = 'S';
params.sensor2.indexstr = '1,2,3,4:2:end,5:2:end';
params.mastersensid = 2;
params.robot.b = 0.4;
"""
N = SETUP.count("\n")  # lines of SETUP: an appended line is line N + 1


def _write(tmp_path, extra: str = "", *, enc: str = ENC, scan: str = SCAN, name="exp.m"):
    (tmp_path / "enc.txt").write_text(enc)
    (tmp_path / "scan.txt").write_text(scan)
    p = tmp_path / name
    p.write_text(SETUP + extra)
    return p


def _timed(fn, limit: float = 2.0):
    """Run ``fn``; a generous bound on its work (the bugs took 10 s to hours)."""
    t0 = time.perf_counter()
    try:
        fn()
    finally:
        assert time.perf_counter() - t0 < limit


# ------------------------------------------------------------------ 1: setup files


def test_setup_file_that_is_a_device_or_fifo_is_refused_before_reading(tmp_path):
    with pytest.raises(SetupFileError, match="is not a regular file") as e:
        _timed(lambda: read_setup("/dev/zero"))
    assert e.value.file == "/dev/zero"
    fifo = tmp_path / "x.m"
    os.mkfifo(fifo)
    with pytest.raises(SetupFileError, match="is not a regular file"):
        _timed(lambda: read_setup(fifo))  # would block in open() without the check


def test_setup_file_size_is_capped(tmp_path):
    p = _write(tmp_path, "%" + "x" * MAX_SETUP_BYTES + "\n")
    with pytest.raises(SetupFileError, match="too large for a setup file"):
        read_setup(p)
    p = _write(tmp_path, "% just under\n")
    assert read_setup(p).master == 2


# --------------------------------------------------------- 2: cost of the evaluator


@pytest.mark.parametrize("text, needle", [
    ("params.foo = (1:1e6)'*(1:1e6);", "(1000000, 1000000) is too large"),
    ("".join(f"params.a{i} = ones(1000);\n" for i in range(300)), f"{MAX_STORED:,} elements"),
    ("params.x = ones(1000)" + "*ones(1000)" * 60 + ";", f"{MAX_WORK:,} operations"),
    ("params.x = ones(1,1e6)" + ".*ones(1,1e6)" * 80 + ";", f"{MAX_WORK:,} operations"),
    ("params.a = [ones(1000) ones(1000)];", "too large"),
    ("params.a = zeros(1e300);", "too large"),
    ("params.a = 0:1e-300:1e300;", "too long"),
    ("params.a = diag(1:2000);", "too large"),
])
def test_evaluation_cost_is_bounded(text, needle):
    with pytest.raises(SetupFileError) as e:
        _timed(lambda: parse_matlab_setup(text, "big.m"))
    msg = str(e.value)
    assert needle in msg and msg.startswith("setup file big.m, line ") and "params." in msg
    assert len(msg) < 300


def test_costly_but_allowed_values_still_work():
    got = parse_matlab_setup("params.a = ones(1000)*ones(1000,1); params.b = (1:10)'*(1:10);")
    assert got.fields["a"].shape == (1000, 1) and got.fields["a"][0, 0] == 1000
    assert got.fields["b"][9, 9] == 100


# ----------------------------------------------------------------- 3: index strings


@pytest.mark.parametrize("text", [
    "1,2,3:9999999,4:2:end,5:2:end",
    ",".join(["1", "2"] + ["3:9999999"] * 20),
    "1,2,3:1e15",
    "1,2,1:0.5:end",
])
def test_index_strings_are_checked_arithmetically(tmp_path, text):
    """Issue 13.3: a long range cost 10 s (20 of them > 30 s) before its error."""
    t0 = time.perf_counter()
    try:
        ix = IndexString(text, True)
    except IndexStringError:
        pass
    else:
        with pytest.raises(_IndexFit):
            ix.plan(725)
    assert time.perf_counter() - t0 < 2.0  # a bound on the work (was 10-30 s), not a speed target


def test_index_string_ranges_still_resolve_exactly():
    ix = IndexString("1,2,3,4:2:end,5:2:end,end-2:-1:4", True)
    plan = ix.plan(11)
    assert plan.data[0] == 1
    assert plan.data[1].tolist() == [2, 4, 6, 8]  # tokens 4 6 8 10 -> numeric 2 4 6 8
    assert plan.data[2].tolist() == [3, 5, 7, 9]
    assert plan.data[3].tolist() == [7, 6, 5, 4, 3, 2]
    with pytest.raises(Exception, match="beyond the end of the line"):
        IndexString("1,2,3:20", True).plan(11)
    with pytest.raises(Exception, match="not a positive integer"):
        IndexString("1,2,3:0.5:end", True).plan(11)
    with pytest.raises(IndexStringError, match="not a positive integer"):
        IndexString("1,2,0:3", True)


# ------------------------------------------------------------------ 5: Unicode digits


@pytest.mark.parametrize("value", ["²", "٣", "1²", "१"])
def test_numbers_are_ascii_only(value):
    with pytest.raises(SetupFileError, match="ASCII") as e:
        parse_matlab_setup(f"params.ok = 1;\nparams.alpha = {value};\n", "u.m")
    assert e.value.line == 2


def test_index_string_numbers_are_ascii_only():
    with pytest.raises(IndexStringError):
        IndexString("1,2,٣", True)


# ----------------------------------------------------------- 6: ranges checked at load


@pytest.mark.parametrize("line, field", [
    ("params.robot.formtype = 6;", "params.robot.formtype"),
    ("params.robot.formtype = 1.5;", "params.robot.formtype"),
    ("params.robot.C = 1e300*eye(3);", "params.robot.C"),
    ("params.sensor1.kl = 1e300;", "params.sensor1.kl"),
    ("params.sensor1.kr = 1e300;", "params.sensor1.kr"),
    ("params.sensor2.stdrho = 1e300;", "params.sensor2.stdrho"),
    ("params.sensor2.stdrho = 1e-320;", "params.sensor2.stdrho"),
    ("params.robot.b = 1e-320;", "params.robot.b"),
    ("params.robot.b = 1e300;", "params.robot.b"),
    ("params.robot.rl = 1e300;", "params.robot.rl"),
    ("params.robot.rr = 1e-300;", "params.robot.rr"),
    ("params.robot.x = [1e300;1e300;0];", "params.robot.x"),
    ("params.sensor2.xs = [1e300;0;0];", "params.sensor2.xs"),
    ("params.sensor2.rs = 1e300;", "params.sensor2.rs"),
    ("params.sensor2.anglereso = 1e-300;", "params.sensor2.anglereso"),
    ("params.Cb = 1e-300*eye(2);", "params.Cb"),
    ("params.Cb = 1e300*eye(2);", "params.Cb"),
    ("params.axisvec = [-1e300 1 -1 1];", "params.axisvec"),
    ("params.windowsize = 1e15+1;", "params.windowsize"),
])
def test_values_outside_sensible_ranges_are_refused_at_load(tmp_path, line, field):
    p = _write(tmp_path, line + "\n")
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    assert e.value.field == field and e.value.line == N + 1 and e.value.file == str(p)
    assert len(str(e.value)) < 300


@pytest.mark.parametrize("line", [
    "params.robot.C = 1e6*eye(3);", "params.robot.formtype = 5;", "params.robot.b = 2;",
    "params.sensor1.kl = 0;", "params.robot.C = zeros(3);", "params.sensor2.stdrho = 1e-4;",
])
def test_sensible_values_are_still_accepted(tmp_path, line):
    read_setup(_write(tmp_path, line + "\n"))


def test_overrides_are_range_checked_too(tmp_path):
    exp = read_setup(_write(tmp_path))
    with pytest.raises(SetupFileError) as e:
        exp.with_overrides({"robot.b": 1e300})
    assert e.value.field == "params.robot.b"


# ---------------------------------------------------------------- 9: message leakage


def test_excerpt_is_short_and_printable():
    s = excerpt("root:x:0:0:" * 100 + "\x00\x1b[31m")
    assert len(s) <= 80 and s.isprintable() and " ... " in s
    assert excerpt("short") == "short"
    assert excerpt("a\x00b") == "a?b"


def test_long_user_values_are_shortened_in_messages(tmp_path):
    p = _write(tmp_path, f"params.sensor2.extractionfnc = '{'x' * 5000}';\n")
    exp = read_setup(p)  # an unregistered extractor is a SLAM problem, not a read error
    from navbook.slam import check_slam

    with pytest.raises(SetupFileError) as e:
        check_slam(exp)
    assert len(str(e.value)) < 400 and "xxxx" in str(e.value)
    p = _write(tmp_path, f"params.robot.name = [{' '.join(['1'] * 3000)}];\n")
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    assert len(str(e.value)) < 400


def test_a_syntax_error_quotes_at_most_80_characters_of_the_line():
    line = "params.a = 1 " + "x" * 500 + ";"
    with pytest.raises(SetupFileError) as e:
        parse_matlab_setup(line, "long.m")
    quoted = str(e.value).split("cannot read ", 1)[1]
    assert quoted.startswith("'") and quoted.index("'", 1) <= 81


# --------------------------------------------------------------- 10: TOML and syntax


@pytest.mark.parametrize("text, needle", [
    ("alpha = 1" + "0" * 400 + "\n", "too large"),
    ("alpha = 1979-05-27\n", "date or time"),
    ("alpha = 07:32:00\n", "date or time"),
    ("axisvec = [1979-05-27, 1, 2, 3]\n", "date or time"),
    ("axisvec = [1" + "0" * 400 + ", 1, 2, 3]\n", "params.axisvec"),
])
def test_toml_numbers_and_dates_are_clear_errors(tmp_path, text, needle):
    p = tmp_path / "x.toml"
    p.write_text(text)
    with pytest.raises(SetupFileError) as e:
        read_setup(p, check_files=False)
    assert needle in str(e.value) and e.value.file == str(p)


def test_utf8_byte_order_mark_is_skipped(tmp_path):
    p = _write(tmp_path)
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert read_setup(p).master == 2
    t = tmp_path / "x.toml"
    t.write_bytes(b"\xef\xbb\xbfmastersensid = 1\n[sensor1]\ndatafile = 'enc.txt'\n"
                  b"label = 'E'\nindexstr = '1,2,4,3'\n")
    assert read_setup(t).master == 1


def test_matlab_block_comments_are_comments(tmp_path):
    got = parse_matlab_setup("params.a = 1;\n%{\nparams.a = 2;\n  %{\nparams.b = 3;\n  %}\n"
                             "params.c = 4;\n%}\nparams.d = 5;\n")
    assert got.fields == {"a": 1.0, "d": 5.0} and got.lines["d"] == 9
    # '%{' with text after it is a line comment, as in MATLAB
    assert parse_matlab_setup("%{ not a block\nparams.a = 2;\n").fields == {"a": 2.0}
    with pytest.raises(SetupFileError, match="not closed") as e:
        parse_matlab_setup("params.a = 1;\n%{\nparams.a = 2;\n", "b.m")
    assert e.value.line == 2


def test_block_comment_hides_a_bad_value(tmp_path):
    p = _write(tmp_path, "%{\nparams.robot.b = -1;\n%}\n")
    assert read_setup(p).robot.b == 0.4


# ---------------------------------------------------------------- 7: data values


def _bad_data(tmp_path, *, enc=ENC, scan=SCAN, extra=""):
    p = _write(tmp_path, extra, enc=enc, scan=scan)
    with pytest.raises(DataFileError) as e:
        read_steps(read_setup(p))
    return e.value


def test_huge_encoder_value_is_an_error_naming_file_and_line(tmp_path):
    lines = ENC.splitlines(keepends=True)
    lines[5] = "E 6 1e300 0.12\n"
    e = _bad_data(tmp_path, enc="".join(lines))
    assert e.file.endswith("enc.txt") and e.line == 6
    assert "token 3 '1e300' (field data2 of sensor 1, the wheel encoders) is out of range" \
        in str(e)


@pytest.mark.parametrize("token, needle", [("-4x", "is not a number"),
                                           ("1e999", "is not a finite number"),
                                           ("1e300", "is out of range")])
def test_bad_token_in_a_column_that_downsampling_drops(tmp_path, token, needle):
    lines = SCAN.splitlines(keepends=True)
    toks = lines[2].split()
    toks[-1] = token  # the last range value: dropped with sdownsample = 2
    lines[2] = " ".join(toks) + "\n"
    e = _bad_data(tmp_path, scan="".join(lines), extra="params.sensor2.sdownsample = 2;\n")
    assert e.file.endswith("scan.txt") and e.line == 3 and needle in str(e)
    assert f"token 9 {token!r}" in str(e)


def test_unmapped_and_count_tokens_must_be_numbers_too(tmp_path):
    lines = SCAN.splitlines(keepends=True)
    lines[1] = lines[1].replace(" 3 ", " nan ", 1)  # the point count, mapped as data1
    e = _bad_data(tmp_path, scan="".join(lines))
    assert e.line == 2 and "token 3 'nan'" in str(e)


def test_non_master_timestamps_must_not_decrease(tmp_path):
    lines = ENC.splitlines(keepends=True)
    lines[10], lines[11] = lines[11], lines[10]
    e = _bad_data(tmp_path, enc="".join(lines))
    assert e.file.endswith("enc.txt") and e.line == 12
    assert "timestamp 11 is earlier than 12 on line 11" in str(e) and "sensor 1" in str(e)


def test_huge_timestamp_is_an_error(tmp_path):
    e = _bad_data(tmp_path, scan=SCAN + "S 1e30 1 1.0 1.0\n")
    assert e.line == SCAN.count("\n") + 1 and "timestamp" in str(e)


# -------------------------------------------------------------- 8: memory of data files


def _parse_all(exp):
    out = {}
    for sid, d in load_sensor_data(exp).items():
        out[sid] = (d.phys.tolist(), d.times.tolist(),
                    None if d.scalar is None else d.scalar.tolist(),
                    [d.reading(i).as_dict() for i in range(len(d))])
    return out


def test_chunked_parsing_gives_the_same_result_as_one_chunk(tmp_path, monkeypatch):
    """Issue 13.8: files are parsed in chunks (no Python object per line kept); tiny
    chunks must give exactly what one chunk gives, CRLF endings included."""
    from navbook.io import data

    p = _write(tmp_path, enc=ENC.replace("\n", "\r\n"), scan="% comment\n" + SCAN + "\n")
    exp = read_setup(p)
    whole = _parse_all(exp)
    steps = [s.as_dict() for s in read_steps(exp)]
    monkeypatch.setattr(data, "_CHUNK", 7)
    assert _parse_all(exp) == whole
    assert [s.as_dict() for s in read_steps(exp)] == steps
    # an error in a late chunk names its line
    lines = SCAN.splitlines(keepends=True)
    lines[-1] = lines[-1].replace("2.0", "2.x")
    e = _bad_data(tmp_path, scan="".join(lines))
    assert e.line == len(lines)


def test_parsed_data_are_compact_arrays(tmp_path):
    exp = read_setup(_write(tmp_path))
    d = load_sensor_data(exp)
    enc, scan = d[1], d[2]
    assert enc.values is None and enc.scalar.dtype == float and enc.scalar.shape == (39, 2)
    assert scan.scalar is None and scan.values.dtype == float
    for x in (enc, scan):
        assert x.phys.dtype == np.int64 and x.times.dtype == float
        assert not any(isinstance(v, list) for v in vars(x).values())


@pytest.mark.data
def test_real_datasets_read_as_before(data_dir):
    """The rewritten parser against numbers computed independently from the text."""
    from navbook import datasets

    exp = datasets.load("sjursflat-lines", root=data_dir)
    d = load_sensor_data(exp)
    text = (data_dir / "sjursflat" / "sjursflat.enc").read_text().split("\n")
    rows = [ln.split() for ln in text if ln.startswith("E ")]
    assert len(d[1]) == len(rows)
    np.testing.assert_array_equal(d[1].times, [float(r[1]) for r in rows])
    np.testing.assert_array_equal(d[1].scalar, [[float(r[3]), float(r[2])] for r in rows])
    scan = (data_dir / "sjursflat" / "sjursflat.scn").read_text().split("\n")
    first = next(ln.split() for ln in scan if ln.startswith("S "))
    r = d[2].reading(0)
    assert r.time == float(first[1]) and r["data1"] == float(first[2])
    np.testing.assert_array_equal(r["data2"], [float(v) for v in first[3::2]])
    np.testing.assert_array_equal(r["data3"], [float(v) for v in first[4::2]])


# ------------------------------------------------------------ 9: data-file messages


@pytest.mark.parametrize("target", ["/etc/passwd", "/proc/self/environ"])
def test_a_system_file_as_data_file_does_not_leak_its_content(tmp_path, target):
    p = _write(tmp_path, f"params.sensor3.datafile = '{target}';\n"
                         "params.sensor3.label = 'X';\nparams.sensor3.indexstr = '1,2';\n")
    try:
        read_steps(read_setup(p))
    except DataFileError as e:
        msg = str(e)
    else:  # pragma: no cover
        raise AssertionError("accepted")
    assert len(msg) < 300 and "root:" not in msg and "PATH=" not in msg and "HOME" not in msg


def test_labels_found_are_few_and_label_like(tmp_path):
    scan = "".join(f"L{i} 1 2\n" for i in range(50)) + "root:x:0:0:root:/root:/bin/bash 1\n"
    e = _bad_data(tmp_path, scan=scan)
    msg = str(e)
    assert "labels found: L0, L1, L10, L11, L12, ...)" in msg and "root:x" not in msg


def _steps_both_ways(exp, **kw):
    from navbook.io.data import StepIterator

    planned = StepIterator(exp, **kw)
    assert planned._plan is not None
    one_by_one = StepIterator(exp, **kw)
    one_by_one._plan = None
    a = [(s.k, s.time, s.as_dict()) for s in planned]
    b = [(s.k, s.time, s.as_dict()) for s in one_by_one]
    assert planned.eof == one_by_one.eof and planned.returned == one_by_one.returned
    return a, b


@pytest.mark.parametrize("seed", range(12))
def test_vectorised_stepping_is_the_sequential_rule(tmp_path, seed):
    """Issue 13.8: the steps are planned at once (searchsorted on sorted times) when no
    sensor downsamples in time; they must be exactly the one-at-a-time rule's."""
    rng = np.random.default_rng(seed)
    tm = np.unique(rng.integers(0, 60, 12))  # master times, strictly increasing
    te = np.sort(rng.integers(0, 70, 40))  # encoder times: repeats and ties with t_k
    tb = np.sort(rng.integers(0, 70, 15))
    enc = "".join(f"E {t} {i} {2 * i}\n" for i, t in enumerate(te))
    scan = "".join(f"S {t} 1 1.0 2.0\n" for t in tm)
    bcn = "".join(f"B {t} {i}\n" for i, t in enumerate(tb))
    lines = (enc + scan + bcn).splitlines(keepends=True)
    rng.shuffle(lines)  # one file, the sensors' lines interleaved (each keeps its order)
    by = {c: [ln for ln in (enc + scan + bcn).splitlines(keepends=True) if ln[0] == c]
          for c in "ESB"}
    mixed, pos = [], {c: 0 for c in "ESB"}
    for ln in lines:
        c = ln[0]
        mixed.append(by[c][pos[c]])
        pos[c] += 1
    (tmp_path / "all.txt").write_text("".join(mixed))
    exp = Experiment.from_dict({
        "sensor1": {"datafile": "all.txt", "label": "E", "indexstr": "1,2,4,3",
                    "isrelative": int(rng.integers(2))},
        "sensor2": {"datafile": "all.txt", "label": "S", "indexstr": "1,2,3,4:2:end"},
        "sensor3": {"datafile": "all.txt", "label": "B", "indexstr": "1,2,3",
                    "isrelative": int(rng.integers(2))},
        "mastersensid": 2}, base_dir=tmp_path)
    for start in (1, 3):
        a, b = _steps_both_ways(exp, start=start)
        assert a == b


@pytest.mark.data
@pytest.mark.parametrize("name", ["sjursflat-lines", "sjursflat-beacons", "bakery1"])
def test_vectorised_stepping_on_the_datasets(data_dir, name):
    from navbook import datasets

    a, b = _steps_both_ways(datasets.load(name, root=data_dir), steps=60)
    assert a == b and len(a) == 60
