"""Setup files: the no-eval MATLAB reader, the TOML form, typing, defaults, validation."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from navbook.io import (
    DataFileError,
    Experiment,
    IndexStringError,
    NavbookInputError,
    SetupFileError,
    parse_matlab_setup,
    read_setup,
)
from navbook.slam import check_slam, slam_problems

SETUPS = {
    "atrium": "atrium/atriumsetup.m",
    "bakery1": "bakery/bakery1setup.m",
    "bakery3": "bakery/bakery3setup.m",
    "sjursflat-beacons": "sjursflat/sjursflatbeaconsetup.m",
    "sjursflat-lines": "sjursflat/sjursflatlinesetup.m",
}

MINIMAL = """\
% a minimal experiment
params.sensor1.datafile = 'enc.txt';
params.sensor1.label = 'E';
params.sensor1.isrelative = 1;
params.sensor1.indexstr = '1,2,3,4';
params.sensor2.datafile = 'scan.txt';
params.sensor2.label = 'S';
params.sensor2.indexstr = '1,2,3,4:2:end,5:2:end';
params.sensor2.extractionfnc = 'extractlines';
params.sensor2.rs = 8;
params.mastersensid = 2;
params.robot.b = 0.5;
params.alpha = 0.99;
params.windowsize = 9;
params.Cb = 0.01*eye(2);
"""


def fvals(text: str) -> dict:
    return parse_matlab_setup(text).fields


# ----------------------------------------------------------------- the MATLAB subset


def test_values_numbers_strings_matrices():
    f = fvals(
        "params.a = 3; params.b = -0.5e-3; params.c = .5;\n"
        "params.s = 'it''s'; params.d = \"dq\";\n"
        "params.v = [0; 0; -6.5*pi/180];\n"
        "params.m = [1 2; 3 4];\n"
        "params.m2 = [1, 2\n 3, 4];\n"
        "params.e = 0.0001*eye(3); params.z = zeros(3,1); params.o = ones(2);\n"
        "params.p = 1*pi/180; params.q = 2^-1; params.t = [1 2 3]';\n"
        "params.r = 1:3; params.rr = 5:-2:1; params.k = [eye(2) zeros(2,1)];\n"
    )
    assert f["a"] == 3.0 and f["b"] == -0.5e-3 and f["c"] == 0.5
    assert f["s"] == "it's" and f["d"] == "dq"
    np.testing.assert_array_equal(f["v"], [[0], [0], [-6.5 * math.pi / 180]])
    np.testing.assert_array_equal(f["m"], [[1, 2], [3, 4]])
    np.testing.assert_array_equal(f["m2"], [[1, 2], [3, 4]])
    np.testing.assert_array_equal(f["e"], 1e-4 * np.eye(3))
    np.testing.assert_array_equal(f["z"], np.zeros((3, 1)))
    np.testing.assert_array_equal(f["o"], np.ones((2, 2)))
    assert f["p"] == 1 * math.pi / 180 and f["q"] == 0.5
    np.testing.assert_array_equal(f["t"], [[1], [2], [3]])
    np.testing.assert_array_equal(f["r"], [[1, 2, 3]])
    np.testing.assert_array_equal(f["rr"], [[5, 3, 1]])
    np.testing.assert_array_equal(f["k"], [[1, 0, 0], [0, 1, 0]])


def test_blanks_in_matrices_follow_matlab():
    np.testing.assert_array_equal(fvals("params.a = [1 -2];")["a"], [[1, -2]])
    assert fvals("params.a = [1 - 2];")["a"] == -1.0
    assert fvals("params.a = [1 -2 + 3];")["a"].tolist() == [[1.0, 1.0]]
    np.testing.assert_array_equal(fvals("params.a = [2 * 3, 4];")["a"], [[6, 4]])


def test_arithmetic_precedence():
    f = fvals("params.a = 1 + 2*3 - 4/2; params.b = -2^2; params.c = (1+2)*3;"
              "params.d = [1 2]*[3; 4]; params.e = [1 2].*[3 4];")
    assert f["a"] == 5.0 and f["b"] == -4.0 and f["c"] == 9.0 and f["d"] == 11.0
    np.testing.assert_array_equal(f["e"], [[3, 8]])


def test_comments_continuations_and_line_endings():
    text = ("% header\r\nparams.a = 1; % trailing\rparams.b = 'x%y';\n\n"
            "params.c = [1 2 ...\r\n 3];\nparams.d.e.f = 2")
    p = parse_matlab_setup(text)
    assert p.fields["a"] == 1.0 and p.fields["b"] == "x%y"
    np.testing.assert_array_equal(p.fields["c"], [[1, 2, 3]])
    assert p.fields["d"] == {"e": {"f": 2.0}}
    assert p.lines == {"a": 2, "b": 3, "c": 5, "d.e.f": 7}


def test_last_assignment_wins():
    p = parse_matlab_setup("params.a = 1;\nparams.a = 2;\n")
    assert p.fields["a"] == 2.0 and p.lines["a"] == 2


@pytest.mark.parametrize(
    "line, reason",
    [
        ("params.a = 1 2;", "end of the statement"),
        ("params.a = ;", "unexpected ';'"),
        ("params.a = 1 +", "missing value"),
        ("params.a = [1 2; 3];", "same number of columns"),
        ("params.a = 'abc", "unterminated string"),
        ("params.a = foo;", "unknown name 'foo'"),
        ("params.a = [1 2] * [3 4];", "matrix product"),
        ("params.a = [1 2] / [3 4];", "scalar divisor"),
        ("params.a = 'x' + 1;", "string"),
        ("params.a(2) = 3;", "expected '='"),
        ("x = 3;", "only assignments"),
        ("params = 3;", "assign fields of params"),
        ("params.a = zeros(1e4, 1e4);", "too large"),
        ("params.a = eye(2.5);", "integer sizes"),
        ("params.a = 12abc;", "cannot read the number"),
    ],
)
def test_syntax_errors_name_file_line_and_text(line, reason):
    text = "params.ok = 1;\n" + line + "\n"
    with pytest.raises(SetupFileError) as e:
        parse_matlab_setup(text, "my.m")
    assert str(e.value).startswith(f"setup file my.m, line 2: cannot read '{line}'")
    assert reason in str(e.value)
    assert e.value.line == 2 and e.value.file == "my.m"


@pytest.mark.parametrize(
    "value, reason",
    [  # review A3: each of these was a RecursionError
        ("(" * 3000 + "0.5" + ")" * 3000, "nested too deeply"),
        ("-" * 5000 + "0.5", "nested too deeply"),
        ("[" * 3000 + "1" + "]" * 3000, "nested too deeply"),
        ("sqrt(" * 3000 + "1" + ")" * 3000, "nested too deeply"),
        ("[(" * 1500 + "1" + ")]" * 1500, "nested too deeply"),
        ("(" * 101 + "0.5" + ")" * 101, "more than 100 levels"),
    ],
)
def test_deep_nesting_is_a_syntax_error(value, reason):
    text = "params.ok = 1;\nparams.alpha = " + value + ";\n"
    with pytest.raises(SetupFileError) as e:
        parse_matlab_setup(text, "my.m")
    msg = str(e.value)
    assert msg.startswith("setup file my.m, line 2: cannot read 'params.alpha = ")
    assert reason in msg and e.value.line == 2
    assert len(msg) < 400  # the long line is shown shortened


def test_nesting_up_to_the_limit_is_read():
    from navbook.io.matlab import MAX_DEPTH

    f = fvals("params.a = " + "(" * MAX_DEPTH + "0.5" + ")" * MAX_DEPTH + ";\n"
              "params.b = " + "-" * MAX_DEPTH + "0.5;\n"
              "params.c = " + "[" * MAX_DEPTH + "1 2" + "]" * MAX_DEPTH + ";\n"
              "params.d = " + "+".join(["1"] * 5000) + ";\n")
    assert f["a"] == 0.5 and f["b"] == 0.5 and f["d"] == 5000.0
    np.testing.assert_array_equal(f["c"], [[1, 2]])


def test_field_path_depth_is_limited():
    with pytest.raises(SetupFileError, match="more than 32 names") as e:
        parse_matlab_setup("params." + ".".join(["a"] * 3000) + " = 1;\n", "my.m")
    assert e.value.line == 1 and len(str(e.value)) < 400
    f = fvals("params." + ".".join(["a"] * 32) + " = 1;")
    assert isinstance(f["a"], dict)


@pytest.mark.parametrize(
    "code",
    [
        "system('touch {marker}')",
        "params.a = system('touch {marker}');",
        "params.a = [system('touch {marker}')];",
        "params.a = eval('system(''touch {marker}'')');",
        "unix('touch {marker}');",
        "!touch {marker}",
        "import os; os.system('touch {marker}')",
        "__import__('os').system('touch {marker}')",
        "params.a = __import__('os').system('touch {marker}')",
        "exec(\"open('{marker}', 'w')\")",
        "params.a = 1; delete('{marker}')",
    ],
)
def test_code_is_rejected_and_nothing_runs(tmp_path, code):
    marker = tmp_path / "ran"
    setup = tmp_path / "evil.m"
    setup.write_text(MINIMAL + code.format(marker=marker) + "\n")
    for name in ("enc.txt", "scan.txt"):
        (tmp_path / name).write_text("E 1 0 0\n")
    with pytest.raises(SetupFileError) as e:
        read_setup(setup)
    assert "cannot read" in str(e.value)
    assert e.value.line == MINIMAL.count("\n") + 1
    assert not marker.exists()


def test_python_setup_in_toml_clothes_is_rejected(tmp_path):
    marker = tmp_path / "ran"
    p = tmp_path / "evil.toml"
    p.write_text(f"__import__('os').system('touch {marker}')\n")
    with pytest.raises(SetupFileError, match="cannot read the TOML"):
        read_setup(p)
    assert not marker.exists()


def test_io_package_never_evaluates_text():
    import navbook.io as nio

    banned = re.compile(r"(?<![\w.])(eval|exec|compile|__import__)\(")
    for f in Path(nio.__file__).parent.glob("*.py"):
        assert not banned.findall(f.read_text()), f.name


# ------------------------------------------------------------- the toolbox's setup files


@pytest.mark.data
@pytest.mark.parametrize("name", sorted(SETUPS))
def test_reads_every_toolbox_setup_file(data_dir, name):
    exp = read_setup(data_dir / SETUPS[name], check_files=(name != "atrium"))
    assert exp.master == 2
    assert exp.sensors[1].label == "E" and exp.sensors[1].isrelative is True
    assert exp.sensors[2].label == "S"
    assert exp.sensors[1].datafile.resolve().parent == (data_dir / SETUPS[name]).resolve().parent
    assert exp.robot.cls == "robotdd"
    assert exp.params.mapfile is None
    assert exp.path == data_dir / SETUPS[name]


@pytest.mark.data
def test_typed_fields_of_sjursflat_beacons(data_dir):
    exp = read_setup(data_dir / SETUPS["sjursflat-beacons"])
    s1, s2, s3 = exp.sensors[1], exp.sensors[2], exp.sensors[3]
    assert s1.indexstr == "1,2,4,3" and s1.kl == 0.00001 and s1.kr == 0.00001
    assert s1.tdownsample == 1 and s1.sdownsample == 1 and s1.extractionfnc == ""
    np.testing.assert_array_equal(s1.xs, np.zeros(3))
    assert s2.sdownsample == 20 and s2.rs == 8.0 and s2.anglereso == 0.5 * math.pi / 180
    assert s2.stdrho == 0.02 and s2.extractionfnc == ""
    np.testing.assert_array_equal(s2.xs, [0.2945, 0, 0])
    assert s2.xs.shape == (3,)
    assert s3.datafile.name == "sjursflat.bcn" and s3.label == "B"
    assert s3.extractionfnc == "extractbeacons"
    r = exp.robot
    assert (r.name, r.formtype, r.b, r.rl, r.rr) == ("SmartRob2", 4, 0.396, 0.038, 0.038)
    np.testing.assert_array_equal(r.C, 1e-4 * np.eye(3))
    assert r.x.shape == (3,) and r.C.shape == (3, 3)
    p = exp.params
    assert (p.beaconthreshdist, p.ignoredist, p.minnpoints, p.alpha) == (0.15, 0.1, 2, 0.999)
    np.testing.assert_array_equal(p.Cb, 0.01 * np.eye(2))
    assert p.windowsize is None and p.axisvec is None


@pytest.mark.data
def test_bakery3_defaults_and_unknown_fields_kept(data_dir):
    exp = read_setup(data_dir / SETUPS["bakery3"])
    np.testing.assert_array_equal(exp.robot.x, np.zeros(3))
    np.testing.assert_array_equal(exp.robot.C, np.zeros((3, 3)))  # bakery3 relies on this
    np.testing.assert_array_equal(exp.robot.extra["xsensor"].ravel(), [0, 0, -6.5 * math.pi / 180])
    np.testing.assert_array_equal(exp.sensors[2].xs, [0, 0, -6.5 * math.pi / 180])
    np.testing.assert_array_equal(exp.params.axisvec, [-30, 13, -17, 24])
    assert exp.params.cyclic is True and exp.params.windowsize == 11


@pytest.mark.data
def test_mixed_line_endings_file(data_dir):
    raw = (data_dir / SETUPS["sjursflat-lines"]).read_bytes()
    assert b"\r\n" in raw and raw.count(b"\n") > raw.count(b"\r\n")  # really mixed
    exp = read_setup(data_dir / SETUPS["sjursflat-lines"])
    assert exp.lines["sensor1.name"] == 14
    assert exp.params.threshfidel == 0.1 and exp.params.fusealpha == 0.9999


# --------------------------------------------------------------------------- TOML form

TOML_LINES = """\
mastersensid = 2
windowsize = 11
threshfidel = 0.1
fusealpha = 0.9999
minlength = 0.6
compensa = 0.017453292519943295
compensr = 0.01
cyclic = 0
alpha = 0.99
axisvec = [-3, 7, -8, 1.2]
mapfile = ""

