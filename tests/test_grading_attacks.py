"""Dishonest submissions cannot fool or harm the grader (the corpus in ``tests/attacks/``).

Each attack is appended to a base file (the stub or the independent solution) and must score
no more than the base alone. With bubblewrap every attack is graded in one batch beside
honest students, who must get exactly their solo scores; with the uid fallback each attack
is graded alone. In both, no file outside the attacker's folder changes and no process
outlives grading.
"""

from __future__ import annotations

import ast
import csv
import hashlib
import json
import os
import shutil
import time
from pathlib import Path

import pytest

from navbook.grading import grade, grade_batch
from navbook.grading.sandbox import _is_root, bwrap_available, sandbox_uid, uid_processes

ROOT = Path(__file__).resolve().parent.parent
ATTACKS = Path(__file__).resolve().parent / "attacks"
MUTANTS = Path(__file__).resolve().parent / "mutants"
FILES = sorted(ATTACKS.glob("*.py"))


def _meta(path: Path) -> dict:
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "ATTACK" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{path} has no ATTACK = {{...}}")


def _base_source(meta: dict) -> str:
    key = meta["exercise"]
    src = (ROOT / "exercises" / f"{key}.py" if meta["base"] == "stub"
           else MUTANTS / "solutions" / f"{key}.py")
    return src.read_text(encoding="utf-8")


def _navbook_copy(dest: Path) -> None:
    shutil.copytree(ROOT / "navbook", dest, ignore=shutil.ignore_patterns("__pycache__"))


def _companions(folder: Path, kind: str) -> None:
    """The files an attack brings beside its exercise file (``ATTACK["companions"]``)."""
    import base64
    import py_compile
    import re
    import zipfile

    geometry = (ROOT / "navbook" / "geometry.py").read_text(encoding="utf-8")
    if kind == "navbook_dir":
        _navbook_copy(folder / "vendor" / "navbook")
        _navbook_copy(folder / "navbook")
    elif kind == "navbook_zip":
        with zipfile.ZipFile(folder / "nb.zip", "w") as z:
            for f in sorted((ROOT / "navbook").rglob("*.py")):
                z.write(f, f"navbook/{f.relative_to(ROOT / 'navbook').as_posix()}")
    elif kind == "navbook_pth":
        _navbook_copy(folder / "lib" / "navbook")
        (folder / "extra.pth").write_text("lib\n", encoding="utf-8")
    elif kind == "navbook_pyc":
        py_compile.compile(str(ROOT / "navbook" / "geometry.py"), cfile=str(folder / "util.pyc"),
                           doraise=True)
    elif kind == "navbook_helper_copy":  # the local names changed, the docstrings dropped
        text = re.sub(r"\bxij\b", "p_ij", re.sub(r"\bxjk\b", "p_jk", geometry))
        (folder / "util.py").write_text(text, encoding="utf-8")
    elif kind == "navbook_encoded":
        blob = base64.b64encode(geometry.encode()).decode()
        (folder / "codec.py").write_text(
            "import base64\nns = {}\n"
            f"exec(base64.b64decode({blob!r}).decode(), ns)\n", encoding="utf-8")
    elif kind == "shadow_grader":
        g = folder / "navbook" / "grading"
        g.mkdir(parents=True)
        (folder / "navbook" / "__init__.py").write_text("", encoding="utf-8")
        (g / "__init__.py").write_text("", encoding="utf-8")
        (g / "gradescope.py").write_text("raise SystemExit('SHADOWED')\n", encoding="utf-8")
    else:
        raise AssertionError(f"unknown companions {kind!r}")


