"""A slow import (just under the import timeout, here shortened) that the grader must not
pay once per worker and exercise: the submission's total wall budget (``grade(...,
budget=)``, default 120 s) bounds the whole submission; tests/test_grading_attacks.py
grades eleven such files with a small budget."""
import time

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
time.sleep(1.0)


def compound(a, b):
    time.sleep(0.5)
    raise SystemExit(0)  # kills the worker: the next check starts another (slow) one
