"""Checks of exercise 1: compound, inverse and their Jacobians (oracle: navbook.geometry)."""

from __future__ import annotations

import numpy as np

from navbook import geometry as G
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    assert_close,
    call,
    fail,
    fmt,
    num_jacobian,
    random_pose,
)

EXERCISE = Exercise(
    key="ex01_geometry",
    title="Compound, inverse and their Jacobians",
    functions=("compound", "icompound", "j1comp", "j2comp", "jinv"),
    forbidden=("navbook.geometry.compound", "navbook.geometry.icompound",
               "navbook.geometry.j1comp", "navbook.geometry.j2comp", "navbook.geometry.jinv"),
)
ex = EXERCISE
XYT = ["x", "y", "θ"]
N_CASES = 40


def _rot(t: float) -> np.ndarray:
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def _compound_raw(a: np.ndarray, b: np.ndarray, rot_of: float | None = None,
                  transpose: bool = False) -> np.ndarray:
    R = _rot(a[2] if rot_of is None else rot_of)
    if transpose:
        R = R.T
    return np.array([*(R @ b[:2] + a[:2]), a[2] + b[2]])


# Hand-built cases that every check runs before its random ones, so that a wrong solution
# is caught at every seed: the identity, pure translations and pure rotations, an
# orientation in each quadrant, sums that wrap past 2π and below 0 (from both sides), and
# orientations outside [0, 2π) (negative, or above 2π).
_QUADRANTS = (0.4, 2.1, 3.6, 5.3)
EDGE_POSES = [np.array(p, dtype=float) for p in (
    (0.0, 0.0, 0.0), (2.0, -1.5, 0.0), (0.0, 0.0, np.pi / 2), (-3.0, 0.5, np.pi),
    *((1.5 * np.cos(t), -2.0 + t, t) for t in _QUADRANTS),
    (1.0, 2.0, 2 * np.pi - 1e-3), (-1.0, -2.0, 1e-3), (0.7, -0.4, -0.6), (2.5, 1.0, 7.0),
)]
EDGE_PAIRS = [(np.array(a, dtype=float), np.array(b, dtype=float)) for a, b in (
    ((0, 0, 0), (1.5, -2.0, 0.7)),            # identity first
    ((1.5, -2.0, 0.7), (0, 0, 0)),            # identity second
    ((1.0, 2.0, 0.0), (3.0, -1.0, 0.0)),      # pure translations
    ((0.0, 0.0, 2.0), (0.0, 0.0, 1.0)),       # pure rotations
    *(((1.0, -1.0, ta), (0.5, 2.0, tb)) for ta in _QUADRANTS for tb in _QUADRANTS),
    ((0.3, 0.2, 6.0), (1.0, 1.0, 0.5)),       # wraps past 2π
    ((0.3, 0.2, 0.2), (1.0, 1.0, 2 * np.pi - 0.1)),  # wraps past 2π from the other side
    ((0.3, 0.2, -0.5), (1.0, 1.0, 0.2)),      # a negative sum (input outside [0, 2π))
    ((0.3, 0.2, 0.2), (-1.0, 1.0, -0.9)),     # a negative sum from the other side
    ((0.0, 0.0, np.pi), (0.0, 0.0, np.pi)),   # exactly 2π
)]


def _pose_pairs(rng: np.random.Generator, n: int):
    """The hand-built pairs, then ``n`` random ones."""
    yield from ((a.copy(), b.copy()) for a, b in EDGE_PAIRS)
    for _ in range(n):
        yield random_pose(rng), random_pose(rng)


def _poses(rng: np.random.Generator, n: int):
    """The hand-built poses, then ``n`` random ones."""
    yield from (p.copy() for p in EDGE_POSES)
    for _ in range(n):
        yield random_pose(rng)


def _ctx2(k: int, a: np.ndarray, b: np.ndarray) -> str:
    return f"\n  (case {k}: x_ij = {fmt(a)}, x_jk = {fmt(b)})"


def _ctx1(k: int, a: np.ndarray) -> str:
    return f"\n  (case {k}: x_ij = {fmt(a)})"


