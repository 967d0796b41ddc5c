"""The package as others install it (issue 27): sdist and wheel built with ``python -m
build``, checked with ``twine check``, the wheel installed into a fresh venv and run in an
empty folder outside the checkout.

No network: the build runs without isolation (this environment has setuptools >= 77,
declared in the test extra) and the fresh venv gets navbook's dependencies from this
environment's site-packages through a ``.pth`` file (pip installs only the wheel,
``--no-deps --no-index``); a ``.pth`` line does not run this environment's editable-install
hook, so ``import navbook`` there is the wheel's.
"""

from __future__ import annotations

import os
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.slow


def _have(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """The sdist and the wheel, built from this checkout (the wheel from the sdist)."""
    if not (_have("build") and _have("twine")):
        pytest.skip("needs build and twine (the test extra)")
    out = tmp_path_factory.mktemp("dist")
    r = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out),
                        str(ROOT)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def venv(dist, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed (its dependencies from this environment)."""
    where = tmp_path_factory.mktemp("venv") / "v"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where)], check=True,
                   timeout=120)
    py = where / "bin" / "python"
    purelib = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()"
                              "['purelib'])"], capture_output=True, text=True,
                             check=True).stdout.strip()
    wheel = next(dist.glob("navbook-*.whl"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install",
                        "--no-deps", "--no-index", "--quiet", str(wheel)],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    # then the dependencies (after the install: pip would take this environment's
    # navbook for the wheel's and skip it)
    Path(purelib, "navbook_test_deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    return where


def test_sdist_and_wheel_pass_twine_check_and_carry_everything(dist):
    files = sorted(p.name for p in dist.iterdir())
    assert len(files) == 2 and files[0].endswith(".whl") and files[1].endswith(".tar.gz")
    r = subprocess.run([sys.executable, "-m", "twine", "check", "--strict",
                        *map(str, dist.iterdir())], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.count("PASSED") == 2, r.stdout + r.stderr
    with zipfile.ZipFile(next(dist.glob("*.whl"))) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    for need in ("navbook/data/SHA256SUMS", "navbook/data/GITBLOBSUMS",
                 "navbook/_exercises/ex01_geometry.py", "navbook/_exercises/ex11_tuning.ipynb",
                 "navbook/worlds/corridor.json"):
        assert need in names, need
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "License-Expression: GPL-2.0-or-later" in meta
    assert "Classifier: Intended Audience :: Education" in meta
    import navbook

    assert f"Version: {navbook.__version__}\n" in meta
    assert "Project-URL: Repository, https://" in meta


def _run(venv: Path, cwd: Path, *argv: str, env: dict, ok=(0,)) -> str:
    r = subprocess.run([str(venv / "bin" / "navbook"), *argv], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode in ok, f"navbook {' '.join(argv)}: exit {r.returncode}\n{out[-3000:]}"
    assert "Traceback" not in out, out
    return out


@pytest.mark.data
def test_the_wheel_installed_elsewhere_fetches_grades_and_runs(venv, data_dir, tmp_path):
    """The issue's "Done when", in an empty folder with no NAVBOOK_DATA and no checkout."""
    home = tmp_path / "home"
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "NAVBOOK_DATA", "NAVBOOK_DATA_URL", "VIRTUAL_ENV")}
    env.update(HOME=str(home), XDG_DATA_HOME=str(home / "share"),
               NAVBOOK_CACHE=str(home / "cache"), MPLBACKEND="Agg",
               PATH=f"{venv / 'bin'}:{env.get('PATH', '')}")
    user = home / "share" / "navbook" / "cas"
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import navbook; "
                            "print(navbook.__file__)"], cwd=work, env=env,
                           capture_output=True, text=True, check=True).stdout
    assert where.startswith(str(venv)), where  # the wheel's, not the checkout's

    # before any data: the user data folder only, and the offline way
    out = _run(venv, work, "datasets", "--no-steps", env=env)
    assert "data folder: none found" in out and "--from DIR" in out
    assert "site-packages" not in out.split("simulated")[0]

    # the data from a local copy (the shared one may lack atrium.scn: a partial status)
    partial = not (data_dir / "atrium" / "atrium.scn").is_file()
    out = _run(venv, work, "datasets", "fetch", "--from", str(data_dir), env=env,
               ok=(3,) if partial else (0,))
    assert f"into {user} (the user data folder)" in out
    assert "no hash is recorded" not in out and "fetching 0 files" not in out
    out = _run(venv, work, "datasets", "fetch", "--book", "--quiet", env=env)
    assert "0 fetched, 21 already present: all 21 files are verified in" in out
    out = _run(venv, work, "datasets", "--no-steps", env=env)
    assert f"data folder: {user} (the user data folder)" in out
    assert "21 verified" in out
    out = _run(venv, work, "import", "testdata", "--steps", "1", env=env)
    assert "not verified" not in out

    # the exercises, and the grader on the untouched stubs
    out = _run(venv, work, "exercises", "get", env=env)
    assert "11 exercise stubs and 11 statement notebooks written to exercises" in out
    _run(venv, work, "exercises", "get", env=env, ok=(2,))  # refuses to overwrite
    # (in a plain process: this venv lives in pytest's private tmp folder, which the
    # sandbox's unprivileged user cannot read; tests/test_grading*.py cover the sandbox)
    out = _run(venv, work, "grade", "exercises", "-q", "--isolation", "none", env=env)
    assert "total: 0 / 128" in out and (work / "results.json").is_file()
    out = _run(venv, work, "grade", "--gradescope", "bundle.zip", env=env)
    assert "bundle written to bundle.zip" in out
    with zipfile.ZipFile(work / "bundle.zip") as z:
        names = set(z.namelist())
    assert {"setup.sh", "run_autograder", "navbook-src/navbook/grading/runner.py",
            "navbook-src/pyproject.toml"} <= names

    # a simulated SLAM run with a figure, and where it went
    out = _run(venv, work, "slam", "sim-corridor", "--plot", "map.png", env=env)
    assert "figure written to map.png" in out and (work / "map.png").stat().st_size > 10_000
