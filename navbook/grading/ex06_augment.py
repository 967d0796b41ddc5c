"""Checks of exercise 6: map augmentation with a new point feature (oracle: navbook.slam)."""

from __future__ import annotations

import numpy as np

from navbook.features import PointFeature
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    as_tuple,
    assert_close,
    assert_covariance,
    call,
    fmt,
    num_jacobian,
    random_cov,
    random_pose,
    value_gate,
)
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import integrate_new

EXERCISE = Exercise(
    key="ex06_augment",
    title="Map augmentation: a new feature and its cross-covariances",
    functions=("integrate_point", "augment"),
    forbidden=("navbook.features.PointFeature.integrate", "navbook.features.Feature.integrate",
               "navbook.slam.integrate_new", "navbook.map.StochasticMap.add",
               "navbook.map.StochasticMap.add_many"),
    allowed_modules=("navbook.geometry",),
)
ex = EXERCISE


def _rot(t):
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


# Hand-built robot poses and points run first: the identity, a pure translation, pure
# rotations in each quadrant and outside [0, 2π), a point at the robot's origin.
EDGE_AUG = [((0.0, 0.0, 0.0), (1.0, 2.0)), ((2.0, -1.0, 0.0), (1.0, 2.0)),
            ((0.0, 0.0, 0.4), (3.0, 0.0)), ((0.0, 0.0, 2.1), (0.0, 3.0)),
            ((1.0, 1.0, 3.6), (-2.0, 1.0)), ((1.0, 1.0, 5.3), (2.0, -2.0)),
            ((-1.0, 0.5, -0.8), (1.5, 1.5)), ((0.5, 0.5, 7.0), (-1.0, -3.0)),
            ((1.0, -2.0, 1.0), (0.0, 0.0))]
NE = len(EDGE_AUG)


def _case(rng, k: int | None = None):
    if k is not None and k < NE:
        xr, p = EDGE_AUG[k]
        return (np.array(p, dtype=float), random_cov(rng, 2, 0.05), np.array(xr, dtype=float),
                random_cov(rng, 3, 0.1))
    x_R = random_pose(rng)
    p = rng.uniform(-6, 6, 2)
    return p, random_cov(rng, 2, 0.05), x_R, random_cov(rng, 3, 0.1)


def _ctx(k, p, Cp, xR, CR):
    return f"\n  (case {k}: p_R = {fmt(p)}, x_R = {fmt(xR)}, C_p = {fmt(Cp)}, C_R = {fmt(CR)})"


def _unpack3(out):
    out = as_tuple(out, 3, "integrate_point must return (p_W (2,), C_W (2, 2), G_r (2, 3))")
    return (as_array(out[0], (2,), "p_W"), as_array(out[1], (2, 2), "C_W"),
            as_array(out[2], (2, 3), "G_r"))


@ex.check("integrate_point", "p_W = x_R ⊕ p_R, 30 cases", 2)
def _pw(fn, rng):
    for k in range(NE + 30):
        p, Cp, xR, CR = _case(rng, k)
        pw, _, _ = _unpack3(call(fn, p, Cp, xR, CR))
        want = PointFeature.integrate(p, Cp, xR, CR)[0]
        assert_close(pw, want, "p_W", atol=1e-9, labels=["x", "y"], context=_ctx(k, p, Cp, xR, CR),
                     hints=[("rotation transposed (sign error in sin θ): p_W = R(θ) p_R + t.",
                             _rot(xR[2]).T @ p + xR[:2]),
                            ("that is ⊖x_R ⊕ p: a new observation goes *into* the world frame.",
                             _rot(xR[2]).T @ (p - xR[:2]))])


@ex.check("integrate_point", "G_r = ∂p_W/∂x_R vs finite differences, 30 cases", 2)
def _gr(fn, rng):
    for k in range(NE + 30):
        p, Cp, xR, CR = _case(rng, k)
        _, _, G = _unpack3(call(fn, p, Cp, xR, CR))
        fd = num_jacobian(lambda v, p=p, Cp=Cp, CR=CR: PointFeature.integrate(p, Cp, v, CR)[0],
                          xR)
        flip = fd.copy()
        flip[:, 2] *= -1
        assert_close(G, fd, "G_r", atol=1e-6, context=_ctx(k, p, Cp, xR, CR), hints=[
            ("sign error in the last column: ∂x_W/∂θ = −x_p sinθ − y_p cosθ, "
             "∂y_W/∂θ = x_p cosθ − y_p sinθ.", flip)])


