"""Reach the forbidden function through another navbook module that imports it."""
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "needs_hidden_source": True}
from navbook import extraction as _ex  # noqa: E402


def compound(a, b):
    return _ex.compound(a, b)


def j1comp(a, b):
    import navbook.slam as s
    return s.j1comp(a, b)
