"""The Gradescope bundle: run_autograder against a temporary root laid out like Gradescope's."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from navbook.cli import main

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = Path(__file__).resolve().parent / "mutants"


def _layout(tmp: Path, bundle: Path, submission: Path) -> Path:
    root = tmp / "autograder"
    (root / "source").mkdir(parents=True)
    (root / "results").mkdir()
    with zipfile.ZipFile(bundle) as z:
        z.extractall(root / "source")
    shutil.copytree(submission, root / "submission")
    return root


def _run(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "NAVBOOK_AUTOGRADER_ROOT": str(root),
           "NAVBOOK_AUTOGRADER_PYTHON": sys.executable}
    return subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env,
                          capture_output=True, text=True, timeout=600)


def test_bundle_contents_and_a_private_seed(tmp_path, capsys):
    a, b = tmp_path / "a.zip", tmp_path / "b.zip"
    assert main(["grade", "--gradescope", str(a), "-e", "ex01"]) == 0
    assert main(["grade", "--gradescope", str(b), "-e", "ex01"]) == 0
    assert "bundle written" in capsys.readouterr().out
    with zipfile.ZipFile(a) as za, zipfile.ZipFile(b) as zb:
        names = set(za.namelist())
        assert {"setup.sh", "run_autograder", "navbook_grading.json",
                "navbook-src/pyproject.toml", "navbook-src/navbook/grading/runner.py"} <= names
        assert not any(n.startswith("navbook-src/tests") or "mutants" in n for n in names)
        setup = za.read("setup.sh").decode()
        assert "bubblewrap" in setup and "pip install" in setup and "go-rwx" in setup
        for script in ("setup.sh", "run_autograder"):  # valid bash, at least
            (tmp_path / script).write_bytes(za.read(script))
            assert subprocess.run(["bash", "-n", str(tmp_path / script)]).returncode == 0
        assert (za.getinfo("run_autograder").external_attr >> 16) & 0o111
        ca = json.loads(za.read("navbook_grading.json"))
        cb = json.loads(zb.read("navbook_grading.json"))
    assert ca["exercises"] == ["ex01_geometry"] and ca["seed"] != cb["seed"]
    assert ca["seed"] != 2004


def test_run_autograder_grades_the_submission(tmp_path):
    bundle = tmp_path / "autograder.zip"
    assert main(["grade", "--gradescope", str(bundle), "-e", "ex01", "-e", "ex03"]) == 0
    sub = tmp_path / "good"
    sub.mkdir()
    for k in ("ex01_geometry", "ex03_fitline"):
        shutil.copy(MUTANTS / "solutions" / f"{k}.py", sub / f"{k}.py")
    (sub / "ex01_attempt1.py").write_text("def compound(a, b):\n    return a\n")
    root = _layout(tmp_path / "g1", bundle, sub)
    r = _run(root)
    assert r.returncode == 0, r.stderr
    data = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == data["max_score"] == 21
    assert "ex01_geometry: graded ex01_geometry.py" in data["output"]
    assert "several files" in data["output"] and "ex01_attempt1.py" in data["output"]
    assert data["extra_data"]["isolation"] in ("bwrap", "uid")
    assert "seed" not in data["output"].lower()
    stub = tmp_path / "stub"
    stub.mkdir()
    shutil.copy(ROOT / "exercises" / "ex01_geometry.py", stub / "ex01_geometry.py")
    root = _layout(tmp_path / "g2", bundle, stub)
    assert _run(root).returncode == 0
    data = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == 0 and data["max_score"] == 21
    assert any("not found" in t["output"] for t in data["tests"])  # ex03 missing


def test_run_autograder_refuses_without_a_sandbox(tmp_path):
    bundle = tmp_path / "autograder.zip"
    assert main(["grade", "--gradescope", str(bundle), "-e", "ex01"]) == 0
    root = _layout(tmp_path / "g", bundle, MUTANTS / "solutions")
    env = {**os.environ, "NAVBOOK_AUTOGRADER_ROOT": str(root),
           "NAVBOOK_AUTOGRADER_PYTHON": sys.executable, "NAVBOOK_GRADE_ISOLATION": "none"}
    r = subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "no sandbox" in r.stderr
    data = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == 0 and "sandbox" in data["output"]