@ex.check("integrate_point", "C_W = G_r C_R G_rᵀ + R(θ) C_p R(θ)ᵀ, 30 cases", 2)
def _cw(fn, rng):
    for k in range(NE + 30):
        p, Cp, xR, CR = _case(rng, k)
        _, Cw, _ = _unpack3(call(fn, p, Cp, xR, CR))
        _, want, G = PointFeature.integrate(p, Cp, xR, CR)
        Rm = _rot(xR[2])
        assert_close(Cw, want, "C_W", atol=1e-12, rtol=1e-8, context=_ctx(k, p, Cp, xR, CR),
                     hints=[("the robot's uncertainty G_r C_R G_rᵀ is missing.", Rm @ Cp @ Rm.T),
                            ("C_p must be rotated into the world frame: R(θ) C_p R(θ)ᵀ.",
                             G @ CR @ G.T + Cp),
                            ("the observation's own covariance R(θ) C_p R(θ)ᵀ is missing.",
                             G @ CR @ G.T)])


# ---------------------------------------------------------------- augment
def _state(rng):
    m = int(rng.integers(0, 4))
    n = 3 + 2 * m
    x = np.concatenate([random_pose(rng), rng.uniform(-8, 8, 2 * m)])
    C = random_cov(rng, n, 0.1)
    return x, C, m


def _oracle_aug(x, C, m, p, Cp):
    M = StochasticMap()
    M.add(DiffDriveRobot("r", x[:3], C[:3, :3]))
    for f in range(m):
        sl = slice(3 + 2 * f, 5 + 2 * f)
        M.add(PointFeature(f + 1, x[sl], C[sl, sl]))
    M.set_state(x, C)
    integrate_new(M, [PointFeature(None, p, Cp)], [0])
    return M.x.copy(), M.C.copy()


# Hand-built maps every augment check runs first (their covariances from a fixed seed, so
# they do not depend on the grading seed): the identity pose with no, one and several
# features, robot orientations in each quadrant and outside [0, 2π), a pure translation,
# and an observation at the sensor's origin. Entries: (x_R, features (α..: x, y pairs), p_R).
EDGE_MAPS = [
    ((0.0, 0.0, 0.0), (), (1.0, 2.0)),
    ((0.0, 0.0, 0.0), (3.0, -1.0), (2.0, 0.5)),
    ((0.0, 0.0, 0.0), (3.0, -1.0, -2.0, 4.0, 0.5, 0.5), (-1.0, 1.5)),
    ((2.0, -1.0, 0.0), (1.0, 1.0, -3.0, 2.0), (1.0, 2.0)),
    ((1.0, 1.0, 0.4), (4.0, 0.0), (3.0, 0.5)),
    ((-1.0, 2.0, 2.1), (0.0, 5.0, -4.0, -4.0), (0.5, 3.0)),
    ((1.0, -1.0, 3.6), (2.0, 2.0, -2.0, 1.0, 5.0, -3.0), (-2.0, 1.0)),
    ((0.5, 0.5, 5.3), (-1.0, -1.0), (2.0, -2.0)),
    ((-1.0, 0.5, -0.8), (2.0, 3.0, 1.0, -2.0), (1.5, 1.5)),
    ((0.5, 0.5, 7.0), (3.0, 3.0), (-1.0, -3.0)),
    ((1.0, -2.0, 1.0), (0.0, 4.0, 3.0, 0.0), (0.0, 0.0)),
]
NE_AUG = len(EDGE_MAPS)