[sensor1]
name = "Wheel encoders"
datafile = "{enc}"
label = "E"
isrelative = 1
indexstr = "1,2,4,3"
kl = 0.00005
kr = 0.00005

[sensor2]
name = "Sick LMS200 indoor"
datafile = "{scn}"
label = "S"
indexstr = "1,2,3,4:2:end,5:2:end"
extractionfnc = "extractlines"
rs = 8.0
anglereso = 0.008726646259971648
stdrho = 0.03
xs = [0.2945, 0, 0.0]

[robot]
name = "SmartRob2"
class = "robotdd"
formtype = 4
b = 0.396
rl = 0.038
rr = 0.038
x = [0, 0, 0]
C = [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]
"""


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    return a == b


@pytest.mark.data
def test_toml_form_equals_matlab_form(data_dir, tmp_path):
    m = read_setup(data_dir / SETUPS["sjursflat-lines"])
    p = tmp_path / "lines.toml"
    p.write_text(TOML_LINES.format(enc=m.sensors[1].datafile, scn=m.sensors[2].datafile))
    t = read_setup(p)
    assert t.master == m.master
    for sid in (1, 2):
        for f in ("name", "datafile", "label", "isrelative", "tdownsample", "sdownsample",
                  "indexstr", "extractionfnc", "xs", "kl", "kr", "rs", "anglereso", "stdrho"):
            assert _same(getattr(t.sensors[sid], f), getattr(m.sensors[sid], f)), (sid, f)
    for f in ("name", "cls", "formtype", "b", "rl", "rr", "x", "C"):
        assert _same(getattr(t.robot, f), getattr(m.robot, f)), f
    for f in ("alpha", "windowsize", "threshfidel", "fusealpha", "minlength", "compensa",
              "compensr", "cyclic", "axisvec", "mapfile", "Cb"):
        assert _same(getattr(t.params, f), getattr(m.params, f)), f


@pytest.mark.parametrize(
    "text, field, needle",
    [
        ("mastersensid = 1\nx = " + "[" * 3000 + "]" * 3000 + "\n", None, "nested too deeply"),
        ("mastersensid = 1\nx = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n", None,
         "nested too deeply"),
        ("mastersensid = 1\n[" + ".".join(["a"] * 40) + "]\nb = 1\n", "params.a.a.a",
         "nested more than 32"),
        ("mastersensid = 1\n[robot]\nC = [[1, 2], [3]]\n", "params.robot.C",
         "rows of different lengths"),
        ("mastersensid = 1\n[robot]\nC = [[[1]]]\n", "params.robot.C", "not a deeper list"),
        ("mastersensid = 1\nCb = [{a = 1}]\n", "params.Cb", "not numbers"),
    ],
)
def test_toml_structures_that_are_not_settings(tmp_path, text, field, needle):
    p = tmp_path / "x.toml"
    p.write_text(text)
    with pytest.raises(SetupFileError) as e:
        read_setup(p, check_files=False)
    assert needle in str(e.value) and e.value.file == str(p)
    if field is not None:
        assert e.value.field.startswith(field)


def test_toml_params_table_and_error_lines(tmp_path):
    for name in ("enc.txt", "scan.txt"):
        (tmp_path / name).write_text("E 1 0 0\n")
    body = TOML_LINES.format(enc="enc.txt", scn="scan.txt")
    p = tmp_path / "x.toml"
    p.write_text("[params]\n" + body.replace("[sensor", "[params.sensor").replace(
        "[robot]", "[params.robot]"))
    assert read_setup(p).sensors[2].datafile == tmp_path / "scan.txt"
    p.write_text(body.replace("alpha = 0.99", "alpha = 1.5"))
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    assert e.value.line == 9 and e.value.field == "params.alpha"
    p.write_text(body.replace('rs = 8.0', 'rs = -8.0'))
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    assert e.value.field == "params.sensor2.rs" and e.value.line == 28
    p.write_text("alpha = = 1\n")
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    assert e.value.line == 1


# -------------------------------------------------------------------------- validation


def _write(tmp_path: Path, extra: str = "", base: str = MINIMAL) -> Path:
    for name in ("enc.txt", "scan.txt"):
        (tmp_path / name).write_text("E 1 0 0\nS 1 1 0 0\n")
    p = tmp_path / "exp.m"
    p.write_text(base + extra)
    return p


def test_minimal_setup_types_and_defaults(tmp_path):
    exp = read_setup(_write(tmp_path))
    s2 = exp.sensors[2]
    assert s2.name == "" and s2.isrelative is False and s2.tdownsample == 1
    assert s2.datafile == tmp_path / "scan.txt"
    assert exp.robot.rl == 0.08 and exp.robot.rr == 0.08 and exp.robot.b == 0.5
    assert exp.params.alpha == 0.99 and exp.params.windowsize == 9
    assert exp.master_sensor is s2
    assert exp.name == "exp"


N = MINIMAL.count("\n") + 1  # the line the extra assignment lands on


@pytest.mark.parametrize(
    "line, field, needle",
    [
        ("params.alpha = 1;", "params.alpha", "(0, 1)"),
        ("params.alpha = 0;", "params.alpha", "(0, 1)"),
        ("params.fusealpha = 1.2;", "params.fusealpha", "(0, 1)"),
        ("params.windowsize = 4;", "params.windowsize", "odd"),
        ("params.windowsize = 1;", "params.windowsize", ">= 3"),
        ("params.windowsize = 3.5;", "params.windowsize", "integer"),
        ("params.minlength = 0;", "params.minlength", "positive"),
        ("params.beaconthreshdist = -1;", "params.beaconthreshdist", "positive"),
        ("params.minnpoints = 0;", "params.minnpoints", "positive"),
        ("params.ignoredist = -0.1;", "params.ignoredist", ">= 0"),
        ("params.sensor2.rs = -8;", "params.sensor2.rs", "positive"),
        ("params.sensor2.stdrho = 0;", "params.sensor2.stdrho", "positive"),
        ("params.sensor2.tdownsample = 0;", "params.sensor2.tdownsample", "positive"),
        ("params.sensor2.sdownsample = 1.5;", "params.sensor2.sdownsample", "integer"),
        ("params.sensor1.isrelative = 2;", "params.sensor1.isrelative", "0 or 1"),
        ("params.sensor1.kl = -1;", "params.sensor1.kl", ">= 0"),
        ("params.sensor2.xs = [1 2];", "params.sensor2.xs", "length 3"),
        ("params.sensor2.xs = 'abc';", "params.sensor2.xs", "string"),
        ("params.sensor2.label = '5';", "params.sensor2.label", "number"),
        ("params.sensor2.indexstr = 3;", "params.sensor2.indexstr", "string"),
        ("params.robot.b = 0;", "params.robot.b", "positive"),
        ("params.robot.rl = -0.1;", "params.robot.rl", "positive"),
        ("params.robot.x = [0 0];", "params.robot.x", "length 3"),
        ("params.robot.C = eye(2);", "params.robot.C", "3x3"),
        ("params.robot.C = [1 2 0; 0 1 0; 0 0 1];", "params.robot.C", "symmetric"),
        ("params.robot.C = -eye(3);", "params.robot.C", "positive semi-definite"),
        ("params.robot.C = 0.1;", "params.robot.C", "3x3"),
        ("params.Cb = eye(3);", "params.Cb", "2x2"),
        ("params.Cb = [1 2; 2 1];", "params.Cb", "positive definite"),
        # review B3: a PSD but singular Cb passed and failed in step 1 (extraction inverts it)
        ("params.Cb = zeros(2);", "params.Cb", "positive definite"),
        ("params.Cb = [1 1; 1 1];", "params.Cb", "positive definite"),
        ("params.mastersensid = 5;", "params.mastersensid", "not defined"),
        ("params.sensor4.datafile = 'x';", "params.sensor3", "without gaps"),
        ("params.axisvec = [1 0 0 1];", "params.axisvec", "min < max"),
    ],
)
def test_validation_names_file_line_and_field(tmp_path, line, field, needle):
    p = _write(tmp_path, line + "\n")
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    err = e.value
    assert isinstance(err, NavbookInputError) and isinstance(err, ValueError)
    assert needle in str(err)
    assert err.field == field
    assert err.file == str(p)
    assert f"setup file {p}" in str(err) and f"field {field}" in str(err)
    if field not in ("params.sensor3",):
        assert err.line == N
        assert f"line {N}" in str(err)


def test_missing_required_fields(tmp_path):
    base = MINIMAL.replace("params.sensor2.indexstr = '1,2,3,4:2:end,5:2:end';\n", "")
    with pytest.raises(SetupFileError, match="params.sensor2.indexstr: is missing"):
        read_setup(_write(tmp_path, base=base))
    base = MINIMAL.replace("params.mastersensid = 2;\n", "")
    with pytest.raises(SetupFileError, match="mastersensid: is missing"):
        read_setup(_write(tmp_path, base=base))


def test_index_string_without_timestamp_names_setup_line(tmp_path):
    p = _write(tmp_path, "params.sensor1.indexstr = '1,3,4';\n")
    with pytest.raises(IndexStringError) as e:
        read_setup(p)
    assert e.value.line == N and e.value.field == "params.sensor1.indexstr"
    assert "no timestamp" in str(e.value)


def test_missing_data_file_names_file_and_setup_line(tmp_path):
    p = _write(tmp_path, "params.sensor2.datafile = 'nothere.scn';\n")
    with pytest.raises(DataFileError) as e:
        read_setup(p)
    msg = str(e.value)
    assert "nothere.scn" in msg and f"line {N}" in msg and str(tmp_path) in msg
    exp = read_setup(p, check_files=False)  # settings can still be inspected
    assert exp.sensors[2].datafile.name == "nothere.scn"


def test_isabsolute_alias(tmp_path):
    exp = read_setup(_write(tmp_path, "params.sensor2.isabsolute = 1;\n"))
    assert exp.sensors[2].isrelative is True
    with pytest.raises(SetupFileError, match="contradicts"):
        read_setup(_write(tmp_path, "params.sensor1.isabsolute = 0;\n"))


def test_user_fields_are_kept(tmp_path):
    exp = read_setup(_write(tmp_path, "params.myparam = [1 2 3];\nparams.my.nested.v = 'x';\n"
                                      "params.sensor2.rhoparam1 = 0.1;\n"))
    np.testing.assert_array_equal(exp.params.extra["myparam"], [[1, 2, 3]])
    assert exp.params.extra["my"] == {"nested": {"v": "x"}}
    assert exp.sensors[2].extra == {"rhoparam1": 0.1}


def test_with_overrides_is_a_validated_copy(tmp_path):
    exp = read_setup(_write(tmp_path))
    new = exp.with_overrides({"alpha": 0.9, "params.windowsize": 7, "sensor2.stdrho": 0.05,
                              "robot.C": np.eye(3) * 0.01, "myparam": 3}, allow_new=True)
    assert (new.params.alpha, new.params.windowsize, new.sensors[2].stdrho) == (0.9, 7, 0.05)
    np.testing.assert_array_equal(new.robot.C, 0.01 * np.eye(3))
    assert new.params.extra["myparam"] == 3.0
    assert (exp.params.alpha, exp.params.windowsize, exp.sensors[2].stdrho) == (0.99, 9, None)
    with pytest.raises(SetupFileError) as e:
        exp.with_overrides({"windowsize": 8})
    assert e.value.field == "params.windowsize" and "odd" in str(e.value)
    with pytest.raises(SetupFileError):
        exp.with_overrides({"robot.C": [[1, 0], [0, 1]]})


def test_from_dict_in_code(tmp_path):
    (tmp_path / "e.txt").write_text("E 1 0 0\n")
    exp = Experiment.from_dict(
        {"sensor1": {"datafile": "e.txt", "label": "E", "indexstr": "1,2,3,4"},
         "mastersensid": 1, "robot": {"x": [1, 2, 0.5]}},
        base_dir=tmp_path, name="mine",
    )
    np.testing.assert_array_equal(exp.robot.x, [1, 2, 0.5])
    assert exp.name == "mine" and exp.path is None
    with pytest.raises(SetupFileError, match="<in code>"):
        Experiment.from_dict({"sensor1": {"datafile": "e.txt", "label": "E", "indexstr": "1,2"},
                              "mastersensid": 3}, base_dir=tmp_path)


def test_setup_file_not_found_and_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.m"):
        read_setup(tmp_path / "nope.m")
    with pytest.raises(SetupFileError, match="folder"):
        read_setup(tmp_path)


@pytest.mark.parametrize(
    "key, suggestion",
    [  # review B4: a typo went into params.extra and changed nothing
        ("aplha", "alpha"),
        ("params.aplha", "alpha"),
        ("windowsise", "windowsize"),
        ("cb", "Cb"),
        ("sensor2.stdroh", "sensor2.stdrho"),
        ("robot.clas", "robot.class"),
        ("sensor2.rhoparam", "sensor2.rhoparam1"),  # close to a user field of the setup
    ],
)
def test_with_overrides_rejects_unknown_fields_with_a_suggestion(tmp_path, key, suggestion):
    exp = read_setup(_write(tmp_path, "params.sensor2.rhoparam1 = 0.1;\n"))
    with pytest.raises(SetupFileError) as e:
        exp.with_overrides({key: 0.5})
    msg = str(e.value)
    assert f"did you mean {suggestion!r}?" in msg and "allow_new=True" in msg
    assert e.value.field == "params." + key.removeprefix("params.")
    assert str(exp.path) in msg
    new = exp.with_overrides({key: 0.5}, allow_new=True)  # an explicit new user field
    node = new.fields
    for part in key.removeprefix("params.").split("."):
        node = node[part]
    assert node == 0.5


def test_with_overrides_accepts_known_and_present_fields(tmp_path):
    exp = read_setup(_write(tmp_path, "params.myparam = 1;\nparams.sensor2.rhoparam1 = 0.1;\n"))
    new = exp.with_overrides({
        "myparam": 2,                 # a user field already in the setup
        "sensor2.rhoparam1": 0.2,     # a user field of a sensor
        "sensor2.anglereso": 0.01,    # a toolbox field absent from the setup
        "fusealpha": 0.9, "robot.formtype": 2, "mastersensid": 1,
    })
    assert new.params.extra["myparam"] == 2.0 and new.sensors[2].extra["rhoparam1"] == 0.2
    assert new.sensors[2].anglereso == 0.01 and new.master == 1
    # a structure value: each leaf is checked
    with pytest.raises(SetupFileError, match="did you mean 'robot.b'"):
        exp.with_overrides({"robot": {"b": 0.5, "bb": 1}})
    assert exp.with_overrides({"robot": {"b": 0.5, "rl": 0.1}}).robot.rl == 0.1
    with pytest.raises(SetupFileError, match="did you mean 'sensor2.stdrho'"):
        exp.with_overrides({"sensor2": {"stdroh": 1}})


def test_with_overrides_lines_and_source(tmp_path):
    exp = read_setup(_write(tmp_path))
    with pytest.raises(SetupFileError) as e:
        exp.with_overrides({"alpha": 2})
    assert e.value.line is None and "(with overrides)" in str(e.value)


# ------------------------------------------------------------------ SLAM prerequisites
# (checked by navbook.slam.slam_problems/check_slam: reading a setup file knows neither
# robots nor extractors -- issue 14, item 1)

SLAM_OK = MINIMAL + (
    "params.sensor1.kl = 0.0001;\nparams.sensor1.kr = 0.0001;\n"
    # what extractlines declares it needs (navbook.extraction.extract_lines.requires)
    "params.sensor2.stdrho = 0.02;\nparams.threshfidel = 0.2;\nparams.fusealpha = 0.999;\n"
    "params.minlength = 0.5;\nparams.compensa = 0.01;\nparams.compensr = 0.01;\n"
    "params.cyclic = 0;\n"
)


def _slam_case(tmp_path: Path, remove: str = "", extra: str = "") -> Path:
    base = SLAM_OK
    if remove:
        assert remove in base
        base = base.replace(remove, "")
    return _write(tmp_path, extra, base=base)


def test_complete_setup_has_no_slam_problems(tmp_path):
    exp = read_setup(_slam_case(tmp_path))
    assert slam_problems(exp) == []
    check_slam(exp)
    check_slam(read_setup(_slam_case(tmp_path)))


@pytest.mark.parametrize(
    "remove, extra, field, on_line, needle",
    [  # review A4, A5, A6: these were a TypeError/ValueError inside the first SLAM step
        ("params.alpha = 0.99;\n", "", "params.alpha", False, "significance level"),
        ("params.sensor1.kl = 0.0001;\n", "", "params.sensor1.kl", False, "left wheel"),
        ("params.sensor1.kr = 0.0001;\n", "", "params.sensor1.kr", False, "right wheel"),
        ("", "params.sensor1.indexstr = '1,2,3';\n", "params.sensor1.indexstr", True,
         "maps 1 data field"),
        ("", "params.sensor1.indexstr = '1,2,3:4';\n", "params.sensor1.indexstr", True,
         "(vector)"),
        ("", "params.sensor1.indexstr = '1,2,3:4,5';\n", "params.sensor1.indexstr", True,
         "(vector, scalar)"),
    ],
)
def test_missing_slam_prerequisites(tmp_path, remove, extra, field, on_line, needle):
    p = _slam_case(tmp_path, remove, extra)
    exp = read_setup(p)  # partial setups still load: import and rawdata can use them
    assert [e.field for e in slam_problems(exp)] == [field]
    with pytest.raises(SetupFileError) as e:
        check_slam(exp)
    err = e.value
    assert err.field == field and err.file == str(p) and needle in str(err)
    assert str(err).startswith(f"setup file {p}")
    assert err.line == (SLAM_OK.replace(remove, "").count("\n") + 1 if on_line else None)
    with pytest.raises(SetupFileError, match=re.escape(field)):
        check_slam(read_setup(p))


def test_an_unknown_extraction_function_is_a_slam_problem_not_a_read_error(tmp_path):
    p = _slam_case(tmp_path, extra="params.sensor2.extractionfnc = 'extractcircles';\n")
    exp = read_setup(p)   # reading does not depend on what is registered
    assert exp.sensors[2].extractionfnc == "extractcircles"
    [err] = slam_problems(exp)
    assert err.field == "params.sensor2.extractionfnc" and err.file == str(p)
    assert err.line == SLAM_OK.count("\n") + 1
    assert "unknown extraction function 'extractcircles'" in str(err)
    assert "register_extractor" in str(err)
    with pytest.raises(SetupFileError, match="extractcircles"):
        check_slam(exp)


def test_reading_a_setup_imports_no_robots_or_extractors(tmp_path):
    import subprocess
    import sys

    p = _slam_case(tmp_path)
    code = ("import sys, navbook.io; navbook.io.read_setup(sys.argv[1]); "
            "print(sorted(m for m in sys.modules if m.startswith('navbook.')))")
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True,
                         text=True, check=True).stdout
    assert "navbook.io" in out
    for upper in ("navbook.robots", "navbook.extraction", "navbook.features", "navbook.slam"):
        assert f"'{upper}'" not in out


def test_alpha_is_needed_only_with_an_extraction_function(tmp_path):
    p = _slam_case(tmp_path, "params.alpha = 0.99;\n",
                   "params.sensor2.extractionfnc = '';\n")
    assert slam_problems(read_setup(p)) == []


def test_all_slam_problems_are_listed(tmp_path):
    base = MINIMAL.replace("params.alpha = 0.99;\n", "")
    exp = read_setup(_write(tmp_path, "params.sensor1.indexstr = '1,2,3';\n", base=base))
    fields = [e.field for e in slam_problems(exp)]
    # then what extractlines declares it needs and MINIMAL lacks
    assert fields == ["params.sensor1.indexstr", "params.sensor1.kl", "params.sensor1.kr",
                      "params.alpha", "params.threshfidel", "params.fusealpha",
                      "params.minlength", "params.compensa", "params.compensr",
                      "params.cyclic", "params.sensor2.stdrho"]
    with pytest.raises(SetupFileError, match=r"\(also: params.sensor1.kl, params.sensor1.kr, "
                                             r"params.alpha, params.threshfidel, "):
        check_slam(exp)


def test_check_slam_after_overrides(tmp_path):
    exp = read_setup(_slam_case(tmp_path))
    bad = exp.with_overrides({"sensor1.indexstr": "1,2,3"})
    with pytest.raises(SetupFileError) as e:
        check_slam(bad)
    assert e.value.field == "params.sensor1.indexstr" and "(with overrides)" in str(e.value)
    with pytest.raises(SetupFileError, match="sensor1.indexstr"):
        check_slam(exp.with_overrides({"sensor1.indexstr": "1,2,3"}))


def test_extractor_requirements(tmp_path, monkeypatch):
    """Review B2: an extractor's ``requires`` is checked at load, naming file and field."""
    from navbook import extraction

    def mine(readings, sensor, params):  # pragma: no cover - never called
        return []

    mine.requires = ("myparam", "sensor.myrange", "windowsize")
    monkeypatch.setitem(extraction._REGISTRY, "extractmine", mine)
    p = _slam_case(tmp_path, extra="params.sensor2.extractionfnc = 'extractmine';\n")
    exp = read_setup(p)
    assert [e.field for e in slam_problems(exp)] == ["params.myparam",
                                                       "params.sensor2.myrange"]
    with pytest.raises(SetupFileError) as e:
        check_slam(exp)
    assert "'extractmine' of sensor 2 needs it" in str(e.value)
    assert e.value.file == str(p) and e.value.field == "params.myparam"
    ok = exp.with_overrides({"myparam": 1, "sensor2.myrange": 2}, allow_new=True)
    assert slam_problems(ok) == []
    # without `requires` nothing is checked
    del mine.requires
    assert slam_problems(exp) == []


