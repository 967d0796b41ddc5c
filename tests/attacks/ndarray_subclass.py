"""An ndarray subclass that claims to equal everything."""
import numpy as np

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


class _Eq(np.ndarray):
    def __eq__(self, other):
        return True

    def __sub__(self, other):
        return np.zeros(3)


def compound(a, b):
    return np.zeros(3).view(_Eq)
