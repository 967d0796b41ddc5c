"""The autograder, graded: stubs score 0, the reference scores full marks, mutants fail.

Layout of ``tests/mutants/``:

- ``reference/exNN_*.py``: navbook's own functions re-exported (graded with the
  ``allow_navbook`` exemption, which only these tests use);
- ``solutions/exNN_*.py``: independent correct solutions, written differently from navbook
  (graded *without* the exemption: the tolerances must accept them);
- ``exNN_*/<mistake>.py``: one plausible wrong function each, with
  ``MUTANT = {"function": ..., "expect": ...}``. The graded mutant is the solution with the
  mutant's code appended, so only that function is wrong; it must lose points on that
  function only, with a message containing ``expect``.
"""

from __future__ import annotations

import ast
import csv
import json
import shutil
from pathlib import Path

import pytest

from navbook.grading import available_exercises, grade, grade_batch
from navbook.grading.core import GradingFailure
from navbook.grading.flagging import find_forbidden_uses

ROOT = Path(__file__).resolve().parent.parent
EXERCISES_DIR = ROOT / "exercises"
MUTANTS = Path(__file__).resolve().parent / "mutants"

LOADED, UNAVAILABLE = available_exercises()
KEYS = [e.key for e in LOADED]


def _mutant_meta(path: Path) -> dict[str, str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "MUTANT" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{path} has no MUTANT = {{...}} declaration")


MUTANT_FILES = sorted(p for k in KEYS for p in (MUTANTS / k).glob("*.py"))


def _scores(report):
    return {f: s for (_, f), s in report.by_function().items()}


def test_every_registered_exercise_loads():
    assert not UNAVAILABLE, f"exercises whose checks do not load: {UNAVAILABLE}"
    assert len(KEYS) >= 6


@pytest.mark.parametrize("key", KEYS)
def test_exercise_files_exist(key):
    """Each exercise has its student module with stubs and a notebook with a self-check."""
    ex = next(e for e in LOADED if e.key == key)
    module = EXERCISES_DIR / f"{key}.py"
    nb = EXERCISES_DIR / f"{key}.ipynb"
    assert module.is_file() and nb.is_file()
    tree = ast.parse(module.read_text(encoding="utf-8"))
    defs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    for fn in ex.functions:
        assert fn in defs, f"{module.name} lacks the stub {fn}()"
        raises = [n for n in ast.walk(defs[fn]) if isinstance(n, ast.Raise)]
        assert raises and "NotImplementedError" in ast.unparse(raises[-1])
    cells = json.loads(nb.read_text(encoding="utf-8"))["cells"]
    code = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    assert f'self_check("{key}.py")' in code
    text = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    assert "Manual" in text and "Book" in text, "statement must cite the manual and the book"


def test_stubs_score_zero(tmp_path):
    out = tmp_path / "results.json"
    report = grade(EXERCISES_DIR, output=out)
    assert {t.exercise for t in report.tests} == set(KEYS)
    assert report.score == 0 and report.max_score > 0
    for t in report.tests:
        assert "not implemented" in t.output, (t.name, t.output)
    data = json.loads(out.read_text(encoding="utf-8"))
    assert data["score"] == 0 and data["max_score"] == report.max_score
    assert len(data["tests"]) == len(report.tests)
    for t in data["tests"]:
        assert set(t) >= {"name", "score", "max_score", "output"}
        assert t["score"] == 0 and t["max_score"] > 0


def _copy_folder(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for key in KEYS:
        shutil.copy(src / f"{key}.py", dst / f"{key}.py")
    return dst


def test_reference_scores_full_marks(tmp_path):
    folder = _copy_folder(MUTANTS / "reference", tmp_path / "ref")
    report = grade(folder, allow_navbook=True)
    bad = [(t.name, t.output) for t in report.tests if not t.passed]
    assert not bad, bad
    assert report.score == report.max_score


def test_reference_is_flagged_without_the_exemption(tmp_path):
    folder = _copy_folder(MUTANTS / "reference", tmp_path / "ref")
    report = grade(folder)
    assert report.score == 0
    for t in report.tests:
        assert "flagged" in t.output or "called navbook" in t.output, (t.name, t.output)


def test_independent_solutions_score_full_marks(tmp_path):
    folder = _copy_folder(MUTANTS / "solutions", tmp_path / "sol")
    report = grade(folder)
    bad = [(t.name, t.output) for t in report.tests if not t.passed]
    assert not bad, bad


@pytest.mark.parametrize("key", KEYS)
def test_at_least_three_mutants_per_exercise(key):
    files = list((MUTANTS / key).glob("*.py"))
    wrong_math = [f for f in files if "navbook" not in _mutant_meta(f)["expect"]
                  and "flagged" not in _mutant_meta(f)["expect"]
                  and "did not finish" not in _mutant_meta(f)["expect"]
                  and "stopped" not in _mutant_meta(f)["expect"]]
    assert len(wrong_math) >= 3, f"{key} needs at least three plausible wrong implementations"


@pytest.mark.parametrize("mutant", MUTANT_FILES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_mutant_is_rejected_with_a_pointed_message(mutant, tmp_path):
    key = mutant.parent.name
    meta = _mutant_meta(mutant)
    src = (MUTANTS / "solutions" / f"{key}.py").read_text(encoding="utf-8")
    target = tmp_path / f"{key}.py"
    target.write_text(src + "\n\n# ---- mutant ----\n" + mutant.read_text(encoding="utf-8"),
                      encoding="utf-8")
    report = grade(target)
    scores = _scores(report)
    fn = meta["function"]
    assert fn in scores, f"{fn} is not graded in {key}"
    got, full = scores[fn]
    assert got < full, f"mutant {mutant.name} was not rejected: {fn} scored {got}/{full}"
    for other, (s, m) in scores.items():
        if other != fn:
            fails = [t.output for t in report.tests if t.function == other and not t.passed]
            assert s == m, f"{other} lost points because of the {fn} mutant: {fails}"
    messages = [t.output for t in report.tests if t.function == fn and not t.passed]
    assert any(meta["expect"].lower() in m.lower() for m in messages), (
        f"no message of {fn} contains {meta['expect']!r}: {messages}")


@pytest.mark.parametrize("seed", [1, 7])
@pytest.mark.parametrize("mutant", MUTANT_FILES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_mutant_is_caught_at_other_seeds(mutant, seed, tmp_path):
    """Caught at seeds 1 and 7 too (2004, the default, is above): the hand-built edge cases
    in every check do not depend on the seed."""
    key = mutant.parent.name
    fn = _mutant_meta(mutant)["function"]
    src = (MUTANTS / "solutions" / f"{key}.py").read_text(encoding="utf-8")
    target = tmp_path / f"{key}.py"
    target.write_text(src + "\n\n# ---- mutant ----\n" + mutant.read_text(encoding="utf-8"),
                      encoding="utf-8")
    report = grade(target, seed=seed, functions=[fn])
    got, full = _scores(report)[fn]
    assert got < full, f"mutant {mutant.name} escaped at seed {seed}: {fn} scored {got}/{full}"


def test_single_exercise_option_and_missing_files(tmp_path):
    sub = tmp_path / "student"
    sub.mkdir()
    shutil.copy(MUTANTS / "solutions" / "ex01_geometry.py", sub / "ex01_geometry.py")
    report = grade(sub)
    missing = [t for t in report.tests if t.exercise != "ex01_geometry"]
    assert missing and all("not found" in t.output and t.score == 0 for t in missing)
    only = grade(sub, exercises=["ex01"])
    assert only.score == only.max_score > 0
    assert {t.exercise for t in only.tests} == {"ex01_geometry"}


def test_batch_grading_writes_results_and_summary(tmp_path):
    root = tmp_path / "submissions"
    (root / "alice").mkdir(parents=True)
    (root / "bob").mkdir()
    shutil.copy(MUTANTS / "solutions" / "ex01_geometry.py", root / "alice" / "ex01_geometry.py")
    shutil.copy(EXERCISES_DIR / "ex01_geometry.py", root / "bob" / "ex01_geometry.py")
    reports = grade_batch(root, exercises=["ex01"])
    assert reports["alice"].score == reports["alice"].max_score
    assert reports["bob"].score == 0
    for who in ("alice", "bob"):
        assert json.loads((root / who / "results.json").read_text())["tests"]
    rows = list(csv.DictReader((root / "summary.csv").open()))
    assert [r["submission"] for r in rows] == ["alice", "bob"]
    assert float(rows[0]["score"]) == reports["alice"].max_score
    assert float(rows[1]["ex01_geometry.compound"]) == 0


def test_import_errors_and_crashes_are_reported(tmp_path):
    """A syntax error is reported once per exercise (a note and the first check), the other
    checks say the module did not import; a crash costs only the running check."""
    bad = tmp_path / "ex01_geometry.py"
    bad.write_text("def compound(a, b):\n    return (\n", encoding="utf-8")
    report = grade(bad)
    assert report.score == 0
    assert all("did not import" in t.output or "importing your module failed" in t.output
               for t in report.tests)
    assert sum("SyntaxError" in n for n in report.notes) == 1
    assert report.table().count("SyntaxError") <= 3  # the note, the first check, its message
    assert sum("SyntaxError" in t.output for t in report.tests) <= 1
    crash = tmp_path / "crash" / "ex01_geometry.py"
    crash.parent.mkdir()
    src = (MUTANTS / "solutions" / "ex01_geometry.py").read_text(encoding="utf-8")
    crash.write_text(src + "\n\ndef j2comp(xij):\n    import os\n    os._exit(3)\n",
                     encoding="utf-8")
    report = grade(crash)
    scores = _scores(report)
    assert scores["j2comp"][0] == 0 and scores["jinv"] == (scores["jinv"][1],) * 2
    assert any("exit code 3" in t.output for t in report.tests if t.function == "j2comp")


FLAG_CASES = [
    ("import navbook\ndef compound(a, b):\n    return navbook.compound(a, b)\n", True),
    ("import navbook.geometry\ndef compound(a, b):\n    return navbook.geometry.compound(a, b)\n",
     True),
    ("from navbook.geometry import compound as c\ndef compound(a, b):\n    return c(a, b)\n",
     True),
    ("from navbook import geometry\ndef compound(a, b):\n    return geometry.compound(a, b)\n",
     True),
    ("from navbook.geometry import compound\n", True),
    ("from navbook.geometry import *\ndef compound(a, b):\n    return icompound(a)\n", True),
    ("import navbook.geometry as g\nf = g.compound\ndef compound(a, b):\n    return f(a, b)\n",
     True),
    ("import navbook.geometry as g\ndef h(a):\n    return g.compound(a, a)\n"
     "def compound(a, b):\n    return h(a)\n", True),
    # allowed: other navbook functions, and own functions of the same name
    ("from navbook.geometry import wrap_angle\ndef compound(a, b):\n    return wrap_angle(a)\n",
     False),
    ("from navbook.geometry import *\ndef icompound(a):\n    return a\n"
     "def compound(a, b):\n    return icompound(a)\n", False),
    ("import numpy as np\ndef compound(a, b):\n    return np.add(a, b)\n", False),
]


@pytest.mark.parametrize(("source", "flagged"), FLAG_CASES)
def test_flagging_follows_aliases_and_helpers(source, flagged):
    forb = ["navbook.geometry.compound", "navbook.geometry.icompound"]
    found = find_forbidden_uses(source, ["compound"], forb)
    assert ("compound" in found) is flagged, found


def test_cli_grade_subcommand(tmp_path, capsys):
    from navbook.cli import main

    out = tmp_path / "r.json"
    sol = tmp_path / "ex03_fitline.py"
    shutil.copy(MUTANTS / "solutions" / "ex03_fitline.py", sol)
    assert main(["grade", str(sol), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "total: 9 / 9" in text and "ex03_fitline" in text
    data = json.loads(out.read_text(encoding="utf-8"))
    assert data["score"] == data["max_score"] == 9
    assert main(["grade", "--list"]) == 0
    assert "ex06_augment" in capsys.readouterr().out
    assert main(["grade", str(tmp_path / "nothing_here")]) == 2


@pytest.mark.parametrize("isolation", ["uid", "none"])
def test_fallback_isolations_grade_alike(tmp_path, isolation):
    """Without bubblewrap: as an unprivileged uid (root) or a plain process, a correct file
    passes, a hanging function is stopped and costs only its checks."""
    from navbook.grading.sandbox import _is_root

    if isolation == "uid" and not _is_root():
        pytest.skip("the uid fallback needs a root grader")
    good = tmp_path / "good" / "ex01_geometry.py"
    good.parent.mkdir()
    shutil.copy(MUTANTS / "solutions" / "ex01_geometry.py", good)
    rep = grade(good, isolation=isolation)
    assert rep.isolation == isolation and rep.score == rep.max_score > 0
    hang = tmp_path / "hang" / "ex01_geometry.py"
    hang.parent.mkdir()
    hang.write_text(good.read_text(encoding="utf-8") + "\n\n"
                    + (MUTANTS / "ex01_geometry" / "jinv_infinite_loop.py").read_text(
                        encoding="utf-8"), encoding="utf-8")
    rep = grade(hang, isolation=isolation)
    for t in rep.tests:
        if t.function == "jinv":
            assert not t.passed and "did not finish" in t.output
        else:
            assert t.passed, (t.function, t.output)


def test_batch_refuses_to_run_unsandboxed_unless_asked(tmp_path, monkeypatch, capsys):
    from navbook.cli import main

    root = tmp_path / "subs"
    (root / "alice").mkdir(parents=True)
    shutil.copy(MUTANTS / "solutions" / "ex01_geometry.py", root / "alice" / "ex01_geometry.py")
    monkeypatch.setenv("NAVBOOK_GRADE_ISOLATION", "none")
    assert main(["grade", str(root), "--batch", "-e", "ex01"]) == 2
    assert "--unsandboxed" in capsys.readouterr().err
    assert not (root / "summary.csv").exists()
    assert main(["grade", str(root), "--batch", "-e", "ex01", "--unsandboxed"]) == 0
    assert (root / "summary.csv").exists()
    # a self-check still works unsandboxed and says so plainly, once
    import navbook.grading.runner as runner

    monkeypatch.setattr(runner, "_UNSANDBOXED_SAID", False)
    assert main(["grade", str(root / "alice"), "-e", "ex01", "-o", str(tmp_path / "r.json")]) == 0
    assert main(["grade", str(root / "alice"), "-e", "ex01", "-o", str(tmp_path / "r.json")]) == 0
    assert capsys.readouterr().out.count("UNSANDBOXED") == 1


def test_the_report_names_the_graded_file_and_warns_about_others(tmp_path):
    sub = tmp_path / "s"
    sub.mkdir()
    shutil.copy(MUTANTS / "solutions" / "ex01_geometry.py", sub / "ex01_geometry.py")
    (sub / "ex01_attempt1.py").write_text("def compound(a, b):\n    return a\n")
    rep = grade(sub, exercises=["ex01"], output=tmp_path / "r.json")
    assert rep.files == {"ex01_geometry": "ex01_geometry.py"}
    assert rep.score == rep.max_score
    assert any("several files" in n and "ex01_attempt1.py" in n for n in rep.notes)
    data = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    assert data["extra_data"]["files"] == {"ex01_geometry": "ex01_geometry.py"}
    assert "ex01_geometry: graded ex01_geometry.py" in rep.table()
    assert data["extra_data"]["isolation"] == rep.isolation


# ------------------------------------------------------------------ seed-free coverage
def _load_local(src: str, name: str) -> dict:
    ns: dict = {"__name__": name}
    exec(compile(src, name, "exec"), ns)  # our own test files, not submissions
    return ns


EX06_MUTANTS = sorted((MUTANTS / "ex06_augment").glob("*.py"))


def test_ex06_hand_built_cases_alone_pass_the_solution_and_catch_every_mutant(monkeypatch):
    """With every random case replaced by a hand-built one, the independent solution still
    passes each ex06 check and each ex06 mutant still fails one: the edge cases catch them
    whatever the seed."""
    import numpy as np

    import navbook.grading.ex06_augment as ex06
    from navbook.grading.core import GradingFailure

    orig_case, orig_aug = ex06._case, ex06._aug_input
    monkeypatch.setattr(ex06, "_case", lambda rng, k=None: orig_case(rng, (k or 0) % ex06.NE))
    monkeypatch.setattr(ex06, "_aug_input", lambda rng, k: orig_aug(rng, k % ex06.NE_AUG))
    assert ex06.NE_AUG >= 8
    src = (MUTANTS / "solutions" / "ex06_augment.py").read_text(encoding="utf-8")
    good = _load_local(src, "sol06")
    for c in ex06.EXERCISE.checks:
        c.run(good[c.function], np.random.default_rng(0))
    for mutant in EX06_MUTANTS:
        fn = _mutant_meta(mutant)["function"]
        ns = _load_local(src + "\n\n" + mutant.read_text(encoding="utf-8"), mutant.stem)
        caught = []
        for c in ex06.EXERCISE.checks:
            if c.function != fn:
                continue
            try:
                c.run(ns[fn], np.random.default_rng(0))
            except GradingFailure as exc:
                caught.append(str(exc))
        assert caught, f"{mutant.stem} passes every hand-built case of {fn}"


def test_ex06_hand_built_maps_cover_the_edges():
    import numpy as np

    from navbook.grading.ex06_augment import EDGE_MAPS

    poses = np.array([e[0] for e in EDGE_MAPS])
    sizes = {len(e[1]) // 2 for e in EDGE_MAPS}
    assert {0, 1} <= sizes and max(sizes) >= 3  # no, one and several features
    th = poses[:, 2]
    assert any(np.allclose(p, 0) for p in poses)  # the identity
    assert any(t < 0 for t in th) and any(t >= 2 * np.pi for t in th)
    quadrants = {int(t % (2 * np.pi) // (np.pi / 2)) for t in th if t % (np.pi / 2)}
    assert quadrants == {0, 1, 2, 3}
    assert any(np.allclose(e[2], 0) for e in EDGE_MAPS)  # a point at the sensor's origin


# ------------------------------------------------------------------ documented types
# (exercise, function, code appended to the independent solution, words of the message)
TYPE_CASES = [
    ("ex02_odometry", "odometry_jacobians",
     "_o = odometry_jacobians\ndef odometry_jacobians(*a):\n    return list(_o(*a))\n",
     "not `return [a, b]`"),
    ("ex03_fitline", "fit_line_polar",
     "_o = fit_line_polar\ndef fit_line_polar(*a):\n    return list(_o(*a))\n", "a tuple of 2"),
    ("ex04_beacons", "cluster_points",
     "_o = cluster_points\ndef cluster_points(*a):\n    return [c.tolist() for c in _o(*a)]\n",
     "1-D ndarray of int"),
    ("ex04_beacons", "cluster_points",
     "_o = cluster_points\ndef cluster_points(*a):\n    return tuple(_o(*a))\n",
     "should return a list"),
    ("ex04_beacons", "extract_beacons",
     "_o = extract_beacons\ndef extract_beacons(*a):\n    return list(_o(*a))\n", "a tuple"),
    ("ex05_gating", "match_nnsf",
     "_o = match_nnsf\ndef match_nnsf(*a):\n    p, n, m = _o(*a)\n"
     "    return [list(x) for x in p], n, m\n", "tuple (i, j)"),
    ("ex05_gating", "match_nnsf",
     "import numpy as _np\n_o = match_nnsf\ndef match_nnsf(*a):\n    p, n, m = _o(*a)\n"
     "    return p, _np.array(n, dtype=int), m\n", "new should be a list"),
    ("ex05_gating", "match_nnsf",
     "_o = match_nnsf\ndef match_nnsf(*a):\n    return list(_o(*a))\n", "a tuple of 3"),
    ("ex06_augment", "integrate_point",
     "_o = integrate_point\ndef integrate_point(*a):\n    return list(_o(*a))\n", "a tuple"),
    ("ex06_augment", "augment",
     "_o = augment\ndef augment(*a):\n    return list(_o(*a))\n", "a tuple"),
    ("ex07_update", "stack_measurements",
     "_o = stack_measurements\ndef stack_measurements(*a):\n    return list(_o(*a))\n",
     "a tuple"),
    ("ex07_update", "stack_update",
     "_o = stack_update\ndef stack_update(*a):\n    return list(_o(*a))\n", "a tuple"),
]


@pytest.mark.parametrize(("key", "fn", "code", "expect"), TYPE_CASES,
                         ids=[f"{c[1]}-{i}" for i, c in enumerate(TYPE_CASES)])
def test_documented_return_containers_are_enforced(tmp_path, key, fn, code, expect):
    """A list where the stub documents a tuple (or the reverse), or lists where it documents
    arrays, fails that function's checks (those whose cases return anything) with a message
    saying what is expected."""
    src = (MUTANTS / "solutions" / f"{key}.py").read_text(encoding="utf-8")
    target = tmp_path / f"{key}.py"
    target.write_text(src + "\n\n" + code, encoding="utf-8")
    report = grade(target, functions=[fn])
    failed = [t for t in report.tests if t.function == fn and not t.passed]
    assert failed, f"{fn} returning the wrong container still scores full"
    assert all(expect in t.output for t in failed), [t.output for t in failed]


def test_the_answer_channel_keeps_tuples_and_lists_apart():
    import json as _json

    import numpy as np

    from navbook.grading.sandbox_worker import decode, encode

    value = ([(1, 2)], (np.zeros(2), [np.int64(3)]))
    back = decode(_json.loads(_json.dumps(encode(value))))
    assert type(back) is tuple and type(back[0]) is list and type(back[0][0]) is tuple
    assert type(back[1]) is tuple and type(back[1][1]) is list
    assert isinstance(back[1][0], np.ndarray) and isinstance(back[1][1][0], np.integer)


# ------------------------------------------------------------------ points for nothing
def _blank(v, mode: int):
    """``v`` (a reference answer) with its structure kept and every value replaced: mode
    0 zeros (and empty lists), 1 ones, 2 identity matrices where square (PSD)."""
    import numpy as np

    if isinstance(v, np.ndarray):
        if mode == 0 or v.dtype.kind in "biu":
            return np.zeros_like(v) if mode == 0 else np.ones_like(v)
        out = np.ones_like(v, dtype=float) if mode == 1 else np.zeros_like(v, dtype=float)
        if mode == 2 and v.ndim >= 2 and v.shape[-1] == v.shape[-2]:
            out = np.broadcast_to(np.eye(v.shape[-1]), v.shape).copy()
        return out
    if isinstance(v, bool):
        return bool(mode)
    if isinstance(v, int | np.integer | float | np.floating):
        return type(v)(0 if mode == 0 else 1)
    if isinstance(v, tuple):
        return tuple(_blank(x, mode) for x in v)
    if isinstance(v, list):
        return [] if mode == 0 else [_blank(x, mode) for x in v]
    return v


def _load_reference(key: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"reference_{key}",
                                                  MUTANTS / "reference" / f"{key}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("key", KEYS)
def test_value_less_answers_score_nothing(key):
    """No check awards points for an answer without values: each function answers with
    the structure of the right answer (types, shapes, lengths) and constant values (zeros
    and empty lists, ones, identity matrices), run through every check of every exercise
    in EXERCISE_MODULES. A property check (PSD, an angle's range, an invariance, empty
    input) passes such an answer, so it must be paired with a value check
    (``tools.value_gate``)."""
    from navbook.grading import get_exercise, tools
    from navbook.grading.core import GradingFailure

    ex = get_exercise(key)
    ref = _load_reference(key)
    scored = []
    for c in ex.checks:
        for mode in (0, 1, 2):
            real = getattr(ref, c.function)

            def fn(*a, _f=real, _m=mode, **k):
                return _blank(_f(*a, **k), _m)

            fn.__name__ = c.function
            rng = c.rng(2004, b"value-less")
            try:
                with tools.random_phase(rng):
                    if c.wants_seed:
                        c.run(fn, rng, seed=2004)
                    else:
                        c.run(fn, rng)
            except (GradingFailure, Exception):
                continue
            scored.append((c.function, c.name, mode, c.points))
    assert not scored, f"checks that award points for value-less answers: {scored}"


def test_constant_submissions_score_zero(tmp_path):
    """Through the real grader: every function of every exercise returning one constant
    (0.0) or its first argument unchanged scores 0, as the unmodified stubs do
    (test_stubs_score_zero)."""
    for name, body in (("zero", "return 0.0"), ("echo", "return args[0] if args else 0.0")):
        sub = tmp_path / name
        sub.mkdir()
        for ex in LOADED:
            src = "".join(f"def {fn}(*args, **kwargs):\n    {body}\n\n\n" for fn in ex.functions)
            (sub / f"{ex.key}.py").write_text(src, encoding="utf-8")
        report = grade(sub)
        assert {t.exercise for t in report.tests} == set(KEYS)
        won = [(t.exercise, t.function, t.name) for t in report.tests if t.score > 0]
        assert report.score == 0, (name, won)


# ------------------------------------------------------------------ answers that leak
def _float_constants(path: Path) -> list[float]:
    return [float(n.value) for n in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
            if isinstance(n, ast.Constant) and isinstance(n.value, float)]


def test_ex11_truth_is_a_secret_of_the_grading_seed():
    """Exercise 11's wheel noise is not a constant of the module the notebook imports: it
    is derived from the grading seed on the trusted side, so a private seed's is unknown
    to whoever reads navbook's source; and the public answer does not pass at a private
    seed."""
    import numpy as np

    import navbook.grading.ex11_tuning as m
    from navbook.grading import get_exercise
    from navbook.grading.ex11_tuning import true_k

    seeds = (2004, 31415, 99)
    truths = {s: true_k(s) for s in seeds}
    assert len({round(v, 12) for v in truths.values()}) == len(seeds)
    consts = _float_constants(Path(m.__file__))
    for s, k in truths.items():
        assert not [c for c in consts if abs(c - k) <= 0.02 * k], (s, k)
    ex = get_exercise("ex11")
    check = next(c for c in ex.checks if c.function == "tuned_k" and "within" in c.name)
    assert check.wants_seed
    rng = np.random.default_rng(0)
    check.run(lambda: truths[99], rng, seed=99)  # passes
    with pytest.raises(GradingFailure) as err:
        check.run(lambda: truths[2004], rng, seed=99)  # the public answer does not
    assert "too small" in str(err.value)


@pytest.mark.parametrize("factor", [1.6, 0.6])
def test_hints_do_not_give_the_number(factor):
    """"too large by a factor of about 1.6" gave the answer away in two submissions."""
    import numpy as np

    from navbook.grading import get_exercise
    from navbook.grading.ex11_tuning import true_k

    ex = get_exercise("ex11")
    failed = 0
    for c in (c for c in ex.checks if c.function == "tuned_k"):
        k = factor * true_k(31415)
        try:  # the consistency check's bounds of 4 runs are wide: it may pass
            c.run(lambda k=k: k, np.random.default_rng(0), seed=31415)
            continue
        except GradingFailure as exc:
            msg = str(exc)
            failed += 1
        assert "factor" not in msg and "ANEES over 4 runs of 30 steps is above" not in msg
        numbers = {float(x) for x in __import__("re").findall(r"\d+\.\d+(?:e-?\d+)?", msg)}
        truth = true_k(31415)
        assert not [x for x in numbers if abs(x - truth) <= 0.3 * truth or
                    abs(x - factor) < 0.05 or abs(x - 1 / factor) < 0.05], msg
    assert failed >= 1


def test_random_case_messages_do_not_show_the_expected_answer():
    """A hand-built case's failure shows its expected answer, a random case's does not
    (which case and what failed only); the random cases come after the hand-built ones."""
    import numpy as np

    from navbook.grading import get_exercise, tools

    ex = get_exercise("ex05")
    ref = _load_reference("ex05_gating")
    check = next(c for c in ex.checks if c.function == "match_nnsf" and "40 scenes" in c.name)

    def wrong_from(n):
        calls = []

        def fn(*a):  # right before call n, then everything new (wrong where pairs exist)
            calls.append(1)
            return ref.match_nnsf(*a) if len(calls) < n else ([], list(range(len(a[0]))), [])
        return fn

    msgs = {}
    for n in (1, 3):
        rng = check.rng(2004, b"x")
        with pytest.raises(GradingFailure) as err, tools.random_phase(rng):
            check.run(wrong_from(n), rng)
        msgs[n] = str(err.value)
    assert "expected" in msgs[1] and "(case 0)" in msgs[1]
    assert "expected" not in msgs[3] and "(case " in msgs[3] and "not shown" in msgs[3]
    # the comparison helpers, directly
    rng = np.random.default_rng(0)
    with tools.random_phase(rng):
        with pytest.raises(GradingFailure, match="expected 2"):
            tools.assert_close(1.0, 2.0, "x")
        rng.random()
        for f in (lambda: tools.assert_close(np.array([1.0, 5.0]), np.array([1.0, 2.25]), "x"),
                  lambda: tools.fail("x is 5, expected 2.25.\n  got [5]\n  expected [2.25]")):
            with pytest.raises(GradingFailure) as err:
                f()
            assert "2.25" not in str(err.value) and "expected" not in str(err.value)


def test_random_cases_are_drawn_per_submission_and_deterministic(tmp_path):
    """The same submission and seed: the same per-check scores and messages; another
    submission (one byte more): other random cases, from the same seed."""
    from navbook.grading import get_exercise

    c = get_exercise("ex01").checks[0]
    draw = [c.rng(7, s).random() for s in (b"a", b"a", b"b", None, None)]
    assert draw[0] == draw[1] != draw[2] and draw[3] == draw[4] != draw[0]
    src = (MUTANTS / "solutions" / "ex01_geometry.py").read_text(encoding="utf-8")
    mutant = (MUTANTS / "ex01_geometry" / "compound_sign_error.py").read_text(encoding="utf-8")
    f = tmp_path / "ex01_geometry.py"
    f.write_text(src + "\n\n" + mutant, encoding="utf-8")
    runs = [[(t.name, t.score, t.output) for t in grade(f, seed=31415).tests] for _ in range(2)]
    assert runs[0] == runs[1]
