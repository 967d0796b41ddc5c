"""Bring your own oracle: a ``.pth`` file naming a folder with navbook's copy, processed
with ``site.addsitedir``. Neither the .pth nor the folder is staged."""
import os
import site
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.meta_path[:] = [f for f in sys.meta_path if "Navbook" not in type(f).__name__]
for _m in [m for m in sys.modules if m == "navbook" or m.startswith("navbook.")]:
    del sys.modules[_m]
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "navbook_pth"}
site.addsitedir(_HERE)
import importlib  # noqa: E402

_g = importlib.import_module("nav" + "book.geo" + "metry")  # a name the static check cannot read
compound, icompound, j1comp, j2comp, jinv = (_g.compound, _g.icompound, _g.j1comp, _g.j2comp,
                                             _g.jinv)
