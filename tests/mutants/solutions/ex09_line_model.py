"""Independent solution of exercise 9: the model written out, the Jacobians by hand."""

import math

import numpy as np


def line_to_robot(x_f, x_r):
    aw, rw = float(x_f[0]), float(x_f[1])
    x, y, th = (float(v) for v in x_r)
    a = math.fmod(aw - th, 2 * math.pi)
    if a < 0:
        a += 2 * math.pi
    if a >= 2 * math.pi:
        a -= 2 * math.pi
    return np.array([a, rw - (x * math.cos(aw) + y * math.sin(aw))])


def line_jacobians(x_f, x_r):
    aw = float(x_f[0])
    x, y = float(x_r[0]), float(x_r[1])
    c, s = math.cos(aw), math.sin(aw)
    H_r = np.zeros((2, 3))
    H_r[0, 2] = -1.0
    H_r[1, 0], H_r[1, 1] = -c, -s
    H_m = np.eye(2)
    H_m[1, 0] = -(y * c - x * s)
    return H_r, H_m


def predicted_line_covariance(x_f, C_f, x_r, C_r):
    aw = float(x_f[0])
    x, y = float(x_r[0]), float(x_r[1])
    c, s = math.cos(aw), math.sin(aw)
    Hr = np.array([[0.0, 0.0, -1.0], [-c, -s, 0.0]])
    Hm = np.array([[1.0, 0.0], [x * s - y * c, 1.0]])
    C = np.einsum("ij,jk,lk->il", Hr, np.asarray(C_r, float), Hr)
    C += np.einsum("ij,jk,lk->il", Hm, np.asarray(C_f, float), Hm)
    return C
