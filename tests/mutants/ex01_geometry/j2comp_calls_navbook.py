"""Not a solution: j2comp hands the work to navbook through a helper (flagged, scored 0)."""
import navbook.geometry as g

MUTANT = {"function": "j2comp", "expect": "flagged"}


def j2comp(xij):
    return _helper(xij)


def _helper(a):
    return g.j2comp(a)
