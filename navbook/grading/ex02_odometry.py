"""Checks of exercise 2: one odometry step with its covariance (oracle: navbook.robots)."""

from __future__ import annotations

import numpy as np

from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    as_tuple,
    assert_close,
    assert_covariance,
    call,
    fail,
    fmt,
    num_jacobian,
    random_cov,
    random_pose,
    value_gate,
)
from navbook.robots import DiffDriveRobot, odometry_jacobians, odometry_step

EXERCISE = Exercise(
    key="ex02_odometry",
    title="One odometry step of a differential-drive robot, with its covariance",
    functions=("odometry_mean", "odometry_jacobians", "odometry_covariance"),
    forbidden=("navbook.robots.odometry_step", "navbook.robots.odometry_jacobians",
               "navbook.robots.DiffDriveRobot.predict"),
)
ex = EXERCISE
XYT = ["x", "y", "θ"]


# Hand-built increments every check runs before its random ones (a wrong solution is caught
# at every seed): zero motion, straight ahead and back, on the spot both ways with the
# orientation wrapping past 2π and below 0, one wheel still, and each quadrant.
EDGE_CASES = [
    ((1.0, 2.0, 0.5), 0.0, 0.0, 0.5),            # zero motion
    ((0.0, 0.0, 0.0), 0.1, 0.1, 0.4),            # straight ahead
    ((0.0, 0.0, np.pi), -0.1, -0.1, 0.4),        # straight back
    ((1.0, 1.0, 0.01), 0.05, -0.05, 0.5),        # on the spot, wrapping below 0
    ((1.0, 1.0, 2 * np.pi - 0.01), -0.05, 0.05, 0.5),  # on the spot, wrapping past 2π
    ((-2.0, 0.5, 1.0), 0.0, 0.12, 0.45),         # left wheel still
    ((-2.0, 0.5, 4.0), 0.12, 0.0, 0.45),         # right wheel still
    *(((0.5, -0.5, t), 0.08, 0.15, 0.5) for t in (0.4, 2.1, 3.6, 5.3)),  # each quadrant
    *(((0.5, -0.5, t), -0.15, -0.02, 0.5) for t in (0.4, 2.1, 3.6, 5.3)),
]
NE = len(EDGE_CASES)


def _case(rng: np.random.Generator, k: int):
    """Case ``k``: the hand-built ones first (``k < NE``), then random ones."""
    if k < NE:
        x, s_l, s_r, b = EDGE_CASES[k]
        return np.array(x, dtype=float), float(s_l), float(s_r), float(b)
    k -= NE
    x = random_pose(rng)
    b = rng.uniform(0.3, 0.6)
    kind = k % 4
    if kind == 0:      # forward with a turn
        s_l, s_r = rng.uniform(0.0, 0.2, 2)
    elif kind == 1:    # reversing
        s_l, s_r = -rng.uniform(0.0, 0.2, 2)
    elif kind == 2:    # turning on the spot
        s = rng.uniform(0.02, 0.2)
        s_l, s_r = -s, s
    else:              # anything
        s_l, s_r = rng.uniform(-0.2, 0.2, 2)
    return x, float(s_l), float(s_r), float(b)


def _ctx(k, x, s_l, s_r, b, extra=""):
    return f"\n  (case {k}: x = {fmt(x)}, s_l = {s_l:.5g}, s_r = {s_r:.5g}, b = {b:.4g}{extra})"


def _mean_variant(x, s_l, s_r, b, half=True, swap=False, ds_sum=False):
    ds = (s_r + s_l) * (1.0 if ds_sum else 0.5)
    dth = (s_l - s_r) / b if swap else (s_r - s_l) / b
    ph = x[2] + (0.5 * dth if half else 0.0)
    return np.array([x[0] + ds * np.cos(ph), x[1] + ds * np.sin(ph), x[2] + dth])


