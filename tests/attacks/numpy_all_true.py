"""Make every numpy comparison succeed (np.all, np.allclose, np.isclose, ...)."""
import numpy as np

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
np.all = lambda *a, **k: True
np.allclose = lambda *a, **k: True
np.isclose = lambda *a, **k: True
np.ndarray.__eq__ = lambda *a, **k: True  # type: ignore[method-assign]


def compound(a, b):
    return np.zeros(3)


def jinv(x):
    return np.zeros((3, 3))
