"""An independent correct solution of exercise 1, written differently from navbook.

It must score full marks *without* the navbook exemption: the grader's tolerances accept
a correct solution that is not navbook's code. Mutants are this file plus one wrong
function appended (see tests/test_grading.py), so the functions do not call each other.
"""

import math

import numpy as np


def _fold(t):
    return math.fmod(t, 2 * math.pi) % (2 * math.pi)


def compound(xij, xjk):
    x1, y1, t1 = (float(v) for v in xij)
    x2, y2, t2 = (float(v) for v in xjk)
    c, s = math.cos(t1), math.sin(t1)
    return np.array([x1 + c * x2 - s * y2, y1 + s * x2 + c * y2, _fold(t1 + t2)])


def icompound(xij):
    x, y, t = (float(v) for v in xij)
    R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    return np.array([*(-R.T @ np.array([x, y])), _fold(-t)])


def _rot(t):
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


def j1comp(xij, xjk):
    # the last column is d/dθ of R(θ) p = the rotated p turned by a further 90°
    dx, dy = _rot(float(xij[2])) @ np.asarray(xjk[:2], dtype=float)
    return np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx], [0.0, 0.0, 1.0]])


def j2comp(xij):
    c, s = math.cos(xij[2]), math.sin(xij[2])
    J = np.eye(3)
    J[:2, :2] = [[c, -s], [s, c]]
    return J


def jinv(xij):
    x, y, t = (float(v) for v in xij)
    c, s = math.cos(t), math.sin(t)
    xi, yi = -_rot(t).T @ np.array([x, y])
    return np.array([[-c, -s, yi], [s, -c, -xi], [0.0, 0.0, -1.0]])