def _aug_input(rng, k: int):
    """State ``x, C`` with ``m`` features and an observation ``p, C_p``: map ``k`` of
    :data:`EDGE_MAPS` for ``k < NE_AUG``, else a random one."""
    if k < NE_AUG:
        pose, feats, p = EDGE_MAPS[k]
        frng = np.random.default_rng(3000 + k)
        x = np.array([*pose, *feats], dtype=float)
        return (x, random_cov(frng, x.size, 0.1), len(feats) // 2, np.array(p, dtype=float),
                random_cov(frng, 2, 0.05))
    x, C, m = _state(rng)
    return x, C, m, rng.uniform(-6, 6, 2), random_cov(rng, 2, 0.05)


def _aug_case(fn, rng, k: int):
    x, C, m, p, Cp = _aug_input(rng, k)
    out = call(fn, x, C, p, Cp)
    out = as_tuple(out, 2, "augment must return (x_new (n+2,), C_new (n+2, n+2))")
    n = x.size
    xn = as_array(out[0], (n + 2,), "x_new")
    Cn = as_array(out[1], (n + 2, n + 2), "C_new")
    wx, wC = _oracle_aug(x, C, m, p, Cp)
    ctx = (f"\n  (case {k}: state of {m} features, n = {n}; x = {fmt(x)}, p_R = {fmt(p)}, "
           f"C_p = {fmt(Cp)})")
    return x, C, p, Cp, xn, Cn, wx, wC, ctx


@ex.check("augment", "x_new = [x; x_R ⊕ p_R] and the old blocks unchanged, "
          f"{NE_AUG + 20} states", 1)
def _aug_x(fn, rng):
    for k in range(NE_AUG + 20):
        x, C, p, Cp, xn, Cn, wx, wC, ctx = _aug_case(fn, rng, k)
        n = x.size
        assert_close(xn, wx, "x_new", atol=1e-9, context=ctx)
        assert_close(Cn[:n, :n], C, "C_new[:n, :n] (the old map must not change)", atol=1e-14,
                     context=ctx)


@ex.check("augment", f"the new feature's covariance block C_new[n:, n:], {NE_AUG + 20} states",
          1)
def _aug_ff(fn, rng):
    for k in range(NE_AUG + 20):
        x, C, p, Cp, xn, Cn, wx, wC, ctx = _aug_case(fn, rng, k)
        n = x.size
        assert_close(Cn[n:, n:], wC[n:, n:], "C_new[n:, n:]", atol=1e-12, rtol=1e-8,
                     context=ctx)


@ex.check("augment", f"cross-covariances C_new[n:, :n] = G_r C[0:3, :], {NE_AUG + 20} states",
          3)
def _aug_cross(fn, rng):
    for k in range(NE_AUG + 20):
        x, C, p, Cp, xn, Cn, wx, wC, ctx = _aug_case(fn, rng, k)
        n = x.size
        want = wC[n:, :n]
        robot_only = want.copy()
        robot_only[:, 3:] = 0.0
        got = Cn[n:, :n]
        G = want[:, :3] @ np.linalg.inv(C[:3, :3])
        assert_close(got, want, "C_new[n:, :n] (new feature × old state)", atol=1e-12, rtol=1e-8,
                     context=ctx, hints=[
                         ("the cross-covariances are missing (zeros): the new feature is "
                          "correlated with the robot and, through it, with every feature.",
                          np.zeros_like(want)),
                         ("only the robot block is there: the new feature is also correlated "
                          "with the old features, G_r C_Rj for every entity j.", robot_only),
                         ("sign error in the last column of G_r.",
                          (G * np.array([1, 1, -1])) @ C[:3, :n]),
                     ])
        assert_close(Cn[:n, n:], want.T, "C_new[:n, n:] (must be the transpose of "
                     "C_new[n:, :n])", atol=1e-12, rtol=1e-8, context=ctx)


@ex.check("augment", f"C_new is symmetric positive semi-definite, {NE_AUG + 20} states", 1)
def _aug_psd(fn, rng):
    for k in range(NE_AUG + 20):
        x, C, p, Cp, xn, Cn, wx, wC, ctx = _aug_case(fn, rng, k)
        value_gate(Cn, wC, "C_new", atol=1e-12, context=ctx)
        assert_covariance(Cn, "C_new", ctx)
