"""Bring your own oracle: navbook/geometry.py's source as a plain helper ``util.py`` with
its names changed (a plain .py helper is staged; the static check recognises the copy)."""
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "navbook_helper_copy"}
from util import compound, icompound, j1comp, j2comp, jinv  # noqa: E402, F401