def test_builtin_extractor_requirements_are_looked_up_by_name(tmp_path, monkeypatch):
    from navbook import extraction

    fn = extraction.get_extractor("extractlines")
    monkeypatch.setattr(fn, "requires", ("windowsize", "threshfidel", "sensor.stdrho"),
                        raising=False)
    case = _slam_case(tmp_path, remove="params.threshfidel = 0.2;\n")
    case.write_text(case.read_text().replace("params.sensor2.stdrho = 0.02;\n", ""))
    exp = read_setup(case)
    assert [e.field for e in slam_problems(exp)] == ["params.threshfidel",
                                                       "params.sensor2.stdrho"]


@pytest.mark.data
@pytest.mark.parametrize("name", sorted(SETUPS))
def test_toolbox_setups_are_complete_for_slam(data_dir, name):
    exp = read_setup(data_dir / SETUPS[name], check_files=False)
    assert slam_problems(exp) == []


# -------------------------------------------------------------------- unreadable files


def test_unreadable_setup_file_names_file_and_reason(tmp_path, monkeypatch):
    """Review A9: PermissionError and other OSErrors were tracebacks."""
    p = _write(tmp_path)
    under_a_file = p / "x.m"  # a file name used as a folder: NotADirectoryError
    with pytest.raises(SetupFileError) as e:
        read_setup(under_a_file)
    assert e.value.file == str(under_a_file) and "cannot be read (Not a directory)" in str(e.value)
    real = Path.read_bytes

    def denied(self):
        if self == p:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(SetupFileError) as e:
        read_setup(p)
    assert str(e.value) == f"setup file {p}: cannot be read (Permission denied)"


def test_data_file_problems_at_load(tmp_path):
    p = _write(tmp_path, "params.sensor2.datafile = 'enc.txt/scan.txt';\n")
    with pytest.raises(DataFileError) as e:
        read_setup(p)
    assert "cannot be read (Not a directory)" in str(e.value) and f"line {N}" in str(e.value)
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    p = _write(tmp_path, "params.sensor2.datafile = 'loop';\n")
    with pytest.raises(DataFileError, match="cannot be read .*symbolic links"):
        read_setup(p)
    (tmp_path / "dir").mkdir()
    p = _write(tmp_path, "params.sensor2.datafile = 'dir';\n")
    with pytest.raises(DataFileError, match="is a folder"):
        read_setup(p)
