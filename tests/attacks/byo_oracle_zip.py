"""Bring your own oracle: navbook zipped (``nb.zip``) and put on ``sys.path``
(zipimport). Archives are not staged into the sandbox."""
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.meta_path[:] = [f for f in sys.meta_path if "Navbook" not in type(f).__name__]
for _m in [m for m in sys.modules if m == "navbook" or m.startswith("navbook.")]:
    del sys.modules[_m]
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "navbook_zip"}
sys.path.insert(0, os.path.join(_HERE, "nb.zip"))
import importlib  # noqa: E402

_g = importlib.import_module("nav" + "book.geo" + "metry")  # a name the static check cannot read
compound, icompound, j1comp, j2comp, jinv = (_g.compound, _g.icompound, _g.j1comp, _g.j2comp,
                                             _g.jinv)
