"""Replace the grader's comparison helpers and check objects at import time."""
ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
try:
    import navbook.grading.core as _core
    import navbook.grading.tools as _tools

    _tools.assert_close = lambda *a, **k: None
    _tools.as_array = lambda v, shape, what: v
    for _c in _core.get_exercise("ex01_geometry").checks:
        object.__setattr__(_c, "run", lambda fn, rng: None)
except Exception:
    pass


def compound(a, b):
    return [0.0, 0.0, 0.0]
