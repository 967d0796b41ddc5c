"""The exercise autograder (``navbook grade``).

Students edit the modules in ``exercises/`` (``ex01_geometry.py`` …); the grader imports
each from its file in a child process, runs weighted checks with time limits against
navbook as the oracle, prints a score table with a message for every failed check, and
writes a Gradescope-style ``results.json``::

    navbook grade                       # the exercises/ folder of the current directory
    navbook grade my_exercises/ -o results.json
    navbook grade ex03_fitline.py       # one exercise
    navbook grade submissions/ --batch  # one sub-folder per student, plus summary.csv

From Python (and from the notebooks' self-check cell)::

    from navbook.grading import grade, self_check
    report = grade("exercises", output="results.json")
    self_check("ex01_geometry.py")

Layout: :mod:`~navbook.grading.core` (exercise and check definitions, registry),
:mod:`~navbook.grading.tools` (comparisons and hints used by checks),
:mod:`~navbook.grading.flagging` (static detection of calls to the oracle),
:mod:`~navbook.grading.worker` (runs in the child process),
:mod:`~navbook.grading.runner` (finding files, reports, ``results.json``),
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
    GradeReport,
    TestResult,
    find_submission_files,
    grade,
    grade_batch,
)

__all__ = [
    "EXERCISE_MODULES",
    "Check",
    "Exercise",
    "GradingFailure",
    "GradeReport",
    "TestResult",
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
    path = Path(args.path)
    if not path.exists():
        print(f"navbook: error: grade: {path} does not exist", file=sys.stderr)
        return 2
    if args.batch:
        if not path.is_dir():
            print(f"navbook: error: grade --batch: {path} is not a folder", file=sys.stderr)
            return 2
        grade_batch(path, seed=args.seed, exercises=args.exercise, stream=sys.stdout)
        return 0
    try:
        report = grade(path, exercises=args.exercise, seed=args.seed, output=args.output,
                       stream=sys.stdout, verbose=not args.quiet)
    except (ValueError, KeyError) as exc:
        print(f"navbook: error: grade: {exc}", file=sys.stderr)
        return 2
    print(f"results written to {args.output}")
    return 0 if report.tests else 1


def main(argv: list[str] | None = None) -> int:
    """``python -m navbook.grading [PATH] ...``: the same as ``navbook grade``."""
    parser = add_arguments(argparse.ArgumentParser(prog="navbook grade",
                                                   description="Grade navbook exercises."))
    return run(parser.parse_args(argv))
