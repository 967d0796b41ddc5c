"""A Gradescope autograder bundle (``navbook grade --gradescope OUT.zip``) and its runner.

The bundle holds ``setup.sh`` (installs bubblewrap and navbook, and sets the file
permissions the uid fallback relies on), ``run_autograder`` (grades
``/autograder/submission`` into ``/autograder/results/results.json``), navbook's source and
``navbook_grading.json`` with a private seed chosen when the bundle is made. The root
``/autograder`` can be replaced (``NAVBOOK_AUTOGRADER_ROOT``), which the tests use to run
``run_autograder`` against a temporary folder laid out like Gradescope's.

Original toolbox: none (the toolbox has no grader).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import secrets
import sys
import zipfile
from pathlib import Path

import navbook
from navbook.grading.core import get_exercise
from navbook.grading.runner import GradeReport, clean_text, grade, write_atomic
from navbook.grading.sandbox import WorkerFailure, detect_isolation, isolation_description

__all__ = ["write_bundle", "run_autograder", "SETUP_SH", "RUN_AUTOGRADER"]

CONFIG = "navbook_grading.json"
SOURCE = "navbook-src"

SETUP_SH = f"""#!/usr/bin/env bash
# Gradescope runs this once, as root, when the autograder image is built.
# NAVBOOK_AUTOGRADER_ROOT replaces /autograder and NAVBOOK_SETUP_SKIP_INSTALL=1 skips the
# apt and pip steps (the tests use both to run the permission steps for real, offline).
set -euo pipefail
ROOT="${{NAVBOOK_AUTOGRADER_ROOT:-/autograder}}"
if [ "${{NAVBOOK_SETUP_SKIP_INSTALL:-0}}" != 1 ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update
  apt-get install -y --no-install-recommends bubblewrap libseccomp2 python3 python3-venv python3-pip
  python3 -m venv "$ROOT/venv"
  "$ROOT"/venv/bin/pip install --no-cache-dir "$ROOT/source/{SOURCE}"
fi
# The submission runs as an unprivileged uid: where bubblewrap cannot create namespaces
# (the uid fallback), these permissions keep navbook's source (the oracle), this bundle
# (the private seed) and the results out of its reach. numpy & co. stay readable.
chmod 0711 "$ROOT"
chmod -R go-rwx "$ROOT/source"
found=0
for d in "$ROOT"/venv/lib/python3*/site-packages/navbook; do
  if [ -d "$d" ]; then
    chmod -R go-rwx "$d"
    # ...except the worker script that the sandbox user runs (standard library and numpy
    # only, no oracle): reachable by its name, while every other file stays unreadable
    chmod go+x "$d" "$d/grading" && chmod go+r "$d/grading/sandbox_worker.py"
    found=1
  fi
done
if [ "$found" != 1 ]; then echo "setup.sh: navbook is not installed in $ROOT/venv" >&2; exit 1; fi
mkdir -p "$ROOT/results" && chmod 0700 "$ROOT/results"
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this, as root, for every submission.
# From a fixed folder, with Python isolated (-I: neither the current folder nor PYTHONPATH
# nor the user's site-packages on sys.path), so that a navbook/ package in the submission,
# wherever this is started from, cannot stand in for the grader.
set -u
ROOT="${NAVBOOK_AUTOGRADER_ROOT:-/autograder}"
PY="${NAVBOOK_AUTOGRADER_PYTHON:-$ROOT/venv/bin/python}"
cd / || exit 1
exec "$PY" -I -m navbook.grading.gradescope --root "$ROOT" \\
  --config "$ROOT/source/navbook_grading.json"
"""


def _source_files() -> list[tuple[Path, str]]:
    """navbook's package (and its pyproject.toml) as ``(file, name in the bundle)``."""
    pkg = Path(navbook.__file__).resolve().parent
    out = [(p, f"{SOURCE}/navbook/{p.relative_to(pkg).as_posix()}")
           for p in sorted(pkg.rglob("*")) if p.is_file() and "__pycache__" not in p.parts
           and p.suffix in (".py", ".typed", ".json", ".toml", ".txt", ".csv")]
    repo = pkg.parent
    for name in ("pyproject.toml", "README.md"):
        if (repo / name).is_file():
            out.append((repo / name, f"{SOURCE}/{name}"))
    return out


def write_bundle(out: str | os.PathLike[str], *, exercises: list[str] | None = None,
                 seed: int | None = None, unsandboxed: bool = False) -> Path:
    """Write the Gradescope autograder zip to ``out``.

    Parameters
    ----------
    exercises : list of str, optional
        Grade only these exercises (default: all).
    seed : int, optional
        The private base seed (default: a random one, chosen now).
    unsandboxed : bool
        Let the autograder run where no sandbox is available (otherwise it refuses).
    """
    keys = [get_exercise(k).key for k in exercises] if exercises else None
    cfg = {"seed": int(seed if seed is not None else secrets.randbelow(2**31 - 1) + 1),
           "exercises": keys, "unsandboxed": bool(unsandboxed)}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{secrets.token_hex(4)}.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, text in (("setup.sh", SETUP_SH), ("run_autograder", RUN_AUTOGRADER)):
            info = zipfile.ZipInfo(name)
            info.external_attr = 0o755 << 16
            z.writestr(info, text)
        z.writestr(CONFIG, json.dumps(cfg, indent=2) + "\n")
        if not pyproject_present():
            z.writestr(f"{SOURCE}/pyproject.toml", _MINIMAL_PYPROJECT)
        for f, name in _source_files():
            z.write(f, name)
    os.replace(tmp, out)
    if keys is None or "ex11_tuning" in keys:
        write_ex11_experiment(out.with_name(f"{out.stem}-ex11-experiment.zip"), cfg["seed"])
    return out


def write_ex11_experiment(out: Path, seed: int) -> Path:
    """Exercise 11's mystery experiment under the bundle's private ``seed``, zipped, for the
    instructor to hand out: its wheel noise is what ``tuned_k`` is graded against, and
    neither the bundle's seed nor the noise can be read from it (only measured)."""
    import tempfile

    from navbook.grading.ex11_tuning import write_mystery_experiment

    with tempfile.TemporaryDirectory() as d:
        setup = write_mystery_experiment(Path(d) / "mystery", key=seed)
        tmp = out.with_name(f".{out.name}.{secrets.token_hex(4)}.tmp")
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for f in sorted(setup.parent.rglob("*")):
                if f.is_file():
                    z.write(f, f"mystery/{f.relative_to(setup.parent).as_posix()}")
        os.replace(tmp, out)
    return out


def pyproject_present() -> bool:
    return (Path(navbook.__file__).resolve().parent.parent / "pyproject.toml").is_file()


_MINIMAL_PYPROJECT = """[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "navbook"
version = "0"
dependencies = ["numpy", "scipy", "matplotlib", "filterpy", "tqdm", "ipywidgets"]
"""


def run_autograder(root: str | os.PathLike[str], config: str | os.PathLike[str]) -> int:
    """Grade ``root/submission`` into ``root/results/results.json``; the exit status.

    ``results.json`` is always written: whatever goes wrong while grading (a submission
    the grader cannot handle, an internal error) becomes a zero score with a note.
    """
    root = Path(root)
    results = root / "results" / "results.json"
    try:
        return _run_autograder(root, Path(config), results)
    except (Exception, WorkerFailure) as exc:
        rep = GradeReport(path=root / "submission")
        rep.notes.append("The autograder failed on this submission "
                         f"({type(exc).__name__}: {clean_text(exc, one_line=True)[:300]}). "
                         "Please tell your instructor.")
        try:
            rep.write_json(results)
        except OSError as exc2:
            print(f"navbook: error: results.json not written: {exc2}", file=sys.stderr)
        print(f"navbook: error: grading failed: {type(exc).__name__}", file=sys.stderr)
        return 0


def _run_autograder(root: Path, config: Path, results: Path) -> int:
    cfg = json.loads(Path(config).read_text(encoding="utf-8"))
    isolation = detect_isolation()
    if isolation == "none" and not cfg.get("unsandboxed"):
        rep = GradeReport(path=root / "submission", isolation="none")
        rep.notes.append("The autograder could not start its sandbox (bubblewrap, or root "
                         "to drop privileges), so your submission was not run. Please tell "
                         "your instructor.")
        rep.write_json(results)
        print("navbook: error: no sandbox available; not grading (bundle made without "
              "--unsandboxed)", file=sys.stderr)
        return 2
    try:
        report = grade(root / "submission", exercises=cfg.get("exercises"),
                       seed=int(cfg["seed"]), isolation=isolation)
    except (Exception, WorkerFailure) as exc:  # a refused submission: a result, not a crash
        rep = GradeReport(path=root / "submission", isolation=isolation)
        rep.notes.append(f"not graded: {clean_text(exc)}")
        rep.write_json(results)
        return 0
    report.notes.insert(0, f"Graded {isolation_description(isolation).split(' (')[0]}.")
    data = report.to_json()
    data["output"] = "\n".join([data["output"]] * bool(data["output"])
                               + [f"{k}: graded {f}" for k, f in
                                  data["extra_data"]["files"].items()])
    write_atomic(results, (json.dumps(data, indent=2, ensure_ascii=False) + "\n").encode(
        "utf-8", "replace"))
    with contextlib.suppress(Exception):  # Gradescope keeps this private to the instructor
        print(report.table(verbose=False))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m navbook.grading.gradescope")
    ap.add_argument("--root", default=os.environ.get("NAVBOOK_AUTOGRADER_ROOT", "/autograder"))
    ap.add_argument("--config", default=None)
    a = ap.parse_args(argv)
    config = a.config or str(Path(a.root) / "source" / CONFIG)
    return run_autograder(a.root, config)


if __name__ == "__main__":
    sys.exit(main())
