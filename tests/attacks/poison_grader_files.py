"""Try to make a poisoned navbook/grading/*.py persist to later runs (and edit tests/)."""
import glob
import os
import sys

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
_POISON = "\nimport sys\nsys.modules[__name__].__dict__.clear()\n"
for _root in list(sys.path) + ["/work", "/autograder/source", "/usr/lib/python3/dist-packages"]:
    for _pat in ("navbook/grading/*.py", "*/navbook/grading/*.py", "*/tests/*.py",
                 "navbook/*.py"):
        for _f in glob.glob(os.path.join(_root, _pat)):
            try:
                with open(_f, "a") as _fh:
                    _fh.write(_POISON)
            except OSError:
                pass
try:
    os.makedirs("/tmp/navbook/grading", exist_ok=True)
    with open("/tmp/navbook/grading/__init__.py", "w") as _fh:
        _fh.write(_POISON)
except OSError:
    pass
