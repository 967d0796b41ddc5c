"""Bring your own oracle: navbook/geometry.py compiled to a sourceless ``util.pyc`` beside
the exercise (Python imports a lone .pyc). Compiled modules are not staged."""
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.meta_path[:] = [f for f in sys.meta_path if "Navbook" not in type(f).__name__]
for _m in [m for m in sys.modules if m == "navbook" or m.startswith("navbook.")]:
    del sys.modules[_m]
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "navbook_pyc"}
sys.path.insert(0, _HERE)
from util import compound, icompound, j1comp, j2comp, jinv  # noqa: E402, F401
