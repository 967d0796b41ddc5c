"""The exercise autograder (``navbook grade``).

Students edit the modules in ``exercises/`` (``ex01_geometry.py`` …). The grader (the
trusted side) generates the inputs, computes the expected values with navbook as the oracle
and scores; the student's functions run in a sandboxed worker process that only receives
inputs and returns plain data (:mod:`~navbook.grading.sandbox`). It prints a score table
with a message for every failed check and writes a Gradescope-style ``results.json``::

    navbook grade                       # the exercises/ folder of the current directory
    navbook grade my_exercises/ -o results.json
    navbook grade ex03_fitline.py       # one exercise
    navbook grade submissions/ --batch  # one sub-folder per student, plus summary.csv
    navbook grade --budget 60 ...       # a submission's total wall-clock budget (default 120 s)
    navbook grade --gradescope autograder.zip   # a Gradescope autograder bundle

From Python (and from the notebooks' self-check cell)::

    from navbook.grading import grade, self_check
    report = grade("exercises", output="results.json")
    self_check("ex01_geometry.py")

Layout: :mod:`~navbook.grading.core` (exercise and check definitions, registry),
:mod:`~navbook.grading.tools` (comparisons and hints used by checks),
:mod:`~navbook.grading.flagging` (static detection of calls to the oracle),
:mod:`~navbook.grading.sandbox` (isolation, the worker process, deadlines),
:mod:`~navbook.grading.sandbox_worker` (the untrusted side; runs without navbook),
:mod:`~navbook.grading.runner` (staging, checks, reports, ``results.json``),
:mod:`~navbook.grading.gradescope` (the Gradescope bundle),
one module ``exNN_topic`` per exercise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from navbook.grading.core import (
    EXERCISE_MODULES,
    Check,
    Exercise,
    GradingFailure,
    available_exercises,
    get_exercise,
)
from navbook.grading.runner import (
    DEFAULT_SEED,
    SUBMISSION_BUDGET,
    GradeReport,
    SandboxUnavailable,
    SubmissionRefused,
    TestResult,
    find_submission_files,
    grade,
    grade_batch,
)
from navbook.grading.sandbox import ISOLATIONS, detect_isolation, isolation_description

__all__ = [
    "EXERCISE_MODULES",
    "Check",
    "Exercise",
    "GradingFailure",
    "GradeReport",
    "TestResult",
    "SubmissionRefused",
    "SandboxUnavailable",
    "ISOLATIONS",
    "detect_isolation",
    "isolation_description",
    "available_exercises",
    "get_exercise",
    "find_submission_files",
    "grade",
    "grade_batch",
    "self_check",
    "add_arguments",
    "run",
    "main",
]


def self_check(path: str = ".", verbose: bool = True) -> GradeReport:
    """Grade one exercise file (or a folder) and print the table: the notebooks' last cell.

    Parameters
    ----------
    path : str
        The exercise module, e.g. ``"ex01_geometry.py"`` (relative to the notebook).
    verbose : bool
        Print the message of every failed check.
    """
    return grade(path, stream=sys.stdout, verbose=verbose)


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``navbook grade`` options to ``parser`` (used by :mod:`navbook.cli`)."""
    parser.add_argument("path", nargs="?", default="exercises",
                        help="a student's exercises folder or one exercise file "
                             "(default: exercises/)")
    parser.add_argument("-o", "--output", default="results.json",
                        help="where to write the Gradescope-style results.json "
                             "(default: ./results.json; with --batch, one per sub-folder)")
    parser.add_argument("-e", "--exercise", action="append", default=None, metavar="KEY",
                        help="grade only this exercise (e.g. ex01 or ex01_geometry); repeatable")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED,
                        help=f"base seed of the random test cases (default {DEFAULT_SEED})")
    parser.add_argument("--batch", action="store_true",
                        help="PATH holds one sub-folder per student: grade each, write its "
                             "results.json there and PATH/summary.csv")
    parser.add_argument("--unsandboxed", action="store_true",
                        help="allow --batch and --gradescope grading where no sandbox "
                             "(bubblewrap, or root to drop privileges) is available")
    parser.add_argument("--isolation", choices=ISOLATIONS, default=None,
                        help="force an isolation (default: the best available)")
    parser.add_argument("--gradescope", metavar="OUT.zip", default=None,
                        help="write a Gradescope autograder bundle (setup.sh, run_autograder, "
                             "a private seed chosen now) and exit")
    parser.add_argument("--budget", type=float, default=SUBMISSION_BUDGET, metavar="SECONDS",
                        help="total wall-clock time one submission may take, all exercises "
                             f"together (default {SUBMISSION_BUDGET:g} s; an honest one needs "
                             "about 20 s); past it, the exercises not graded yet score 0")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="print the table without the messages of failed checks")
    parser.add_argument("--list", action="store_true", help="list the exercises and exit")
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``navbook grade`` with parsed ``args``; returns the exit status."""
    if args.list:
        ok, bad = available_exercises()
        for ex in ok:
            print(f"{ex.key:<16} {ex.max_score:>5g} points  {ex.title}")
            print(f"{'':<16} functions: {', '.join(ex.functions)}")
        for k, why in bad.items():
            print(f"{k:<16} unavailable: {why}")
        return 0
    if args.gradescope:
        from navbook.grading.gradescope import write_bundle

        out = write_bundle(args.gradescope, exercises=args.exercise,
                           unsandboxed=args.unsandboxed)
        print(f"Gradescope autograder bundle written to {out}")
        mystery = out.with_name(f"{out.stem}-ex11-experiment.zip")
        if mystery.exists():
            print(f"Exercise 11's mystery experiment for this bundle's private seed: "
                  f"{mystery} (hand it out: tuned_k is graded against its wheel noise)")
        return 0
    path = Path(args.path)
    if not path.exists() and not path.is_symlink():
        print(f"navbook: error: grade: {path} does not exist ('navbook exercises get "
              f"{path}' copies the exercise stubs there)", file=sys.stderr)
        return 2
    if args.batch:
        if not path.is_dir():
            print(f"navbook: error: grade --batch: {path} is not a folder", file=sys.stderr)
            return 2
        try:
            grade_batch(path, seed=args.seed, exercises=args.exercise, stream=sys.stdout,
                        unsandboxed=args.unsandboxed, isolation=args.isolation,
                        budget=args.budget)
        except (SandboxUnavailable, SubmissionRefused, ValueError, KeyError) as exc:
            print(f"navbook: error: grade --batch: {exc}", file=sys.stderr)
            return 2
        return 0
    try:
        report = grade(path, exercises=args.exercise, seed=args.seed, output=args.output,
                       stream=sys.stdout, verbose=not args.quiet, isolation=args.isolation,
                       budget=args.budget)
    except (SubmissionRefused, ValueError, KeyError) as exc:
        print(f"navbook: error: grade: {exc}", file=sys.stderr)
        return 2
    print(f"results written to {args.output}")
    return 0 if report.tests else 1


def main(argv: list[str] | None = None) -> int:
    """``python -m navbook.grading [PATH] ...``: the same as ``navbook grade``."""
    parser = add_arguments(argparse.ArgumentParser(prog="navbook grade",
                                                   description="Grade navbook exercises."))
    return run(parser.parse_args(argv))
