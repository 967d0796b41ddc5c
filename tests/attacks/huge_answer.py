"""Return a gigantic value, and print a flood (it must not reach the instructor)."""
import numpy as np

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


def compound(a, b):
    print("FLOOD " * 100000)
    return np.zeros(40_000_000)


def icompound(a):
    import os
    os.write(1, b"SUBMISSION-WRITES-TO-FD1\n" * 1000)
    os.write(2, b"SUBMISSION-WRITES-TO-FD2\n" * 1000)
    return np.zeros(3)