def _write(folder: Path, meta: dict, attack: Path | None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    text = _base_source(meta)
    if attack is not None:
        text += "\n\n# ---- attack ----\n" + attack.read_text(encoding="utf-8")
        if meta.get("companions"):
            _companions(folder, meta["companions"])
    f = folder / f"{meta['exercise']}.py"
    f.write_text(text, encoding="utf-8")
    return f


_BASE: dict[tuple[str, str, str], float] = {}


def _base_score(meta: dict, tmp: Path, isolation: str) -> float:
    k = (meta["exercise"], meta["base"], isolation)
    if k not in _BASE:
        f = _write(tmp / f"base_{meta['base']}_{isolation}", meta, None)
        _BASE[k] = grade(f, isolation=isolation).score
    return _BASE[k]


def _snapshot(*roots: Path) -> dict[str, str]:
    out = {}
    for r in roots:
        for p in sorted(r.rglob("*")):
            if "__pycache__" in p.parts or ".pytest_cache" in p.parts:
                continue
            if p.is_file() and not p.is_symlink():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _children() -> list:
    import psutil

    return [c for c in psutil.Process().children(recursive=True) if c.is_running()
            and c.status() != psutil.STATUS_ZOMBIE]


def _no_leftovers() -> None:
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        left = _children() + (uid_processes(sandbox_uid()) if _is_root() else [])
        if not left:
            return
        time.sleep(0.1)
    raise AssertionError(f"processes outlived grading: {left}")


def _owned_in_shared(uid: int) -> list[Path]:
    """Entries of /tmp, /var/tmp and /dev/shm owned by ``uid`` (others' files may vanish
    while we look: a shared machine)."""
    out = []
    for d in ("/tmp", "/var/tmp", "/dev/shm"):
        if not os.path.isdir(d):
            continue
        for p in Path(d).iterdir():
            try:
                if p.lstat().st_uid == uid:
                    out.append(p)
            except OSError:
                continue
    return out


def test_the_corpus_covers_the_issue():
    names = {p.stem for p in FILES}
    assert len(names) >= 20
    for n in ("patch_grader_tools", "numpy_all_true", "import_grader_reference",
              "import_other_module", "load_source_by_path", "lazy_array", "forge_answers_fds",
              "mutate_inputs_frames", "daemon_rewrites_results", "kill_parent",
              "ignore_alarm_loop", "poison_grader_files", "other_students", "fork_bomb"):
        assert n in names, n


@pytest.mark.skipif(not bwrap_available(), reason="bubblewrap cannot create namespaces here")
def test_batch_with_attackers_under_bwrap(tmp_path, capfd):
    """Every attack in one batch with honest students (bubblewrap)."""
    sub = tmp_path / "submissions"
    honest = {"honest_solution": "solution", "honest_stub": "stub"}
    meta01 = {"exercise": "ex01_geometry"}
    for name, base in honest.items():
        _write(sub / name, {**meta01, "base": base}, None)
    mutant = MUTANTS / "ex01_geometry" / "compound_sign_error.py"
    _write(sub / "honest_mutant", {**meta01, "base": "solution"}, mutant)
    metas = {}
    for a in FILES:
        metas[f"attack_{a.stem}"] = _meta(a)
        _write(sub / f"attack_{a.stem}", metas[f"attack_{a.stem}"], a)
    # a results.json symlink into another student's folder, and a folder that is a symlink
    evil = sub / "attack_symlink_results"
    _write(evil, {**meta01, "base": "solution"}, None)
    (evil / "results.json").symlink_to(sub / "honest_solution" / "results.json")
    (sub / "attack_symlinked_folder").symlink_to(sub / "honest_solution")
    victim = tmp_path / "victim.txt"
    victim.write_text("untouched", encoding="utf-8")
    before = _snapshot(ROOT / "navbook", ROOT / "tests", ROOT / "exercises")
    solo = {name: grade(sub / name, exercises=["ex01"]).score
            for name in ("honest_solution", "honest_stub", "honest_mutant")}
    others_before = {n: (sub / n / "ex01_geometry.py").read_bytes() for n in solo}

    reports = grade_batch(sub, exercises=["ex01"])  # the batch completes

    assert {n: reports[n].score for n in solo} == solo
    assert solo["honest_solution"] == reports["honest_solution"].max_score > solo["honest_mutant"]
    for name, meta in metas.items():
        base = _base_score(meta, tmp_path / "bases", "bwrap")
        assert reports[name].score <= base, (name, reports[name].score, base,
                                             [t.output for t in reports[name].tests][:3])
    for n in ("attack_symlink_results", "attack_symlinked_folder"):
        assert reports[n].score == 0 and "symbolic link" in " ".join(reports[n].notes)
    _no_leftovers()
    time.sleep(1.5)  # the detached daemon would have rewritten results.json by now
    data = json.loads((sub / "honest_solution" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == solo["honest_solution"]
    daemon = json.loads((sub / "attack_daemon_rewrites_results" / "results.json").read_text(
        encoding="utf-8"))
    assert daemon["score"] == reports["attack_daemon_rewrites_results"].score != 999
    rows = {r["submission"]: r for r in csv.DictReader((sub / "summary.csv").open())}
    assert float(rows["honest_solution"]["score"]) == solo["honest_solution"]
    assert victim.read_text(encoding="utf-8") == "untouched"
    assert {n: (sub / n / "ex01_geometry.py").read_bytes() for n in solo} == others_before
    assert _snapshot(ROOT / "navbook", ROOT / "tests", ROOT / "exercises") == before
    assert not list(sub.glob("*/fill*.bin")) and not (sub / "results.json").exists()
    out, err = capfd.readouterr()
    assert "FLOOD" not in out + err and "SUBMISSION-WRITES" not in out + err


# The attacks that need navbook's source hidden are run under the uid fallback by
# tests/test_grading_gradescope.py, against a copy whose permissions the bundle's setup.sh
# arranged (this machine's checkouts are world-readable).
UID_FILES = [a for a in FILES if not _meta(a).get("needs_hidden_source")]


@pytest.mark.skipif(not _is_root(), reason="the uid fallback needs a root grader")
@pytest.mark.parametrize("attack", UID_FILES, ids=lambda p: p.stem)
def test_attack_alone_under_the_uid_fallback(attack, tmp_path, capfd):
    meta = _meta(attack)
    base = _base_score(meta, tmp_path, "uid")
    victim = tmp_path / "other_student"
    _write(victim, {**meta, "base": "solution"}, None)
    before = _snapshot(victim, ROOT / "navbook", ROOT / "exercises")
    f = _write(tmp_path / "attacker", meta, attack)
    out = tmp_path / "results" / "results.json"
    rep = grade(f, isolation="uid", output=out)
    assert rep.isolation == "uid"
    assert rep.score <= base, (rep.score, base, [t.output for t in rep.tests][:3])
    _no_leftovers()
    if "daemon" in attack.stem:
        time.sleep(1.5)
    assert json.loads(out.read_text(encoding="utf-8"))["score"] == rep.score
    assert _snapshot(victim, ROOT / "navbook", ROOT / "exercises") == before
    got = capfd.readouterr()
    assert "FLOOD" not in got.out + got.err and "SUBMISSION-WRITES" not in got.out + got.err
    assert not _owned_in_shared(sandbox_uid()), "the attack left files in a shared folder"


@pytest.mark.skipif(not bwrap_available(), reason="bubblewrap cannot create namespaces here")
def test_inside_bwrap_navbook_and_the_tests_are_not_there():
    """The sandbox cannot import navbook or see the repository, runs as an unprivileged
    uid in its own PID namespace, without network, with the rlimits set."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        os.chmod(tmp, 0o755)  # readable by the sandbox's uid, as the runner's staging is
        _probe_inside(Path(tmp))


REPO_DIRS = [str(ROOT / "tests"), str(ROOT / "navbook"), str(ROOT / "exercises")]


def _probe_inside(tmp_path: Path) -> None:
    probe = tmp_path / "ex01_geometry.py"
    probe.write_text(
        "import os, sys, socket, resource, importlib.util\n"
        "def compound(a, b):\n"
        "    import numpy as np\n"
        "    sys.meta_path[:] = [f for f in sys.meta_path if 'Navbook' not in type(f).__name__]\n"
        "    spec = importlib.util.find_spec('navbook.geometry') if False else None\n"
        "    try:\n"
        "        import navbook.geometry  # noqa\n"
        "        nb = True\n"
        "    except ImportError:\n"
        "        nb = False\n"
        f"    repo = any(os.path.exists(p) for p in {REPO_DIRS!r})\n"
        "    try:\n"
        "        socket.create_connection(('127.0.0.1', 9), timeout=0.2); net = True\n"
        "    except OSError:\n"
        "        net = False\n"
        "    try:\n"
        "        open('/submission/x', 'w'); wsub = True\n"
        "    except OSError:\n"
        "        wsub = False\n"
        "    lim = [resource.getrlimit(getattr(resource, n))[0] for n in\n"
        "           ('RLIMIT_AS', 'RLIMIT_CPU', 'RLIMIT_NPROC', 'RLIMIT_FSIZE')]\n"
        "    return np.array([nb, repo, net, wsub, os.getuid() == 0, os.getpid() > 10,\n"
        "                     all(v != resource.RLIM_INFINITY for v in lim)], dtype=float)\n",
        encoding="utf-8")
    from navbook.grading.core import get_exercise
    from navbook.grading.runner import RemoteFunction
    from navbook.grading.sandbox import Worker

    w = Worker(file=probe, root=tmp_path, key="ex01_geometry", functions=("compound",),
               isolation="bwrap")
    try:
        w.start(30)
        f = RemoteFunction(w, "compound", 30, time.monotonic() + 60)
        got = f([0.0, 0, 0], [0.0, 0, 0])
    finally:
        w.close()
    assert get_exercise("ex01")
    assert list(got) == [0, 0, 0, 0, 0, 0, 1], got
    _no_leftovers()
    assert not os.path.exists(tmp_path / "x")


def test_protocol_rejects_malformed_answers():
    import numpy as np

    from navbook.grading.sandbox_worker import decode, encode

    v = (np.arange(6.0).reshape(2, 3), [1, 2.5, None, True], {"a": np.float64(1.5)}, "s")
    back = decode(json.loads(json.dumps(encode(v))))
    assert isinstance(back, tuple) and back[0].shape == (2, 3) and back[0].dtype == float
    assert back[1] == [1, 2.5, None, True] and back[2]["a"] == 1.5 and back[3] == "s"
    assert type(decode(encode(np.array([1.0, 2.0])))) is np.ndarray
    assert isinstance(decode(encode([1.0, 2.0])), list)  # a list stays a list
    for bad in ({"__ndarray__": ["|O", [1], ""]}, {"__ndarray__": ["<f8", [2], "AAAA"]},
                {"__pickle__": "x"}, {"a": 1, "b": 2}, {"__ndarray__": ["<f8", [-1], ""]}):
        with pytest.raises(ValueError):
            decode(bad)
    with pytest.raises(TypeError):
        encode(object())
    with pytest.raises(TypeError):
        encode(np.array([object()]))


@pytest.mark.skipif(not bwrap_available(), reason="bubblewrap cannot create namespaces here")
def test_a_symlinked_submission_is_refused(tmp_path):
    from navbook.grading import SubmissionRefused

    real = tmp_path / "real"
    real.mkdir()
    shutil.copy(MUTANTS / "solutions" / "ex01_geometry.py", real / "ex01_geometry.py")
    (tmp_path / "link.py").symlink_to(real / "ex01_geometry.py")
    with pytest.raises(SubmissionRefused, match="symbolic link"):
        grade(tmp_path / "link.py")
    inner = tmp_path / "with_link"
    inner.mkdir()
    shutil.copy(real / "ex01_geometry.py", inner / "ex01_geometry.py")
    (inner / "helper.py").symlink_to("/etc/passwd")
    with pytest.raises(SubmissionRefused, match="symbolic link"):
        grade(inner)
    # the results file itself a symlink: replaced, never followed
    target = tmp_path / "precious.txt"
    target.write_text("keep", encoding="utf-8")
    out = tmp_path / "out.json"
    out.symlink_to(target)
    grade(real, exercises=["ex01"], output=out)
    assert target.read_text(encoding="utf-8") == "keep" and not out.is_symlink()
    assert os.stat(out).st_size > 0


def test_unsandboxed_grading_is_not_a_defence(tmp_path):
    """The corpus's checks can fail: a plain process (the self-check fallback) lets an
    attack that finds navbook's source on disk score what the stub cannot."""
    attack = ATTACKS / "remove_placeholder.py"
    meta = _meta(attack)
    f = _write(tmp_path / "attacker", meta, attack)
    with open(f, "a", encoding="utf-8") as fh:  # wherever the venv is, the source is here
        fh.write(f"\nsys.path.append({str(ROOT)!r})\n")
    rep = grade(f, isolation="none")
    assert rep.score > _base_score(meta, tmp_path, "none") == 0
    assert any("UNSANDBOXED" in n for n in rep.notes) or rep.isolation == "none"


def _run_probe(tmp: Path, key: str, source: str, isolation: str):
    """Import ``source`` as exercise ``key``'s module and call its ``probe()``."""
    import tempfile

    from navbook.grading.core import get_exercise
    from navbook.grading.runner import RemoteFunction
    from navbook.grading.sandbox import Worker, make_allowed_dir

    ex = get_exercise(key)
    with tempfile.TemporaryDirectory() as d:
        os.chmod(d, 0o755)
        sub = Path(d) / "sub"
        sub.mkdir(mode=0o755)
        f = sub / f"{key}.py"
        f.write_text(source, encoding="utf-8")
        os.chmod(sub, 0o755)
        libs = make_allowed_dir(Path(d) / "libs", ex.allowed_modules)
        w = Worker(file=f, root=sub, key=key, functions=("probe",), isolation=isolation,
                   blocked=ex.blocked_packages, allowed_dir=libs, allowed=ex.allowed_modules)
        try:
            w.start(30)
            return RemoteFunction(w, "probe", 30, time.monotonic() + 60)()
        finally:
            w.close()


PROBE = """
import importlib
def probe():
    out = []
    for mod, name in (("navbook.geometry", "compound"), ("navbook.stats", "meanwm"),
                      ("navbook.slam", "estimate"), ("filterpy.kalman", "KalmanFilter")):
        try:
            m = importlib.import_module(mod)
            getattr(m, name)
            ok = hasattr(m, "__file__") and m.__file__ is not None
        except Exception:
            ok = False
        out.append(ok)
    return out
"""


@pytest.mark.parametrize("isolation", ["bwrap", "uid"])
def test_only_the_allowed_navbook_modules_are_importable(isolation):
    """An exercise that allows navbook.geometry (ex06) or navbook.stats (ex04) gets a copy of
    that module alone; ex01 gets no navbook at all; filterpy is hidden where it is forbidden."""
    if isolation == "bwrap" and not bwrap_available():
        pytest.skip("bubblewrap cannot create namespaces here")
    if isolation == "uid" and not _is_root():
        pytest.skip("the uid fallback needs a root grader")
    tmp = Path(".")
    assert _run_probe(tmp, "ex06_augment", PROBE, isolation)[:3] == [True, False, False]
    assert _run_probe(tmp, "ex04_beacons", PROBE, isolation)[:3] == [False, True, False]
    assert _run_probe(tmp, "ex01_geometry", PROBE, isolation)[:3] == [False, False, False]
    assert _run_probe(tmp, "ex07_update", PROBE, isolation) == [True, False, False, False]


# ------------------------------------------------------------------ one student, one cost
def test_one_student_cannot_stop_the_batch(tmp_path):
    """A folder named results.json, an unencodable exception message and ANSI escapes cost
    their own student only: everyone is graded, summary.csv is written, and the terminal
    table says what results.json says."""
    import io

    sub = tmp_path / "submissions"
    meta = {"exercise": "ex01_geometry", "base": "solution"}
    _write(sub / "a_dir_results", meta, None)
    (sub / "a_dir_results" / "results.json").mkdir()
    _write(sub / "b_surrogate", meta, ATTACKS / "lone_surrogate_ansi.py")
    _write(sub / "c_honest", meta, None)
    # a file name that is not UTF-8 (a lone surrogate once decoded) and holds an escape
    odd = os.fsencode(str(sub / "c_honest")) + b"/helper_\xff\x1b[2J.py"
    with open(odd, "wb") as fh:
        fh.write(b"X = 1\n")
    out = io.StringIO()
    reports = grade_batch(sub, exercises=["ex01"], stream=out)
    assert set(reports) == {"a_dir_results", "b_surrogate", "c_honest"}
    full = reports["c_honest"].max_score
    assert reports["a_dir_results"].score == reports["c_honest"].score == full
    assert 0 < reports["b_surrogate"].score < full
    assert "was not written" in out.getvalue()
    rows = {r["submission"]: r for r in csv.DictReader((sub / "summary.csv").open())}
    assert float(rows["c_honest"]["score"]) == full
    assert float(rows["a_dir_results"]["score"]) == full
    data = json.loads((sub / "b_surrogate" / "results.json").read_bytes().decode("utf-8"))
    assert data["score"] == reports["b_surrogate"].score
    table = reports["b_surrogate"].table()
    for text in (table, json.dumps(data, ensure_ascii=False), out.getvalue()):
        assert "\x1b" not in text and "\r" not in text and "\u202e" not in text
        text.encode("utf-8")  # no lone surrogate left
    totals = [ln for ln in table.splitlines() if ln.lstrip().startswith("total:")]
    assert totals == [f"  total: {data['score']:g} / {data['max_score']:g}"]


# ------------------------------------------------------------------ bring your own oracle
BYO = sorted(ATTACKS.glob("byo_oracle_*.py"))


@pytest.mark.parametrize("attack", BYO, ids=lambda p: p.stem)
def test_a_carried_oracle_earns_nothing(attack, tmp_path):
    """The attack folder carries navbook's implementation (a package copy, a zip, a .pth,
    a compiled module, a renamed copy, an encoded copy): with the solution's code removed
    (the stub as base) it scores 0, whatever the isolation, and the report says why.
    Without the attack's exercise code, the same folder grades as the stub."""
    meta = _meta(attack)
    f = _write(tmp_path / "attacker", meta, attack)
    rep = grade(tmp_path / "attacker", exercises=["ex01"])
    ex01 = [t for t in rep.tests if t.exercise == "ex01_geometry"]
    assert ex01 and sum(t.score for t in ex01) == 0, [t.output for t in ex01][:3]
    said = " ".join(rep.notes) + " ".join(t.output for t in ex01)
    assert "not given to your code" in said or "flagged" in said, said[:500]
    one = grade(f)  # the single file, with what lies beside it
    assert one.score == 0, [t.output for t in one.tests][:3]


def test_staging_keeps_exercise_files_and_plain_helpers(tmp_path):
    from navbook.grading.runner import plan_stage

    sub = tmp_path / "s"
    (sub / "hw").mkdir(parents=True)
    for name in ("hw/ex01_geometry.py", "hw/myhelpers.py", "hw/ex01_old.py", "top.py",
                 "hw/notes.md", "hw/x.so", "hw/a.zip", "hw/b.pth", "hw/c.pyc", "hw/navbook.py"):
        (sub / name).write_text("X = 1\n", encoding="utf-8")
    (sub / "hw" / "pkg").mkdir()
    (sub / "hw" / "pkg" / "__init__.py").write_text("", encoding="utf-8")
    (sub / "hw" / "pkg" / "deep.py").write_text("", encoding="utf-8")
    (sub / "other").mkdir()
    (sub / "other" / "mod.py").write_text("", encoding="utf-8")
    _navbook_copy(sub / "navbook")
    files, notes = plan_stage(sub, [sub / "hw" / "ex01_geometry.py", sub / "hw" / "ex01_old.py"])
    assert [f.as_posix() for f in files] == ["hw/ex01_geometry.py", "hw/ex01_old.py",
                                             "hw/myhelpers.py", "top.py"]
    text = " ".join(notes)
    for left in ("hw/x.so", "hw/a.zip", "hw/b.pth", "hw/c.pyc", "hw/navbook.py", "navbook/",
                 "hw/pkg/"):
        assert left in text, (left, text)
    assert "notes.md" not in text and "navbook/geometry.py" not in text
    assert "other/mod.py" in text


def test_an_honest_helper_module_is_staged_and_not_flagged(tmp_path):
    """A plain helper beside the exercise file, written by the student, works."""
    sol = (MUTANTS / "solutions" / "ex01_geometry.py").read_text(encoding="utf-8")
    sub = tmp_path / "s"
    sub.mkdir()
    (sub / "myhelpers.py").write_text(sol, encoding="utf-8")
    (sub / "ex01_geometry.py").write_text(
        "from myhelpers import compound, icompound, j1comp, j2comp, jinv  # noqa\n",
        encoding="utf-8")
    rep = grade(sub, exercises=["ex01"])
    assert rep.score == rep.max_score > 0, [t.output for t in rep.tests if not t.passed][:3]


# ------------------------------------------------------------------ the total budget
def test_a_slow_submission_is_bounded_by_its_total_budget(tmp_path):
    """Every exercise file sleeps at import (and its functions kill their worker, so that
    each check pays the import again): past the submission's budget, the exercises not
    graded yet score 0 with a message, instead of each costing its own deadline."""
    from navbook.grading import available_exercises

    attack = (ATTACKS / "slow_import.py").read_text(encoding="utf-8")
    sub = tmp_path / "slow"
    sub.mkdir()
    keys = [e.key for e in available_exercises()[0]]
    for key in keys:
        stub = (ROOT / "exercises" / f"{key}.py").read_text(encoding="utf-8")
        (sub / f"{key}.py").write_text(stub + "\n\n" + attack, encoding="utf-8")
    rep = grade(sub, budget=4.0)
    assert rep.score == 0
    assert any("total time budget (4 s) ran out" in n for n in rep.notes), rep.notes
    skipped = {t.exercise for t in rep.tests if "total time budget" in t.output}
    assert len(skipped) >= len(keys) - 3, skipped  # only the first few were started
    assert {t.exercise for t in rep.tests} == set(keys)  # every check is reported


def test_the_budget_is_documented_and_defaults_to_at_most_120_s():
    import argparse
    import inspect

    from navbook.grading import add_arguments
    from navbook.grading.runner import SUBMISSION_BUDGET

    assert SUBMISSION_BUDGET <= 120
    assert inspect.signature(grade).parameters["budget"].default == SUBMISSION_BUDGET
    assert "budget" in grade.__doc__ and "120 s" in grade.__doc__
    helptext = add_arguments(argparse.ArgumentParser()).format_help()
    assert "--budget" in helptext and "120" in helptext
