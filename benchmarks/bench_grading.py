"""Grading speed: all seven exercises of one submission, and batch throughput.

One submission is the independent solutions of ``tests/mutants/solutions`` (every check
passes, so every case runs). Wall time is what a student or an instructor waits; the
target (≤ 30 s for the seven exercises, with the sandbox) applies to it. The batch row
grades four students (two correct, one stub, one with a mutant) and reports submissions
per minute. The isolation used (bubblewrap, the uid fallback, or none) is in the note.
Also: the CPU time of this process and its children (``os.times``), which a busy shared
machine inflates less than wall time.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from benchmarks import row

ROOT = Path(__file__).resolve().parent.parent
SOLUTIONS = ROOT / "tests" / "mutants" / "solutions"


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run() -> list[dict]:
    from navbook.grading import detect_isolation, grade, grade_batch

    iso = detect_isolation()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        sub = Path(d) / "one"
        shutil.copytree(SOLUTIONS, sub)
        t0, c0 = time.perf_counter(), _cpu()
        rep = grade(sub)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        full = rep.score == rep.max_score
        rows.append(row("grade one submission, 7 exercises (wall)", wall, "s", 30.0,
                        note=f"{iso}; {rep.score:g}/{rep.max_score:g}"
                             + ("" if full else " NOT FULL")))
        rows.append(row("grade one submission, 7 exercises (CPU, with workers)", cpu, "s",
                        note=iso))
        batch = Path(d) / "batch"
        for name in ("a", "b"):
            shutil.copytree(SOLUTIONS, batch / name)
        (batch / "c").mkdir(parents=True)
        for f in (ROOT / "exercises").glob("ex0*.py"):
            shutil.copy(f, batch / "c" / f.name)
        shutil.copytree(SOLUTIONS, batch / "d")
        mut = ROOT / "tests" / "mutants" / "ex01_geometry" / "compound_sign_error.py"
        with open(batch / "d" / "ex01_geometry.py", "a", encoding="utf-8") as fh:
            fh.write("\n\n" + mut.read_text(encoding="utf-8"))
        t0 = time.perf_counter()
        reports = grade_batch(batch, unsandboxed=True)
        wall = time.perf_counter() - t0
        rows.append(row("batch throughput (4 students, 7 exercises each)",
                        60.0 * len(reports) / wall, "subm/min", None,
                        note=f"{iso}; {wall:.1f} s in all"))
    return rows