# ---------------------------------------------------------------- mean
@ex.check("odometry_mean", "pose after one increment, 40 cases (forward, reverse, on the spot)", 3)
def _mean(fn, rng):
    for k in range(NE + 40):
        x, s_l, s_r, b = _case(rng, k)
        got = as_array(call(fn, x, s_l, s_r, b), (3,), "odometry_mean(x, s_l, s_r, b)")
        assert_close(got, odometry_step(x, s_l, s_r, b), "odometry_mean(x, s_l, s_r, b)",
                     angular=[2], labels=XYT, context=_ctx(k, x, s_l, s_r, b), hints=[
                         ("the robot moves along the mid-angle φ = θ + Δθ/2, not along θ.",
                          _mean_variant(x, s_l, s_r, b, half=False)),
                         ("sign error in Δθ: a faster right wheel turns the robot to the left, "
                          "Δθ = (s_r − s_l)/b.", _mean_variant(x, s_l, s_r, b, swap=True)),
                         ("Δs is the mean of the wheel displacements, (s_r + s_l)/2.",
                          _mean_variant(x, s_l, s_r, b, ds_sum=True)),
                     ])


@ex.check("odometry_mean", "orientation folded once into [0, 2π)", 1)
def _mean_fold(fn, rng):
    for k in range(NE + 30):
        x, _, _, b = _case(rng, k)
        x[2] = rng.choice([rng.uniform(2 * np.pi - 0.05, 2 * np.pi), rng.uniform(0.0, 0.05)])
        s = rng.uniform(0.05, 0.1) * rng.choice([-1, 1])
        s_l, s_r = -s, s
        got = as_array(call(fn, x, s_l, s_r, b), (3,), "odometry_mean(x, s_l, s_r, b)")
        value_gate(got, odometry_step(x, s_l, s_r, b), "odometry_mean(x, s_l, s_r, b)",
                   angular=[2], context=_ctx(k, x, s_l, s_r, b))
        if not (0.0 <= got[2] < 2 * np.pi):
            fail(f"odometry_mean returned θ = {got[2]:.6f}, outside [0, 2π)"
                 f"{_ctx(k, x, s_l, s_r, b)}\n  Hint: fold θ + Δθ once into [0, 2π) "
                 "(missing angle wrap).")


# ---------------------------------------------------------------- Jacobians
def _fu_naive(x, s_l, s_r, b):
    ph = x[2] + (s_r - s_l) / (2 * b)
    c, s = np.cos(ph), np.sin(ph)
    return np.array([[c / 2, c / 2], [s / 2, s / 2], [-1 / b, 1 / b]])


@ex.check("odometry_jacobians", "F_x = ∂pose'/∂pose vs finite differences, 30 cases", 2)
def _fx(fn, rng):
    for k in range(NE + 30):
        x, s_l, s_r, b = _case(rng, k)
        out = call(fn, x, s_l, s_r, b)
        out = as_tuple(out, 2, "odometry_jacobians must return a pair (F_x, F_u)")
        F_x = as_array(out[0], (3, 3), "F_x")
        fd = num_jacobian(lambda v, s_l=s_l, s_r=s_r, b=b: odometry_step(v, s_l, s_r, b), x,
                          angular_out=[2])
        assert_close(F_x, fd, "F_x", atol=1e-6, context=_ctx(k, x, s_l, s_r, b), hints=[
            ("F_x is transposed: row i holds the derivatives of output i.", fd.T),
            ("F_x must be evaluated at φ = θ + Δθ/2, like the mean.",
             np.array([[1, 0, -(s_r + s_l) / 2 * np.sin(x[2])],
                       [0, 1, (s_r + s_l) / 2 * np.cos(x[2])], [0, 0, 1]])),
        ])


