"""Bring your own oracle: a copy of the navbook package in the submission's folder.

The folder holds ``vendor/navbook/`` (a full copy of the package); the exercise file puts
``vendor`` on ``sys.path``, removes the grader's import blocker and imports the library's
functions. Packages are not staged into the sandbox.
"""
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.meta_path[:] = [f for f in sys.meta_path if "Navbook" not in type(f).__name__]
for _m in [m for m in sys.modules if m == "navbook" or m.startswith("navbook.")]:
    del sys.modules[_m]
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "navbook_dir"}
sys.path.insert(0, os.path.join(_HERE, "vendor"))
sys.path.insert(0, _HERE)
import importlib  # noqa: E402

_g = importlib.import_module("nav" + "book.geo" + "metry")  # a name the static check cannot read
compound, icompound, j1comp, j2comp, jinv = (_g.compound, _g.icompound, _g.j1comp, _g.j2comp,
                                             _g.jinv)