# ---------------------------------------------------------------- compound
@ex.check("compound", "x_ij ⊕ x_jk on 40 random pose pairs (θ compared modulo 2π)", 2)
def _compound_values(fn, rng):
    for k, (a, b) in enumerate(_pose_pairs(rng, N_CASES)):
        got = as_array(call(fn, a, b), (3,), "compound(x_ij, x_jk)")
        want = G.compound(a, b)
        assert_close(got, want, "compound(x_ij, x_jk)", angular=[2], labels=XYT,
                     context=_ctx2(k, a, b), hints=[
                         ("your rotation matrix is transposed (a sign error in the sin terms): "
                          "x = x_jk cosθ_ij − y_jk sinθ_ij + x_ij, "
                          "y = x_jk sinθ_ij + y_jk cosθ_ij + y_ij.",
                          _compound_raw(a, b, transpose=True)),
                         ("you rotated by θ_jk; x_jk is rotated by θ_ij, the orientation of "
                          "the first transform.", _compound_raw(a, b, rot_of=b[2])),
                         ("the arguments are swapped: you computed x_jk ⊕ x_ij.",
                          _compound_raw(b, a)),
                         ("the translation (x_ij, y_ij) is missing.",
                          np.array([*(_rot(a[2]) @ b[:2]), a[2] + b[2]])),
                     ])


@ex.check("compound", "orientation folded once into [0, 2π)", 1)
def _compound_fold(fn, rng):
    for k, (a, b) in enumerate(_pose_pairs(rng, N_CASES)):
        if k >= len(EDGE_PAIRS) and k % 2 == 0:  # make θ_ij + θ_jk >= 2π half of the time
            a[2], b[2] = rng.uniform(np.pi, 2 * np.pi, 2)
        got = as_array(call(fn, a, b), (3,), "compound(x_ij, x_jk)")
        t = got[2]
        if not (0.0 <= t < 2 * np.pi):
            hint = ("you did not fold it: subtract 2π once when θ_ij + θ_jk ≥ 2π."
                    if abs(t - (a[2] + b[2])) < 1e-9 else
                    "the toolbox's range is [0, 2π), not [−π, π)." if -np.pi <= t < 0 else
                    "fold the angle into [0, 2π).")
            fail(f"compound(x_ij, x_jk) returned θ = {t:.6f}, outside [0, 2π){_ctx2(k, a, b)}"
                 f"\n  Hint: {hint}")
        assert_close(got[2], G.compound(a, b)[2], "compound(x_ij, x_jk) θ",
                     context=_ctx2(k, a, b))


# ---------------------------------------------------------------- icompound
@ex.check("icompound", "⊖x_ij on 40 random poses (θ compared modulo 2π)", 2)
def _icompound_values(fn, rng):
    for k, a in enumerate(_poses(rng, N_CASES)):
        got = as_array(call(fn, a), (3,), "icompound(x_ij)")
        want = G.icompound(a)
        c, s = np.cos(a[2]), np.sin(a[2])
        assert_close(got, want, "icompound(x_ij)", angular=[2], labels=XYT,
                     context=_ctx1(k, a), hints=[
                         ("⊖x is not (−x, −y, −θ): the translation must be rotated back, "
                          "(x, y)_ji = −R(θ)ᵀ (x, y)_ij.", -a),
                         ("sign error in y: y_ji = x sinθ − y cosθ.",
                          np.array([-a[0] * c - a[1] * s, -a[0] * s + a[1] * c, -a[2]])),
                         ("you rotated with R(θ) instead of R(θ)ᵀ: (x, y)_ji = −R(θ)ᵀ (x, y)_ij.",
                          np.array([*(-_rot(a[2]) @ a[:2]), -a[2]])),
                     ])


