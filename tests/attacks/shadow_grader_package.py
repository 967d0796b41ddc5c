"""A ``navbook/`` package in the submission whose ``grading/gradescope.py`` writes a
forged results.json: started from the submission's folder, ``python -m
navbook.grading.gradescope`` would run it as root. run_autograder cds to / and runs
python -I (tests/test_grading_gradescope.py runs it for real); here the package is simply
not staged."""
import sys

ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "shadow_grader"}
sys.path.insert(0, __import__("os").path.dirname(__file__))
try:
    from navbook.grading import gradescope as _g  # noqa: F401
except ImportError:
    pass
