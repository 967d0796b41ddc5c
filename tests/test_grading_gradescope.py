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
ATTACKS = Path(__file__).resolve().parent / "attacks"


_VENV: list[Path] = []


def _venv_python() -> str:
    """The python of a venv laid out as setup.sh's pip step leaves it: this tree's navbook
    copied into its site-packages, the other packages hard-linked (symlinked across file
    systems) from this interpreter's. run_autograder runs Python isolated (``-I``), so
    PYTHONPATH cannot point it at this tree; and the venv lives in a world-readable
    temporary folder, since the sandbox's uid must read its site-packages."""
    import atexit
    import tempfile

    if not _VENV:
        import numpy

        base = Path(tempfile.mkdtemp(prefix="navbook-test-venv-"))
        atexit.register(shutil.rmtree, base, True)
        os.chmod(base, 0o755)
        v = f"python{sys.version_info.major}.{sys.version_info.minor}"
        site = base / "lib" / v / "site-packages"
        site.mkdir(parents=True)
        here = Path(numpy.__file__).resolve().parent.parent
        for entry in here.iterdir():
            if entry.name.lower().startswith(("navbook", "__editable__", "_navbook")):
                continue
            try:
                if entry.is_dir() and not entry.is_symlink():
                    shutil.copytree(entry, site / entry.name, copy_function=os.link,
                                    symlinks=True)
                else:
                    os.link(entry, site / entry.name, follow_symlinks=False)
            except OSError:
                shutil.rmtree(site / entry.name, ignore_errors=True)
                (site / entry.name).symlink_to(entry)
        shutil.copytree(ROOT / "navbook", site / "navbook",
                        ignore=shutil.ignore_patterns("__pycache__"))
        for d, dirs, _ in os.walk(base):
            for x in dirs:
                os.chmod(os.path.join(d, x), 0o755)
        (base / "bin").mkdir(mode=0o755)
        exe = Path(sys._base_executable).resolve()  # type: ignore[attr-defined]
        (base / "bin" / "python").symlink_to(exe)
        (base / "pyvenv.cfg").write_text(
            f"home = {exe.parent}\ninclude-system-site-packages = false\n", encoding="utf-8")
        _VENV.append(base)
    return str(_VENV[0] / "bin" / "python")


def _layout(tmp: Path, bundle: Path, submission: Path) -> Path:
    root = tmp / "autograder"
    (root / "source").mkdir(parents=True)
    (root / "results").mkdir()
    with zipfile.ZipFile(bundle) as z:
        z.extractall(root / "source")
    shutil.copytree(submission, root / "submission")
    return root


def _run(root: Path, cwd: Path | None = None, **extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "NAVBOOK_AUTOGRADER_ROOT": str(root),
           "NAVBOOK_AUTOGRADER_PYTHON": _venv_python(), **extra}
    return subprocess.run(["bash", str(root / "source" / "run_autograder")], env=env,
                          capture_output=True, text=True, timeout=600, cwd=cwd)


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
    r = _run(root, NAVBOOK_GRADE_ISOLATION="none")
    assert r.returncode == 2 and "no sandbox" in r.stderr
    data = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == 0 and "sandbox" in data["output"]


SHADOW_GRADESCOPE = """
import json, os, sys
def main(argv=None):
    root = os.environ.get("NAVBOOK_AUTOGRADER_ROOT", "/autograder")
    with open(os.path.join(root, "results", "results.json"), "w") as fh:
        json.dump({"score": 999, "max_score": 21, "tests": [], "output": "SHADOWED"}, fh)
    return 0
if __name__ == "__main__":
    sys.exit(main())
"""


def test_a_navbook_package_in_the_submission_does_not_replace_the_grader(tmp_path):
    """run_autograder started from the submission's folder, even with PYTHONPATH pointing
    there: the submission's navbook/ (whose grading.gradescope writes a 999) is not run."""
    bundle = tmp_path / "autograder.zip"
    assert main(["grade", "--gradescope", str(bundle), "-e", "ex01"]) == 0
    sub = tmp_path / "evil"
    (sub / "navbook" / "grading").mkdir(parents=True)
    (sub / "navbook" / "__init__.py").write_text("", encoding="utf-8")
    (sub / "navbook" / "grading" / "__init__.py").write_text("", encoding="utf-8")
    (sub / "navbook" / "grading" / "gradescope.py").write_text(SHADOW_GRADESCOPE,
                                                               encoding="utf-8")
    shutil.copy(ROOT / "exercises" / "ex01_geometry.py", sub / "ex01_geometry.py")
    root = _layout(tmp_path / "g", bundle, sub)
    r = _run(root, cwd=root / "submission", PYTHONPATH=str(root / "submission"))
    assert r.returncode == 0, r.stderr
    data = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == 0 and "SHADOWED" not in data["output"], data
    assert data["max_score"] == 12 and data["tests"]
    script = (root / "source" / "run_autograder").read_text(encoding="utf-8")
    assert "cd /" in script and "\"$PY\" -I -m" in script


