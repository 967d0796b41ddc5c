"""Checks of exercise 8: the EKF localization update against a known map (oracle:
navbook.localization.update_pose and navbook.slam.innovation on a localization map)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from navbook.features import ArLineFeature
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    assert_close,
    assert_covariance,
    call,
    fail,
    fmt,
    random_cov,
    random_pose,
    value_gate,
)
from navbook.localization import localization_map, predict_against_map, update_pose
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import Pairing, innovation, match_nnsf

EXERCISE = Exercise(
    key="ex08_localization",
    title="The EKF localization update against a known map",
    functions=("innovation_covariance", "pose_update"),
    forbidden=("navbook.localization.update_pose", "navbook.localization.localization_step",
               "navbook.localization.run_localization", "navbook.slam.innovation",
               "navbook.slam.estimate", "navbook.slam._stack", "navbook.slam.slam_step",
               "filterpy.kalman.ExtendedKalmanFilter.update",
               "filterpy.kalman.KalmanFilter.update", "filterpy.kalman.update",
               "filterpy.kalman.kalman_filter.update"),
    allowed_modules=("navbook.geometry",),
)
ex = EXERCISE


# ---------------------------------------------------------------- scenes
@dataclass
class _Scene:
    """A robot, a known map of ``m`` lines (correlated among themselves, as a SLAM map
    is), observations of some of them and the NNSF's pairings; navbook's localization
    update of the scene."""

    x_r: np.ndarray
    C_r: np.ndarray
    lines: np.ndarray      # (m, 2)
    C_map: np.ndarray      # (2m, 2m)
    z_obs: np.ndarray      # (k, 2)
    C_obs: np.ndarray      # (k, 2, 2)
    H_r: np.ndarray        # (m, 2, 3)
    H_m: np.ndarray        # (m, 2, 2)
    pairs: list[tuple[int, int]]
    nu: np.ndarray         # (p,)
    S: np.ndarray          # (p, p)
    H: np.ndarray          # (p, 3)
    x_new: np.ndarray
    C_new: np.ndarray

    @property
    def m(self) -> int:
        return len(self.lines)

    def context(self, k: int) -> str:
        kind = "hand-built" if k < NE else "random"
        return (f"\n  (scene {k}, {kind}: {self.m} map lines, pairs (i, j) = {self.pairs},"
                f"\n   x_r = {fmt(self.x_r)}, lines = {fmt(self.lines)})")


# Hand-built scenes (their noise from a fixed seed, independent of the grading seed): one
# pairing (no cross terms), two lines at right angles seen from the identity pose, a line
# per quadrant from a turned robot, and a map whose lines are strongly correlated.
EDGE_SCENES = [
    ((0.5, 0.5, -0.4), [(1.0, 3.0)], 0.0),
    ((0.0, 0.0, 0.0), [(0.0, 4.0), (np.pi / 2, 3.0)], 0.0),
    ((1.0, -1.0, 3.6), [(0.4, 2.0), (2.1, 3.0), (3.6, 4.0), (5.3, 5.0)], 0.5),
    ((0.2, 0.1, 1.0), [(0.3, 3.0), (1.9, 2.5), (3.3, 4.0)], 0.9),
]
NE = len(EDGE_SCENES)


def _map_cov(rng: np.random.Generator, m: int, corr: float) -> np.ndarray:
    """A map covariance ``(2m, 2m)``: independent blocks plus a shared part of weight
    ``corr`` (the correlations SLAM leaves between features)."""
    C = scipy.linalg.block_diag(*[random_cov(rng, 2, 0.03) for _ in range(m)])
    A = rng.normal(0.0, 0.03, (2 * m, 2))
    return C + corr * A @ A.T


def _scene(rng: np.random.Generator, k: int, min_pairs: int = 1) -> _Scene:
    fixed = k < NE
    g = np.random.default_rng(800 + k) if fixed else rng
    while True:
        if fixed:
            pose, ls, corr = EDGE_SCENES[k]
            x_r, lines = np.array(pose), np.array(ls, dtype=float)
        else:
            m = int(rng.integers(2, 7))
            x_r = random_pose(rng, 2.0)
            lines = np.column_stack([rng.uniform(0, 2 * np.pi, m), rng.uniform(1, 8, m)])
            corr = float(rng.choice([0.0, 0.5, 1.0]))
        m = len(lines)
        C_r = random_cov(g, 3, 0.05)
        C_map = _map_cov(g, m, corr)
        fixed_map = StochasticMap()
        fixed_map.add(DiffDriveRobot("r", x_r, C_r))
        for f in range(m):
            fixed_map.add(ArLineFeature(f + 1, lines[f], C_map[2 * f:2 * f + 2, 2 * f:2 * f + 2]))
        C = fixed_map.C
        C[3:, 3:] = C_map
        fixed_map.set_state(fixed_map.x, C)
        lmap = localization_map(fixed_map, DiffDriveRobot("r", x_r, C_r))
        pred = predict_against_map(lmap, lmap.robot)
        obs = []
        seen = g.permutation(m)[: m if fixed else int(g.integers(1, m + 1))]
        for j in seen:
            Co = random_cov(g, 2, 0.02)
            zo = pred.feature(int(j))[0] + g.multivariate_normal(np.zeros(2), Co)
            zo[0] = (zo[0] + np.pi) % (2 * np.pi) - np.pi
            obs.append(ArLineFeature(None, zo, Co))
        obs = [obs[i] for i in g.permutation(len(obs))]
        pairings = list(match_nnsf(pred, obs, 0.999).pairings)
        if len(pairings) < min(min_pairs, m):
            if fixed:
                raise RuntimeError(f"hand-built scene {k} has too few pairings")
            continue
        pairings = [pairings[i] for i in g.permutation(len(pairings))]
        pairings = [Pairing(p.observation, p.feature, p.feature + 1, 0.0) for p in pairings]
        innov = innovation(lmap, pred, obs, pairings)
        H = np.vstack([pred.feature(p.feature)[2] for p in pairings])
        after = lmap.copy()
        update_pose(after, innov, obs, pred)
        feats = [pred.feature(j) for j in range(m)]
        return _Scene(x_r, C_r, lines, C_map, np.array([o.x for o in obs]),
                      np.array([o.C for o in obs]), np.array([f[2] for f in feats]),
                      np.array([f[3] for f in feats]),
                      [(p.observation, p.feature) for p in pairings], innov.nu.copy(),
                      innov.S.copy(), H, after.robot.x.copy(), after.robot.C.copy())


# ---------------------------------------------------------------- innovation_covariance
def _call_S(fn, sc: _Scene) -> np.ndarray:
    p = 2 * len(sc.pairs)
    return as_array(call(fn, sc.pairs, sc.C_r, sc.C_map, sc.C_obs, sc.H_r, sc.H_m), (p, p),
                    "innovation_covariance(...)")


def _S_parts(sc: _Scene, pairs=None, diag_only=False):
    """Robot term, map term and R of ``S`` for ``pairs`` ((i, j) per block)."""
    pairs = sc.pairs if pairs is None else pairs
    Hr = np.vstack([sc.H_r[j] for _, j in pairs])
    robot = Hr @ sc.C_r @ Hr.T
    b = len(pairs)
    mp = np.zeros((2 * b, 2 * b))
    for a, (_, ja) in enumerate(pairs):
        for c, (_, jc) in enumerate(pairs):
            if diag_only and a != c:
                continue
            Cac = sc.C_map[2 * ja:2 * ja + 2, 2 * jc:2 * jc + 2]
            mp[2 * a:2 * a + 2, 2 * c:2 * c + 2] = sc.H_m[ja] @ Cac @ sc.H_m[jc].T
    R = scipy.linalg.block_diag(*[sc.C_obs[i] for i, _ in pairs])
    return robot, mp, R


@ex.check("innovation_covariance", "S = H_r C_r H_rᵀ + H_m C_map H_mᵀ + R equals navbook's "
          "localization S, 4 hand-built + 30 random scenes", 4)
def _S(fn, rng):
    for k in range(NE + 30):
        sc = _scene(rng, k)
        S = _call_S(fn, sc)
        robot, mp, R = _S_parts(sc)
        assert_close(robot + mp + R, sc.S, "(grader) S", atol=1e-12, rtol=1e-9)
        by_i = [(i, i) for i, _ in sc.pairs] if max(i for i, _ in sc.pairs) < sc.m else None
        assert_close(S, sc.S, "S", atol=1e-12, rtol=1e-8, context=sc.context(k), hints=[
            ("the map's uncertainty is missing: in localization the map is known but not "
             "certain, S = H_r C_r H_rᵀ + H_m C_map H_mᵀ + R.", robot + R),
            ("the cross-covariances between the matched map features are missing: the map "
             "term's block (a, b) is H_m[j_a] C_map[j_a, j_b] H_m[j_b]ᵀ, off-diagonal "
             "blocks included (a SLAM map's features are correlated).",
             lambda sc=sc: sum(_S_parts(sc, diag_only=True))),
            ("R is missing from S: add the observations' covariances, block-diagonal.",
             robot + mp),
            ("the robot's uncertainty is missing: add H_r C_r H_rᵀ.", mp + R),
            ("H_r, H_m and C_map are indexed by the pair's feature j, C_obs by its "
             "observation i.",
             None if by_i is None else (lambda sc=sc, by_i=by_i: sum(_S_parts(sc, pairs=by_i)))),
        ])
        assert_covariance(S, "S", sc.context(k))


@ex.check("innovation_covariance", "no pairs: S of shape (0, 0)", 1)
def _S_empty(fn, rng):
    sc = _scene(rng, NE)
    as_array(call(fn, [], sc.C_r, sc.C_map, sc.C_obs, sc.H_r, sc.H_m), (0, 0),
             "innovation_covariance([], ...)")
    # and the same scene with its pairs: an empty array alone is no answer
    value_gate(_call_S(fn, sc), sc.S, "S", atol=1e-12, context=sc.context(NE))


# ---------------------------------------------------------------- pose_update
def _call_upd(fn, x_r, C_r, nu, S, H):
    out = call(fn, x_r, C_r, nu, S, H)
    if not isinstance(out, tuple | list) or len(out) != 2:
        fail("pose_update must return a tuple (x_new (3,), C_new (3, 3))")
    return as_array(out[0], (3,), "x_new"), as_array(out[1], (3, 3), "C_new")


def _wrong(x, C, nu, S, H) -> dict[str, object]:
    K = C @ H.T @ np.linalg.inv(S)
    return {
        "sign": lambda: (x - K @ nu, C + K @ H @ C),
        "plus": lambda: (x + K @ nu, C + K @ H @ C),
        "S": lambda: (x + C @ H.T @ S @ nu, C - C @ H.T @ S @ H @ C),
        "noS": lambda: (x + C @ H.T @ nu, C - C @ H.T @ H @ C),
    }


_HINTS = {
    "sign": "sign error: x_new = x_r + K ν (ν is observed − predicted).",
    "S": "you multiplied by S instead of S⁻¹: K = C_r Hᵀ S⁻¹.",
    "noS": "S⁻¹ is missing: the gain is K = C_r Hᵀ S⁻¹, not C_r Hᵀ.",
}
_C_HINTS = {**_HINTS,
            "sign": "the update removes uncertainty: C_new = C_r − K H C_r, not C_r + K H C_r.",
            "plus": "the update removes uncertainty: C_new = C_r − K H C_r, not C_r + K H C_r."}


def _pick(wrong, which):
    hints = _HINTS if which == 0 else _C_HINTS
    return [(hints[k], (lambda t=t: t()[which])) for k, t in wrong.items() if k in hints]


@ex.check("pose_update", "x_new = x_r + K ν, K = C_r Hᵀ S⁻¹, equals navbook.localization."
          "update_pose, 4 hand-built + 30 random scenes", 3)
def _upd_x(fn, rng):
    for k in range(NE + 30):
        sc = _scene(rng, k)
        xn, _ = _call_upd(fn, sc.x_r, sc.C_r, sc.nu, sc.S, sc.H)
        ctx = sc.context(k) + f"\n   nu = {fmt(sc.nu)}"
        assert_close(xn, sc.x_new, "x_new", atol=1e-10, rtol=1e-8, angular=[2],
                     labels=["x", "y", "θ"], context=ctx,
                     hints=_pick(_wrong(sc.x_r, sc.C_r, sc.nu, sc.S, sc.H), 0))


@ex.check("pose_update", "C_new = C_r − K H C_r equals navbook.localization.update_pose, "
          "symmetric PSD and smaller, 4 hand-built + 30 random scenes", 3)
def _upd_C(fn, rng):
    for k in range(NE + 30):
        sc = _scene(rng, k)
        _, Cn = _call_upd(fn, sc.x_r, sc.C_r, sc.nu, sc.S, sc.H)
        ctx = sc.context(k)
        assert_close(Cn, sc.C_new, "C_new", atol=1e-12, rtol=1e-7, context=ctx,
                     hints=_pick(_wrong(sc.x_r, sc.C_r, sc.nu, sc.S, sc.H), 1))
        assert_covariance(Cn, "C_new", ctx, tol=1e-8)
        if not np.all(np.diag(Cn) <= np.diag(sc.C_r) + 1e-12):
            fail(f"a variance of C_new grew: {fmt(np.diag(Cn))} vs {fmt(np.diag(sc.C_r))}{ctx}")


@ex.check("pose_update", "any H (p, 3) and SPD S, p = 1..8, and ν = 0 (no change of the "
          "mean): the EKF formulas", 2)
def _upd_dense(fn, rng):
    for k in range(31):
        p = 1 + k % 8
        x = random_pose(rng, 3.0)
        C = random_cov(rng, 3, 0.1)
        H = rng.normal(0, 1, (p, 3))
        S = H @ C @ H.T + random_cov(rng, p, 0.1)
        nu = np.zeros(p) if k == 30 else rng.normal(0, 0.3, p)
        K = np.linalg.solve(S, H @ C).T
        wx, wC = x + K @ nu, C - K @ H @ C
        xn, Cn = _call_upd(fn, x, C, nu, S, H)
        ctx = f"\n  (case {k}: p = {p}; x_r = {fmt(x)}, nu = {fmt(nu)},\n   H = {fmt(H)})"
        wrong = _wrong(x, C, nu, S, H)
        assert_close(xn, wx, "x_new", atol=1e-10, rtol=1e-8, angular=[2], context=ctx,
                     hints=_pick(wrong, 0))
        assert_close(Cn, wC, "C_new", atol=1e-12, rtol=1e-7, context=ctx,
                     hints=_pick(wrong, 1))
