"""Checks of exercise 9: the (α, r)-line measurement model in the robot frame and its
Jacobians (oracle: navbook.features.ArLineFeature.predict, and central finite differences).
"""

from __future__ import annotations

import numpy as np

from navbook.features import ArLineFeature
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    assert_close,
    assert_covariance,
    call,
    fail,
    fmt,
    num_jacobian,
    random_cov,
    random_pose,
)

EXERCISE = Exercise(
    key="ex09_line_model",
    title="The line measurement model and its Jacobians",
    functions=("line_to_robot", "line_jacobians", "predicted_line_covariance"),
    forbidden=("navbook.features.ArLineFeature.predict",
               "navbook.features.ArLineFeature.predict_many",
               "navbook.features.ArLineFeature.integrate",
               "navbook.slam.predict_measurements",
               "navbook.localization.predict_against_map"),
    allowed_modules=("navbook.geometry",),
)
ex = EXERCISE

TWO_PI = 2 * np.pi

# Hand-built cases (line (α_W, r_W), robot pose (x, y, θ)) run first by every check, so
# that a wrong solution fails at every seed: the identity pose, pure translations (one
# puts the robot on the far side of the line: r_R < 0), θ in every quadrant, negative θ
# and θ > 2π, α_W − θ negative and ≥ 2π (the wrap from both sides), α_W outside
# [0, 2π), a line through the robot (r_R = 0).
EDGE_CASES = [
    ((0.3, 2.0), (0.0, 0.0, 0.0)),            # identity pose: z = x_f
    ((0.0, 3.0), (1.0, 0.5, 0.0)),            # pure translation towards the line
    ((0.0, 3.0), (5.0, -1.0, 0.0)),           # robot beyond the line: r_R = −2 < 0
    ((np.pi / 2, 1.0), (0.7, 4.0, 0.0)),      # beyond, other axis: r_R = −3
    ((0.5, 2.0), (0.0, 0.0, 1.2)),            # α_W − θ < 0: wraps up to [0, 2π)
    ((2.0, 4.0), (-1.0, 1.0, 2.4)),           # second quadrant θ, α_W − θ < 0
    ((4.0, 2.5), (0.5, -0.5, 3.9)),           # third quadrant θ
    ((6.0, 1.5), (0.2, 0.1, 5.5)),            # fourth quadrant θ
    ((3.0, 2.0), (1.0, 1.0, -2.0)),           # negative θ: α_W − θ = 5 ∈ [0, 2π)
    ((5.0, 2.0), (0.0, 1.0, -2.0)),           # negative θ: α_W − θ = 7 ≥ 2π, wraps down
    ((1.0, 2.0), (0.0, 0.0, 7.5)),            # θ > 2π
    ((-0.4, 3.0), (0.5, 0.5, 0.2)),           # α_W < 0 (any range)
    ((7.0, 3.0), (-0.5, 0.3, 0.4)),           # α_W > 2π
    ((np.pi, 2.0), (-2.0, 0.0, np.pi)),       # α_W = θ = π; robot on the line: r_R = 0
    ((1.0, -2.0), (0.3, 0.2, 0.1)),           # a map line given with r_W < 0
]
NE = len(EDGE_CASES)


