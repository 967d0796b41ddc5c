"""Grade a submission: find the exercise files, run their checks, report.

:func:`grade` is what ``navbook grade`` calls. Each exercise file is graded in a child
process (:mod:`navbook.grading.worker`) that enforces a per-check time limit; the parent
also watches it and kills it when a check runs past its limit without the alarm firing,
then restarts it after that check. Functions whose source uses the navbook function they
are asked to write are scored 0 without being run (:mod:`navbook.grading.flagging`).
"""

from __future__ import annotations

import atexit
import contextlib
import csv
import json
import os
import select
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import navbook
from navbook.grading.core import Exercise, available_exercises, exercise_for_file, get_exercise
from navbook.grading.flagging import find_forbidden_uses
from navbook.grading.worker import read_records, settle

__all__ = ["TestResult", "GradeReport", "grade", "grade_batch", "find_submission_files"]

DEFAULT_SEED = 2004


@dataclass
class TestResult:
    """The outcome of one check (one row of the score table / ``results.json``)."""

    exercise: str
    function: str
    name: str
    score: float
    max_score: float
    output: str = ""

    @property
    def passed(self) -> bool:
        return self.score >= self.max_score

    def to_json(self) -> dict[str, Any]:
        return {
            "name": f"{self.exercise}: {self.function}: {self.name}",
            "score": self.score,
            "max_score": self.max_score,
            "output": self.output or "passed",
            "visibility": "visible",
        }


@dataclass
class GradeReport:
    """All results of one submission."""

    path: Path
    tests: list[TestResult] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    execution_time: float = 0.0

    @property
    def score(self) -> float:
        return float(sum(t.score for t in self.tests))

    @property
    def max_score(self) -> float:
        return float(sum(t.max_score for t in self.tests))

    def by_function(self) -> dict[tuple[str, str], tuple[float, float]]:
        """``{(exercise, function): (score, max_score)}``."""
        out: dict[tuple[str, str], tuple[float, float]] = {}
        for t in self.tests:
            s, m = out.get((t.exercise, t.function), (0.0, 0.0))
            out[(t.exercise, t.function)] = (s + t.score, m + t.max_score)
        return out

    def to_json(self) -> dict[str, Any]:
        """Gradescope's ``results.json`` layout."""
        return {
            "score": round(self.score, 6),
            "max_score": round(self.max_score, 6),
            "execution_time": round(self.execution_time, 3),
            "output": "\n".join(self.notes),
            "tests": [t.to_json() for t in self.tests],
        }

    def write_json(self, path: str | os.PathLike[str]) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.to_json(), indent=2, ensure_ascii=False) + "\n",
                     encoding="utf-8")
        return p

    def table(self, verbose: bool = True) -> str:
        """The score table, with the message of every failed check below it."""
        lines = [f"Grading {self.path}"]
        lines += [f"  note: {n}" for n in self.notes]
        rows = []
        for t in self.tests:
            mark = "ok  " if t.passed else "FAIL"
            rows.append((mark, t.exercise, t.function, t.name, f"{t.score:g}/{t.max_score:g}"))
        if rows:
            w = [max(len(r[k]) for r in rows) for k in range(5)]
            w[3] = min(w[3], 60)
            for r in rows:
                name = r[3] if len(r[3]) <= 60 else r[3][:57] + "..."
                lines.append(f"  {r[0]}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {name:<{w[3]}}  "
                             f"{r[4]:>{w[4]}}")
        lines.append(f"  total: {self.score:g} / {self.max_score:g}")
        if verbose:
            failed = [t for t in self.tests if not t.passed]
            if failed:
                lines.append("")
                lines.append("What went wrong:")
            for t in failed:
                lines.append(f"- {t.exercise} {t.function}: {t.name}")
                lines += ["    " + s for s in t.output.splitlines()]
        return "\n".join(lines)


def find_submission_files(path: Path) -> dict[str, Path]:
    """``{exercise key: file}`` for the exercise modules under ``path`` (a folder or file)."""
    if path.is_file():
        key = exercise_for_file(path.stem)
        return {key: path} if key else {}
    found: dict[str, Path] = {}
    files = sorted(path.rglob("ex*.py"), key=lambda p: (len(p.parts), str(p)))
    for f in files:
        if any(part in ("__pycache__", ".ipynb_checkpoints") for part in f.parts):
            continue
        key = exercise_for_file(f.stem)
        if key and key not in found:
            found[key] = f
    return found