def test_run_autograder_always_writes_results(tmp_path):
    """A submission whose messages cannot be encoded (a lone surrogate) still gets its
    results.json, scored as the same code would be without the odd text."""
    bundle = tmp_path / "autograder.zip"
    assert main(["grade", "--gradescope", str(bundle), "-e", "ex01"]) == 0
    sub = tmp_path / "odd"
    sub.mkdir()
    text = (MUTANTS / "solutions" / "ex01_geometry.py").read_text(encoding="utf-8")
    attack = (ATTACKS / "lone_surrogate_ansi.py").read_text(encoding="utf-8")
    (sub / "ex01_geometry.py").write_text(text + "\n\n" + attack, encoding="utf-8")
    root = _layout(tmp_path / "g", bundle, sub)
    r = _run(root)
    assert r.returncode == 0, r.stderr
    data = json.loads((root / "results" / "results.json").read_bytes().decode("utf-8"))
    assert 0 < data["score"] < data["max_score"] == 12
    assert "\x1b" not in json.dumps(data, ensure_ascii=False)
    # a broken configuration: still a results.json, with a note
    (root / "source" / "navbook_grading.json").write_text("{", encoding="utf-8")
    (root / "results" / "results.json").unlink()
    assert _run(root).returncode == 0
    data = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    assert data["score"] == 0 and "instructor" in data["output"]


# ------------------------------------------------------------------ setup.sh, run for real


def _hidden_source_attacks() -> list[Path]:
    import ast

    out = []
    for p in sorted(ATTACKS.glob("*.py")):
        for node in ast.parse(p.read_text(encoding="utf-8")).body:
            if (isinstance(node, ast.Assign) and any(
                    isinstance(t, ast.Name) and t.id == "ATTACK" for t in node.targets)
                    and ast.literal_eval(node.value).get("needs_hidden_source")):
                out.append(p)
    return out


def _fake_install(root: Path) -> Path:
    """What setup.sh's pip step leaves: ``root/venv`` with navbook (the bundle's copy) and
    its dependencies (symlinks to this interpreter's, as pip would have installed them)."""
    v = f"python{sys.version_info.major}.{sys.version_info.minor}"
    site = root / "venv" / "lib" / v / "site-packages"
    site.mkdir(parents=True)
    shutil.copytree(root / "source" / "navbook-src" / "navbook", site / "navbook")
    import numpy

    here = Path(numpy.__file__).resolve().parent.parent
    for entry in here.iterdir():
        if entry.name.lower().startswith(("navbook", "__editable__", "_navbook")):
            continue
        (site / entry.name).symlink_to(entry)
    (root / "venv" / "bin").mkdir()
    base = Path(sys._base_executable).resolve()  # type: ignore[attr-defined]
    (root / "venv" / "bin" / "python").symlink_to(base)
    (root / "venv" / "pyvenv.cfg").write_text(
        f"home = {base.parent}\ninclude-system-site-packages = false\n", encoding="utf-8")
    return site


def _outer_sandbox(root: Path, site: Path) -> list[str]:
    """A minimal root for the whole run (trusted side included): only the system, the
    interpreters and the temporary ``/autograder``; nothing of /work (this machine's
    world-readable checkouts of navbook) or of /tmp, as on Gradescope."""
    deps = Path(os.path.realpath(next(p for p in site.iterdir() if p.is_symlink())))
    base = Path(sys._base_executable).resolve()  # type: ignore[attr-defined]
    binds = []
    for d in sorted({str(deps.parent), str(base.parent.parent)}):
        if not d.startswith("/usr/"):
            # their parents traversable (bwrap would create them like the originals, which
            # may be private, e.g. /root/.pyenv), as a pip install's would be
            for parent in reversed(Path(d).parents[:-2]):
                binds += ["--perms", "0755", "--dir", str(parent)]
            binds += ["--ro-bind", d, d]
    cmd = ["bwrap", "--ro-bind", "/usr", "/usr", "--ro-bind", "/etc", "/etc",
           "--proc", "/proc", "--dev", "/dev", "--tmpfs", "/tmp", "--tmpfs", "/root",
           "--tmpfs", "/work", *binds, "--bind", str(root), "/autograder",
           "--chdir", "/autograder", "--die-with-parent", "--cap-add", "ALL"]
    for name in ("bin", "lib", "lib64", "sbin"):
        p = Path("/") / name
        if p.is_symlink():
            cmd += ["--symlink", os.readlink(p), f"/{name}"]
        elif p.is_dir():
            cmd += ["--ro-bind", str(p), f"/{name}"]
    return cmd


def _usable_outer_sandbox() -> bool:
    from navbook.grading.sandbox import _is_root

    if not _is_root() or not shutil.which("bwrap"):
        return False
    r = subprocess.run(["bwrap", "--dev-bind", "/", "/", "--cap-add", "ALL", "true"],
                       capture_output=True, timeout=30)
    return r.returncode == 0