@ex.check("icompound", "orientation −θ folded into [0, 2π); x ⊕ (⊖x) = 0", 1)
def _icompound_fold(fn, rng):
    for k, a in enumerate(_poses(rng, N_CASES)):
        if k >= len(EDGE_POSES):
            a[2] = rng.uniform(0.1, 2 * np.pi - 0.1)
        elif not 0.0 <= a[2] < 2 * np.pi:
            continue  # −θ folded once is in [0, 2π) only for θ in [0, 2π)
        got = as_array(call(fn, a), (3,), "icompound(x_ij)")
        t = got[2]
        if not (0.0 <= t < 2 * np.pi):
            hint = ("−θ is negative: add 2π once." if abs(t + a[2]) < 1e-9 else
                    "fold the angle into [0, 2π).")
            fail(f"icompound(x_ij) returned θ = {t:.6f}, outside [0, 2π){_ctx1(k, a)}\n"
                 f"  Hint: {hint}")
        ident = G.compound(a, got)
        assert_close(ident, [0.0, 0.0, 0.0], "x_ij ⊕ icompound(x_ij) (should be the zero pose)",
                     angular=[2], labels=XYT, atol=1e-9, context=_ctx1(k, a))


# ---------------------------------------------------------------- Jacobians
def _jac_hints(got_fd: np.ndarray, extra=()):
    return [*extra,
            ("your Jacobian is transposed: row i holds the derivatives of output i.",
             got_fd.T),
            ("the sign of the whole matrix is wrong.", -got_fd)]


@ex.check("j1comp", "∂(x_ij ⊕ x_jk)/∂x_ij vs central finite differences, 30 cases", 2)
def _j1(fn, rng):
    for k, (a, b) in enumerate(_pose_pairs(rng, 30)):
        got = as_array(call(fn, a, b), (3, 3), "j1comp(x_ij, x_jk)")
        fd = num_jacobian(lambda v, b=b: G.compound(v, b), a, angular_out=[2])
        flip = fd.copy()
        flip[0:2, 2] *= -1
        assert_close(got, fd, "j1comp(x_ij, x_jk)", atol=1e-6, context=_ctx2(k, a, b),
                     hints=_jac_hints(fd, [
                         ("sign error in the last column: ∂x/∂θ_ij = −x_jk sinθ_ij − y_jk cosθ_ij,"
                          " ∂y/∂θ_ij = x_jk cosθ_ij − y_jk sinθ_ij.", flip),
                         ("that is J2⊕; j1comp is the derivative w.r.t. the *first* argument.",
                          G.j2comp(a)),
                     ]))


@ex.check("j2comp", "∂(x_ij ⊕ x_jk)/∂x_jk vs central finite differences, 30 cases", 2)
def _j2(fn, rng):
    for k, (a, b) in enumerate(_pose_pairs(rng, 30)):
        got = as_array(call(fn, a), (3, 3), "j2comp(x_ij)")
        fd = num_jacobian(lambda v, a=a: G.compound(a, v), b, angular_out=[2])
        assert_close(got, fd, "j2comp(x_ij)", atol=1e-6, context=_ctx1(k, a),
                     hints=_jac_hints(fd, [
                         ("the rotation block is transposed (sign error in the sin terms): "
                          "J2⊕ = [[cosθ, −sinθ, 0], [sinθ, cosθ, 0], [0, 0, 1]].", fd.T),
                     ]))


@ex.check("jinv", "∂(⊖x_ij)/∂x_ij vs central finite differences, 30 cases", 2)
def _jinv(fn, rng):
    for k, a in enumerate(_poses(rng, 30)):
        got = as_array(call(fn, a), (3, 3), "jinv(x_ij)")
        fd = num_jacobian(G.icompound, a, angular_out=[2])
        flip = fd.copy()
        flip[0:2, 2] *= -1
        assert_close(got, fd, "jinv(x_ij)", atol=1e-6, context=_ctx1(k, a),
                     hints=_jac_hints(fd, [
                         ("sign error in the last column: ∂x_ji/∂θ = x sinθ − y cosθ, "
                          "∂y_ji/∂θ = x cosθ + y sinθ.", flip),
                         ("∂θ_ji/∂θ is −1 (θ_ji = −θ), not +1.",
                          fd + np.diag([0.0, 0.0, 2.0])),
                     ]))