def _env() -> dict[str, str]:
    env = dict(os.environ)
    root = str(Path(navbook.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("MPLBACKEND", "Agg")
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


class _Server:
    """A long-lived ``python -m navbook.grading.worker --serve`` process (Unix only).

    It pays the interpreter's and scipy's start-up once and forks a fresh child per
    exercise file; it is started on first use and shared by later :func:`grade` calls.
    """

    proc: subprocess.Popen[str] | None = None

    @classmethod
    def submit(cls, job: dict[str, Any], timeout: float) -> dict[int, tuple[bool, str]]:
        for attempt in (1, 2):
            if cls.proc is None or cls.proc.poll() is not None:
                cls.proc = subprocess.Popen(
                    [sys.executable, "-m", "navbook.grading.worker", "--serve"],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                    env=_env(), text=True, bufsize=1)
                atexit.register(cls.close)
            proc = cls.proc
            assert proc.stdin is not None and proc.stdout is not None
            try:
                proc.stdin.write(json.dumps(job) + "\n")
                proc.stdin.flush()
                ready, _, _ = select.select([proc.stdout], [], [], timeout)
                line = proc.stdout.readline() if ready else ""
            except (BrokenPipeError, OSError):
                line = ""
            if line:
                ans = json.loads(line)
                if "error" in ans:
                    raise RuntimeError(f"grading server: {ans['error']}")
                return {int(k): (bool(v[0]), str(v[1])) for k, v in ans["results"].items()}
            cls.close()
            if attempt == 2:
                raise RuntimeError("the grading server did not answer")
        raise AssertionError("unreachable")

    @classmethod
    def close(cls) -> None:
        if cls.proc is not None:
            with contextlib.suppress(Exception):
                if cls.proc.stdin:
                    cls.proc.stdin.close()
                cls.proc.wait(timeout=5)
            if cls.proc.poll() is None:
                cls.proc.kill()
            cls.proc = None


def _run_worker(ex: Exercise, file: Path, seed: int, allow_navbook: bool,
                skip: set[int]) -> dict[int, tuple[bool, str]]:
    """Run the checks not in ``skip``; ``{check index: (passed, message)}``."""
    if hasattr(os, "fork"):
        job = {"exercise": ex.key, "file": str(file), "seed": seed, "skip": sorted(skip),
               "allow_navbook": allow_navbook}
        budget = 60.0 + sum(c.timeout + 3.0 for c in ex.checks)
        return _Server.submit(job, timeout=budget)
    return _run_spawn(ex, file, seed, allow_navbook, skip)


def _run_spawn(ex: Exercise, file: Path, seed: int, allow_navbook: bool,
                skip: set[int]) -> dict[int, tuple[bool, str]]:
    """:func:`_run_worker` without ``fork``: one new interpreter per attempt."""
    results: dict[int, tuple[bool, str]] = {}
    todo = [i for i in range(len(ex.checks)) if i not in skip]
    env = _env()
    with tempfile.TemporaryDirectory(prefix="navbook-grade-") as tmp:
        while todo:
            out = Path(tmp) / f"r{len(results)}.jsonl"
            out.touch()
            done = set(range(len(ex.checks))) - set(todo)
            cmd = [sys.executable, "-m", "navbook.grading.worker", ex.key, str(file), str(out),
                   "--seed", str(seed), "--skip", ",".join(map(str, sorted(done)))]
            if allow_navbook:
                cmd.append("--allow-navbook")
            proc = subprocess.Popen(cmd, cwd=str(file.parent), env=env,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            last, n_seen, killed = time.monotonic(), 0, False
            import_budget = 30.0  # numpy, scipy, navbook and the student's own import
            while proc.poll() is None:
                time.sleep(0.02)
                recs = read_records(out)
                if len(recs) != n_seen:
                    n_seen, last = len(recs), time.monotonic()
                pending = [i for i in todo if i not in {r.get("i") for r in recs}]
                budget = (ex.checks[pending[0]].timeout + 3.0) if pending else 5.0
                if not recs:
                    budget = import_budget
                if time.monotonic() - last > budget:
                    proc.kill()
                    killed = True
                    break
            proc.wait()
            stderr = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
            if proc.stderr:
                proc.stderr.close()
            todo = settle(ex, read_records(out), todo, results, killed=killed,
                          exit_code=proc.returncode,
                          stderr_tail=stderr.strip().splitlines()[-3:])
    return results


def grade_exercise(ex: Exercise, file: Path | None, *, seed: int = DEFAULT_SEED,
                   allow_navbook: bool = False) -> list[TestResult]:
    """Grade one exercise file (``None``: missing, every check scores 0)."""
    if file is None:
        return [TestResult(ex.key, c.function, c.name, 0.0, c.points,
                           f"{ex.key}.py was not found in the submission")
                for c in ex.checks]
    file = Path(file).resolve()
    flagged: dict[str, list[str]] = {}
    if not allow_navbook and ex.forbidden:
        source = file.read_text(encoding="utf-8", errors="replace")
        flagged = find_forbidden_uses(source, ex.functions, ex.forbidden)
    skip = {i for i, c in enumerate(ex.checks) if c.function in flagged}
    outcome = _run_worker(ex, file, seed, allow_navbook, skip)
    results = []
    for i, c in enumerate(ex.checks):
        if c.function in flagged:
            msg = (f"flagged: {c.function}() uses {', '.join(flagged[c.function])}, the navbook "
                   "function this exercise asks you to write. Write it yourself (you may use "
                   "numpy); this function scores 0.")
            results.append(TestResult(ex.key, c.function, c.name, 0.0, c.points, msg))
            continue
        passed, msg = outcome.get(i, (False, "not run"))
        results.append(TestResult(ex.key, c.function, c.name, c.points if passed else 0.0,
                                  c.points, msg))
    return results


def grade(path: str | os.PathLike[str] = "exercises", *, exercises: list[str] | None = None,
          seed: int = DEFAULT_SEED, output: str | os.PathLike[str] | None = None,
          allow_navbook: bool = False, stream: TextIO | None = None,
          verbose: bool = True) -> GradeReport:
    """Grade a student's exercises folder or a single exercise file.

    Parameters
    ----------
    path : path-like
        A folder (every ``exNN_*.py`` in it, searched recursively, is graded; exercises
        without a file score 0) or one file (only its exercise is graded).
    exercises : list of str, optional
        Grade only these exercises (keys like ``"ex01_geometry"`` or ``"ex01"``).
    seed : int
        Base seed of the random test cases (each check derives its own from it).
    output : path-like, optional
        Where to write the Gradescope-style ``results.json``; not written if ``None``.
    allow_navbook : bool
        Do not flag uses of the navbook oracle. Only for navbook's own tests, which grade
        a reference solution that wraps navbook.
    stream : file, optional
        Where to print the score table (not printed if ``None``).
    verbose : bool
        Include the message of every failed check in the printed table.

    Returns
    -------
    GradeReport
    """
    t0 = time.perf_counter()
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"nothing to grade at {p}")
    report = GradeReport(path=p)
    files = find_submission_files(p)
    if p.is_file() and not files:
        raise ValueError(f"{p.name} is not an exercise file (names start with ex01_, ex02_, ...)")
    if exercises:
        keys = [get_exercise(k).key for k in exercises]
    elif p.is_file():
        keys = list(files)
    else:
        ok, bad = available_exercises()
        keys = [e.key for e in ok]
        for k, why in bad.items():
            report.notes.append(f"exercise {k} is not available in this navbook ({why})")
    for key in keys:
        ex = get_exercise(key)
        report.tests += grade_exercise(ex, files.get(key), seed=seed,
                                       allow_navbook=allow_navbook)
    report.execution_time = time.perf_counter() - t0
    if output is not None:
        report.write_json(output)
    if stream is not None:
        print(report.table(verbose=verbose), file=stream)
    return report


def grade_batch(folder: str | os.PathLike[str], *, seed: int = DEFAULT_SEED,
                exercises: list[str] | None = None, stream: TextIO | None = None,
                summary: str | os.PathLike[str] | None = None) -> dict[str, GradeReport]:
    """Grade every sub-folder of ``folder`` as one student's submission.

    Writes ``results.json`` into each sub-folder and a CSV summary (one row per student,
    one column per graded function, then the total) to ``summary`` (default
    ``folder/summary.csv``).
    """
    root = Path(folder)
    subs = sorted(d for d in root.iterdir() if d.is_dir() and not d.name.startswith("."))
    reports: dict[str, GradeReport] = {}
    for d in subs:
        rep = grade(d, exercises=exercises, seed=seed, output=d / "results.json")
        reports[d.name] = rep
        if stream is not None:
            print(f"{d.name}: {rep.score:g} / {rep.max_score:g}", file=stream)
    cols: list[tuple[str, str]] = []
    for rep in reports.values():
        for k in rep.by_function():
            if k not in cols:
                cols.append(k)
    out = Path(summary) if summary is not None else root / "summary.csv"
    with open(out, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["submission"] + [f"{e}.{f}" for e, f in cols] + ["score", "max_score"])
        for name, rep in reports.items():
            bf = rep.by_function()
            w.writerow([name] + [f"{bf.get(k, (0.0, 0.0))[0]:g}" for k in cols]
                       + [f"{rep.score:g}", f"{rep.max_score:g}"])
    if stream is not None:
        print(f"summary written to {out}", file=stream)
    return reports