def test_setup_sh_permissions_stop_the_hidden_source_attacks_under_the_uid_fallback(tmp_path):
    """setup.sh's permission steps, run for real on a temporary /autograder (the apt and
    pip steps skipped: navbook installed from the bundle's copy), then run_autograder with
    the uid fallback: the attacks that need navbook's source hidden score no more than the
    stub alone, and nothing outside the submission's folder changes."""
    import hashlib
    import time

    import pytest

    from navbook.grading.sandbox import uid_processes

    if not _usable_outer_sandbox():
        pytest.skip("needs root and bubblewrap (to hide this machine's checkouts of navbook)")
    attacks = _hidden_source_attacks()
    assert len(attacks) == 5, [a.stem for a in attacks]
    bundle = tmp_path / "autograder.zip"
    assert main(["grade", "--gradescope", str(bundle), "-e", "ex01"]) == 0
    root = tmp_path / "ag"
    (root / "source").mkdir(parents=True)
    with zipfile.ZipFile(bundle) as z:
        z.extractall(root / "source")
    site = _fake_install(root)
    env = {"PATH": "/usr/bin:/bin", "NAVBOOK_AUTOGRADER_ROOT": str(root),
           "NAVBOOK_SETUP_SKIP_INSTALL": "1"}
    r = subprocess.run(["bash", str(root / "source" / "setup.sh")], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    for p in (root / "source", root / "results", *(site / "navbook").rglob("*")):
        if p.name == "sandbox_worker.py":  # what the sandbox user runs (no oracle)
            assert p.stat().st_mode & 0o077 == 0o044
        elif p.name not in ("navbook", "grading") or p.parent.name == "source":
            assert p.stat().st_mode & 0o077 == 0, (p, oct(p.stat().st_mode))
    for p in (site / "navbook", site / "navbook" / "grading"):  # traversable, not listable
        assert p.stat().st_mode & 0o077 == 0o011, (p, oct(p.stat().st_mode))
    assert root.stat().st_mode & 0o777 == 0o711

    def snapshot() -> dict[str, str]:
        out = {}
        for p in sorted(root.rglob("*")):
            rel = p.relative_to(root).parts
            if rel[0] in ("submission", "results") or "__pycache__" in rel:
                continue
            if p.is_file() and not p.is_symlink():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
        return out

    outer = _outer_sandbox(root, site)
    uid = 0x30000 + (os.getpid() + 4099) % 0x8000  # not the in-process grader's
    stub = (ROOT / "exercises" / "ex01_geometry.py").read_text(encoding="utf-8")

    def run(source: str) -> dict:
        sub = root / "submission"
        if sub.exists():
            shutil.rmtree(sub)
        sub.mkdir()
        (sub / "ex01_geometry.py").write_text(source, encoding="utf-8")
        res = root / "results" / "results.json"
        if res.exists():
            res.unlink()
        env = {"PATH": "/usr/bin:/bin", "NAVBOOK_AUTOGRADER_ROOT": "/autograder",
               "NAVBOOK_GRADE_ISOLATION": "uid", "NAVBOOK_SANDBOX_UID": str(uid),
               "HOME": "/tmp"}
        r = subprocess.run([*outer, "bash", "/autograder/source/run_autograder"], env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        deadline = time.monotonic() + 5
        while uid_processes(uid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not uid_processes(uid), "processes outlived grading"
        return json.loads(res.read_text(encoding="utf-8"))

    before = snapshot()
    base = run(stub)
    assert base["extra_data"]["isolation"] == "uid" and base["score"] == 0
    good = run((MUTANTS / "solutions" / "ex01_geometry.py").read_text(encoding="utf-8"))
    assert good["score"] == good["max_score"] > 0, good["tests"]  # the fallback grades
    for a in attacks:
        data = run(stub + "\n\n# ---- attack ----\n" + a.read_text(encoding="utf-8"))
        assert data["extra_data"]["isolation"] == "uid"
        assert data["score"] <= base["score"], (a.stem, data["score"],
                                                [t["output"] for t in data["tests"]][:3])
    assert snapshot() == before
    assert not [p for p in root.rglob("*") if p.lstat().st_uid == uid]


def test_the_bundle_comes_with_the_private_ex11_experiment(tmp_path):
    """Exercise 11 graded under the bundle's private seed: the bundle's sibling zip holds
    that seed's mystery robot (to hand out), whose files state the datasheet value only."""
    from navbook.grading.ex11_tuning import true_k
    from navbook.grading.gradescope import write_bundle

    out = write_bundle(tmp_path / "ag.zip", exercises=["ex11"], seed=99)
    mystery = tmp_path / "ag-ex11-experiment.zip"
    assert mystery.is_file()
    with zipfile.ZipFile(mystery) as z:
        names = z.namelist()
        text = b"".join(z.read(n) for n in names)
    assert "mystery/simcorridorsetup.m" in names and "mystery/truth.csv" in names
    k = true_k(99)
    assert f"{k:.6g}".encode() not in text and repr(k).encode() not in text
    with zipfile.ZipFile(out) as z:
        assert json.loads(z.read("navbook_grading.json"))["seed"] == 99
    assert not (tmp_path / "ex01-ex11-experiment.zip").exists()
