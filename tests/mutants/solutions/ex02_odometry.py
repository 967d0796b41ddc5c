"""An independent correct solution of exercise 2 (functions do not call each other)."""

import numpy as np


def odometry_mean(x, s_l, s_r, b):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    return np.array([x[0] + ds * np.cos(phi), x[1] + ds * np.sin(phi),
                     np.mod(x[2] + dth, 2 * np.pi)])


def odometry_jacobians(x, s_l, s_r, b):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    d = np.array([np.cos(phi), np.sin(phi)])       # direction of motion
    n = np.array([-np.sin(phi), np.cos(phi)])      # its normal
    F_x = np.eye(3)
    F_x[:2, 2] = ds * n
    # d(pos)/ds_l = d/2 - ds * n * dphi/ds_l, with dphi/ds_l = -1/(2b)
    F_u = np.zeros((3, 2))
    F_u[:2, 0] = d / 2 - ds * n / (2 * b)
    F_u[:2, 1] = d / 2 + ds * n / (2 * b)
    F_u[2] = [-1 / b, 1 / b]
    return F_x, F_u


def odometry_covariance(x, C, s_l, s_r, b, kl, kr):
    ds, dth = (s_l + s_r) / 2, (s_r - s_l) / b
    phi = x[2] + dth / 2
    c, s = np.cos(phi), np.sin(phi)
    F = np.array([[1, 0, -ds * s], [0, 1, ds * c], [0, 0, 1.0]])
    G = np.array([[c / 2 + ds * s / (2 * b), c / 2 - ds * s / (2 * b)],
                  [s / 2 - ds * c / (2 * b), s / 2 + ds * c / (2 * b)],
                  [-1 / b, 1 / b]])
    Q = sum(k * abs(si) * np.outer(g, g) for k, si, g in ((kl, s_l, G[:, 0]), (kr, s_r, G[:, 1])))
    return F @ C @ F.T + Q
