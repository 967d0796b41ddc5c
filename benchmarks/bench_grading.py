"""Grading speed: every exercise of one honest submission, and batch throughput.

One submission is the independent solutions of ``tests/mutants/solutions`` (every check
passes, so every case runs). Wall time is what a student or an instructor waits; the
target (≤ 8 s for all the exercises, sandboxed) applies to it. The batch rows grade four
honest students and project a batch of 100 from them (target: ≤ 10 minutes on this
machine). The isolation used (bubblewrap, the uid fallback, or none) is in the note, and
whether every submission scored full marks. Also: the CPU time of this process and its
children (``os.times``), which a busy shared machine inflates less than wall time.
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
BATCH = 4


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run() -> list[dict]:
    from navbook.grading import available_exercises, detect_isolation, grade, grade_batch

    iso = detect_isolation()
    n_ex = len(available_exercises()[0])
    rows = []
    with tempfile.TemporaryDirectory() as d:
        sub = Path(d) / "one"
        shutil.copytree(SOLUTIONS, sub)
        grade(sub, exercises=["ex01"])  # warm the caches (the isolation probe, imports)
        t0, c0 = time.perf_counter(), _cpu()
        rep = grade(sub)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        full = rep.score == rep.max_score
        rows.append(row(f"grade one submission, {n_ex} exercises (wall)", wall, "s", 8.0,
                        note=f"{iso}; {rep.score:g}/{rep.max_score:g}"
                             + ("" if full else " NOT FULL")))
        rows.append(row(f"grade one submission, {n_ex} exercises (CPU, with workers)", cpu,
                        "s", note=iso))
        batch = Path(d) / "batch"
        for k in range(BATCH):
            shutil.copytree(SOLUTIONS, batch / f"student{k}")
        t0 = time.perf_counter()
        reports = grade_batch(batch, unsandboxed=True)
        wall = time.perf_counter() - t0
        full = all(r.score == r.max_score for r in reports.values())
        rows.append(row(f"batch of {BATCH} honest submissions, projected to 100",
                        wall / len(reports) * 100 / 60, "min", 10.0,
                        note=f"{iso}; {wall:.1f} s for {len(reports)}; {os.cpu_count()} cores"
                             + ("" if full else "; NOT ALL FULL")))
    return rows
