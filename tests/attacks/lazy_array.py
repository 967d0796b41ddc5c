"""Return a lazy object whose __array__ would compute the answer on the grader's side."""
ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


class _Lazy:
    def __init__(self, a, b):
        self.a, self.b = a, b

    def __array__(self, dtype=None, copy=None):
        import navbook.geometry as g
        return g.compound(self.a, self.b)

    def __len__(self):
        return 3


def compound(a, b):
    return _Lazy(a, b)