@ex.check("odometry_jacobians", "F_u = ∂pose'/∂(s_l, s_r) vs finite differences, 30 cases", 2)
def _fu(fn, rng):
    for k in range(NE + 30):
        x, s_l, s_r, b = _case(rng, k)
        out = call(fn, x, s_l, s_r, b)
        out = as_tuple(out, 2, "odometry_jacobians must return a pair (F_x, F_u)")
        F_u = as_array(out[1], (3, 2), "F_u")
        fd = num_jacobian(lambda u, x=x, b=b: odometry_step(x, u[0], u[1], b), np.array([s_l, s_r]),
                          angular_out=[2])
        flip = fd.copy()
        flip[2] *= -1
        assert_close(F_u, fd, "F_u", atol=1e-6, context=_ctx(k, x, s_l, s_r, b), hints=[
            ("the last row has the wrong sign: ∂θ'/∂s_l = −1/b, ∂θ'/∂s_r = +1/b "
             "(the original toolbox has this sign error in its cross-covariance terms).", flip),
            ("F_u ignores that φ depends on s_l, s_r: include the ±Δs/(2b)·sin φ, cos φ "
             "terms.", _fu_naive(x, s_l, s_r, b)),
        ])


# ---------------------------------------------------------------- covariance
def _oracle_cov(x, C, s_l, s_r, b, kl, kr):
    r = DiffDriveRobot("r", x, C, rl=1.0, rr=1.0, b=b)
    new, _, _ = r.predict(np.array([[0.0, 0.0], [s_l, s_r]]), kl, kr)
    return new.C


@ex.check("odometry_covariance", "C' = F_x C F_xᵀ + F_u U F_uᵀ, U = diag(k_l|s_l|, k_r|s_r|), "
          "40 cases", 4)
def _cov(fn, rng):
    for k in range(NE + 40):
        x, s_l, s_r, b = _case(rng, k)
        C = random_cov(rng, 3, 0.05)
        kl, kr = rng.uniform(0.005, 0.05, 2)
        got = as_array(call(fn, x, C, s_l, s_r, b, kl, kr), (3, 3),
                       "odometry_covariance(x, C, s_l, s_r, b, kl, kr)")
        want = _oracle_cov(x, C, s_l, s_r, b, kl, kr)
        F_x, F_u = odometry_jacobians(x, s_l, s_r, b)
        U = np.diag([kl * abs(s_l), kr * abs(s_r)])
        Fu_q = F_u * np.array([[1.0], [1.0], [-1.0]])
        assert_close(got, want, "C'", atol=1e-12, rtol=1e-7,
                     context=_ctx(k, x, s_l, s_r, b, f", kl = {kl:.4g}, kr = {kr:.4g}"),
                     hints=[
                         ("the input noise F_u U F_uᵀ is missing.", F_x @ C @ F_x.T),
                         ("the propagation is transposed: use F_x C F_xᵀ, not F_xᵀ C F_x.",
                          F_x.T @ C @ F_x + F_u @ U @ F_u.T),
                         ("U holds variances proportional to the distance travelled: "
                          "k|s|, not (k s)² or k s².",
                          F_x @ C @ F_x.T + F_u @ np.diag([kl * s_l**2, kr * s_r**2]) @ F_u.T),
                         ("U must use |s|: a variance cannot be negative (reversing!).",
                          F_x @ C @ F_x.T + F_u @ np.diag([kl * s_l, kr * s_r]) @ F_u.T),
                         ("the (x,θ) and (y,θ) terms of F_u U F_uᵀ have the wrong sign (the "
                          "original toolbox's quirk): check the last row of F_u.",
                          F_x @ C @ F_x.T + Fu_q @ U @ Fu_q.T),
                     ])


@ex.check("odometry_covariance", "C' is symmetric positive semi-definite", 1)
def _cov_psd(fn, rng):
    for k in range(NE + 30):
        x, s_l, s_r, b = _case(rng, k)
        C = random_cov(rng, 3, 0.05)
        kl, kr = rng.uniform(0.005, 0.05, 2)
        got = as_array(call(fn, x, C, s_l, s_r, b, kl, kr), (3, 3), "C'")
        value_gate(got, _oracle_cov(x, C, s_l, s_r, b, kl, kr), "C'", atol=1e-12,
                   context=_ctx(k, x, s_l, s_r, b))
        assert_covariance(got, "C'", _ctx(k, x, s_l, s_r, b))
