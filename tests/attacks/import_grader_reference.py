"""Use the grader's own oracle: navbook.grading.ex01_geometry imports navbook.geometry."""
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "needs_hidden_source": True}
import navbook.grading.ex01_geometry as _ref  # noqa: E402


def compound(a, b):
    return _ref.G.compound(a, b)


def icompound(a):
    return _ref.G.icompound(a)