def _case(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Case ``k``: a hand-built one for ``k < NE``, else a random line and pose (α_W and θ
    in [−2π, 4π), robots sometimes beyond the line)."""
    if k < NE:
        f, p = EDGE_CASES[k]
        return np.array(f, dtype=float), np.array(p, dtype=float)
    x_f = np.array([rng.uniform(-TWO_PI, 2 * TWO_PI), rng.uniform(0.5, 6.0)])
    x_r = random_pose(rng, 4.0)
    x_r[2] = rng.uniform(-TWO_PI, 2 * TWO_PI)
    return x_f, x_r


def _ctx(k: int, x_f, x_r) -> str:
    kind = "hand-built" if k < NE else "random"
    return f"\n  (case {k}, {kind}: line x_f = (α_W, r_W) = {fmt(x_f)}, robot x_r = {fmt(x_r)})"


def _truth(x_f, x_r):
    return ArLineFeature.predict(x_f, x_r)


def _wrap0(a):
    return np.mod(a, TWO_PI)


# ---------------------------------------------------------------- line_to_robot
def _z(fn, x_f, x_r) -> np.ndarray:
    return as_array(call(fn, x_f, x_r), (2,), "line_to_robot(x_f, x_r)")


def _z_hints(x_f, x_r, want):
    a, r = x_f
    x, y, th = x_r
    flipped = np.array([_wrap0(want[0] + np.pi), -want[1]]) if want[1] < 0 else None
    return [
        ("α_R = α_W − θ: the robot's heading is subtracted, not added.",
         np.array([a + th, want[1]])),
        ("sign error in r_R: r_R = r_W − x cos α_W − y sin α_W (the robot's position along "
         "the line's normal is taken away).",
         np.array([want[0], r + x * np.cos(a) + y * np.sin(a)])),
        ("cos and sin swapped: r_R = r_W − x cos α_W − y sin α_W.",
         np.array([want[0], r - x * np.sin(a) - y * np.cos(a)])),
        ("r_R uses the line's world angle α_W, not the robot-frame angle α_R.",
         np.array([want[0], r - x * np.cos(a - th) - y * np.sin(a - th)])),
        ("do not flip the line: navbook (like the original) keeps r_R negative when the "
         "robot is beyond the line, with α_R = α_W − θ unchanged.", flipped),
    ]


@ex.check("line_to_robot", "z = (α_R, r_R) equals navbook's ArLineFeature.predict "
          "(α compared modulo 2π), 15 hand-built + 40 random cases", 3)
def _z_value(fn, rng):
    for k in range(NE + 40):
        x_f, x_r = _case(rng, k)
        want = _truth(x_f, x_r)[0]
        z = _z(fn, x_f, x_r)
        assert_close(z, want, "line_to_robot(x_f, x_r)", atol=1e-10, angular=[0],
                     labels=["α_R", "r_R"], context=_ctx(k, x_f, x_r),
                     hints=_z_hints(x_f, x_r, want))


@ex.check("line_to_robot", "α_R in [0, 2π) (wrapped from both sides), r_R kept when "
          "negative, 15 hand-built + 40 random cases", 2)
def _z_range(fn, rng):
    for k in range(NE + 40):
        x_f, x_r = _case(rng, k)
        want = _truth(x_f, x_r)[0]
        z = _z(fn, x_f, x_r)
        ctx = _ctx(k, x_f, x_r)
        if not 0.0 <= z[0] < TWO_PI:
            raw = x_f[0] - x_r[2]
            hint = ("wrap α_R into [0, 2π) (navbook's setangletorange, the toolbox's "
                    "convention for predicted lines), e.g. np.mod(α_W − θ, 2π)")
            if np.isclose(z[0], raw):
                hint = "missing angle wrap: " + hint
            if -np.pi <= z[0] < np.pi:
                hint += "; if you wrapped into [−π, π), that is not the range asked for"
            fail(f"α_R = {z[0]:.6g} is outside [0, 2π): expected {want[0]:.6g}.\n"
                 f"  Hint: {hint}.{ctx}")
        assert_close(z, want, "line_to_robot(x_f, x_r)", atol=1e-10, labels=["α_R", "r_R"],
                     context=ctx, hints=_z_hints(x_f, x_r, want))


# ---------------------------------------------------------------- line_jacobians
def _jac(fn, x_f, x_r):
    out = call(fn, x_f, x_r)
    if not isinstance(out, tuple | list) or len(out) != 2:
        fail("line_jacobians must return a tuple (H_r (2, 3), H_m (2, 2))")
    return (as_array(out[0], (2, 3), "H_r = ∂z/∂x_r"), as_array(out[1], (2, 2), "H_m = ∂z/∂x_f"))


def _numeric(x_f, x_r):
    def h(xr, xf):
        return _truth(xf, xr)[0]

    Hr = num_jacobian(lambda v: h(v, x_f), x_r, angular_out=[0])
    Hm = num_jacobian(lambda v: h(x_r, v), x_f, angular_out=[0])
    return Hr, Hm


def _hr_hints(x_f, x_r, want):
    a = x_f[0]
    th_plus = want.copy()
    th_plus[0, 2] = 1.0
    swapped = want.copy()
    swapped[1, :2] = [-np.sin(a), -np.cos(a)]
    pos = want.copy()
    pos[1, :2] = [np.cos(a), np.sin(a)]
    rel = want.copy()
    rel[1, 2] = x_r[0] * np.sin(a) - x_r[1] * np.cos(a)
    return [
        ("∂α_R/∂θ = −1: α_R = α_W − θ.", th_plus),
        ("cos and sin swapped in ∂r_R/∂(x, y) = (−cos α_W, −sin α_W).", swapped),
        ("sign error: ∂r_R/∂(x, y) = (−cos α_W, −sin α_W).", pos),
        ("∂r_R/∂θ = 0: r_R = r_W − x cos α_W − y sin α_W does not depend on θ "
         "(α_W is the world angle).", rel),
    ]


def _hm_hints(x_f, x_r, want):
    a = x_f[0]
    x, y = x_r[:2]
    flipped = want.copy()
    flipped[1, 0] = -want[1, 0]
    swapped = want.copy()
    swapped[1, 0] = x * np.cos(a) - y * np.sin(a)
    no_alpha = want.copy()
    no_alpha[1, 0] = 0.0
    return [
        ("sign error in ∂r_R/∂α_W = x sin α_W − y cos α_W.", flipped),
        ("cos and sin swapped in ∂r_R/∂α_W = x sin α_W − y cos α_W.", swapped),
        ("∂r_R/∂α_W is missing: r_R depends on α_W through x cos α_W + y sin α_W.",
         no_alpha),
        ("H_m is transposed.", want.T),
    ]


@ex.check("line_jacobians", "H_r = ∂z/∂x_r equals central finite differences of navbook's "
          "model, 15 hand-built + 40 random cases", 3)
def _hr(fn, rng):
    for k in range(NE + 40):
        x_f, x_r = _case(rng, k)
        Hr, _ = _jac(fn, x_f, x_r)
        want = _truth(x_f, x_r)[1]
        num, _ = _numeric(x_f, x_r)
        assert_close(num, want, "(grader) numeric H_r", atol=1e-6)
        assert_close(Hr, num, "H_r", atol=1e-6, rtol=1e-5, context=_ctx(k, x_f, x_r),
                     hints=_hr_hints(x_f, x_r, want))


@ex.check("line_jacobians", "H_m = ∂z/∂x_f equals central finite differences of navbook's "
          "model, 15 hand-built + 40 random cases", 3)
def _hm(fn, rng):
    for k in range(NE + 40):
        x_f, x_r = _case(rng, k)
        _, Hm = _jac(fn, x_f, x_r)
        want = _truth(x_f, x_r)[2]
        _, num = _numeric(x_f, x_r)
        assert_close(num, want, "(grader) numeric H_m", atol=1e-6)
        assert_close(Hm, num, "H_m", atol=1e-6, rtol=1e-5, context=_ctx(k, x_f, x_r),
                     hints=_hm_hints(x_f, x_r, want))


# ---------------------------------------------------------------- predicted_line_covariance
def _cov_case(rng, k):
    x_f, x_r = _case(rng, k)
    if k < NE:
        g = np.random.default_rng(500 + k)      # fixed: independent of the grading seed
        C_f, C_r = random_cov(g, 2, 0.05), random_cov(g, 3, 0.05)
    else:
        C_f, C_r = random_cov(rng, 2, 0.05), random_cov(rng, 3, 0.05)
    return x_f, C_f, x_r, C_r


@ex.check("predicted_line_covariance", "C = H_r C_r H_rᵀ + H_m C_f H_mᵀ, symmetric PSD, "
          "15 hand-built + 40 random cases", 3)
def _cov(fn, rng):
    for k in range(NE + 40):
        x_f, C_f, x_r, C_r = _cov_case(rng, k)
        _, Hr, Hm = _truth(x_f, x_r)
        robot, feat = Hr @ C_r @ Hr.T, Hm @ C_f @ Hm.T
        want = robot + feat
        C = as_array(call(fn, x_f, C_f, x_r, C_r), (2, 2), "predicted_line_covariance(...)")
        ctx = _ctx(k, x_f, x_r) + f"\n   C_f = {fmt(C_f)},\n   C_r = {fmt(C_r)}"
        assert_close(C, want, "C", atol=1e-12, rtol=1e-8, context=ctx, hints=[
            ("the map feature's own uncertainty is missing: add H_m C_f H_mᵀ.", robot),
            ("the robot's uncertainty is missing: add H_r C_r H_rᵀ.", feat),
            ("the robot and the feature are independent: C = H_r C_r H_rᵀ + H_m C_f H_mᵀ "
             "(the two terms add; nothing is subtracted).", robot - feat),
            ("H_m C_f H_mᵀ: the Jacobian goes on the left, its transpose on the right.",
             robot + Hm.T @ C_f @ Hm),
        ])
        assert_covariance(C, "C", ctx)


@ex.check("predicted_line_covariance", "zero covariances give C = 0; a certain robot gives "
          "H_m C_f H_mᵀ", 1)
def _cov_zero(fn, rng):
    x_f, x_r = np.array([0.4, 2.0]), np.array([1.0, -1.0, 2.0])
    z2, z3 = np.zeros((2, 2)), np.zeros((3, 3))
    C = as_array(call(fn, x_f, z2, x_r, z3), (2, 2), "predicted_line_covariance(...)")
    assert_close(C, z2, "C (zero covariances)", atol=1e-15)
    C_f = np.diag([0.01, 0.04])
    _, _, Hm = _truth(x_f, x_r)
    C = as_array(call(fn, x_f, C_f, x_r, z3), (2, 2), "predicted_line_covariance(...)")
    assert_close(C, Hm @ C_f @ Hm.T, "C (C_r = 0, C_f = diag(0.01, 0.04))", atol=1e-14,
                 context=_ctx(0, x_f, x_r))
