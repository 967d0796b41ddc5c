"""Checks of exercise 7: the stacked EKF update (oracle: navbook.slam.estimate, filterpy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter

from navbook.features import ArLineFeature
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    as_array,
    as_tuple,
    assert_close,
    assert_covariance,
    call,
    fail,
    fmt,
    random_cov,
    random_pose,
    value_gate,
)
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import MeasurementPrediction, Pairing, estimate, match_nnsf, predict_measurements

EXERCISE = Exercise(
    key="ex07_update",
    title="The stacked EKF update of the map",
    functions=("stack_measurements", "stack_update"),
    forbidden=("navbook.slam.estimate", "navbook.slam._stack", "navbook.slam._update_filterpy",
               "navbook.slam.slam_step", "navbook.slam.run_slam",
               # filterpy does the update too (hidden from the sandbox: the static scan follows
               # navbook imports only)
               "filterpy.kalman.ExtendedKalmanFilter.update",
               "filterpy.kalman.KalmanFilter.update", "filterpy.kalman.update",
               "filterpy.kalman.kalman_filter.update"),
    allowed_modules=("navbook.geometry",),
)
ex = EXERCISE


# ---------------------------------------------------------------- scenes
@dataclass
class _Scene:
    """A robot and ``m`` (α, r) lines, observations, and the NNSF's pairings."""

    M: StochasticMap
    pred: MeasurementPrediction
    obs: list[ArLineFeature]
    pairings: list[Pairing]
    x: np.ndarray
    C: np.ndarray
    z_obs: np.ndarray      # (k, 2)
    C_obs: np.ndarray      # (k, 2, 2)
    z_pred: np.ndarray     # (m, 2)
    H_r: np.ndarray        # (m, 2, 3)
    H_m: np.ndarray        # (m, 2, 2)

    @property
    def n(self) -> int:
        return self.x.size

    @property
    def m(self) -> int:
        return (self.x.size - 3) // 2

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return [(p.observation, p.feature) for p in self.pairings]

    @property
    def angular(self) -> list[int]:
        """θ and every α of the state (compared modulo 2π: wrapping them is tolerated)."""
        return [2, *range(3, self.n, 2)]

    def context(self, k: int) -> str:
        return (f"\n  (scene {k}: {self.m} line features, n = {self.n}, pairs (i, j) = "
                f"{self.pairs},\n   z_obs = {fmt(self.z_obs)},\n   z_pred = {fmt(self.z_pred)})")


# Hand-built scenes every scene-based check runs first (their noise from a fixed seed, so
# they do not depend on the grading seed): lines just either side of α = 0 seen from the
# identity pose (the α difference wraps both ways), one line per quadrant from a turned
# robot, α exactly 0 and π, and a single pairing.
EDGE_SCENES = [
    ((0.0, 0.0, 0.0), [(0.01, 3.0), (2 * np.pi - 0.01, 5.0), (np.pi / 2, 2.0)]),
    ((1.0, -1.0, 3.6), [(0.4, 2.0), (2.1, 3.0), (3.6, 4.0), (5.3, 5.0)]),
    ((0.0, 0.0, 0.0), [(np.pi, 4.0), (0.0, 6.0)]),
    ((0.5, 0.5, -0.4), [(1.0, 3.0)]),
]
NE = len(EDGE_SCENES)


def _scene_k(rng: np.random.Generator, k: int, min_pairs: int = 2) -> _Scene:
    """Scene ``k``: a hand-built one for ``k < NE``, else a random one."""
    if k < NE:
        pose, lines = EDGE_SCENES[k]
        return _scene(np.random.default_rng(1000 + k), min(min_pairs, len(lines)),
                      pose=np.array(pose), lines=np.array(lines))
    return _scene(rng, min_pairs)


def _scene(rng: np.random.Generator, min_pairs: int = 2, pose: np.ndarray | None = None,
           lines: np.ndarray | None = None) -> _Scene:
    """Observations of a random subset of the map's lines (α in [−π, π), as extracted,
    while predictions have α in [0, 2π): many pairs need the unwrap), one far-away new
    line now and then, matched by navbook's NNSF; the pairings in a random order. With
    ``pose`` and ``lines`` given, those are the robot and the map, every line observed."""
    fixed = lines is not None
    while True:
        m = int(rng.integers(2, 7)) if not fixed else len(lines)
        n = 3 + 2 * m
        if not fixed:
            lines = np.column_stack([rng.uniform(0, 2 * np.pi, m), rng.uniform(1, 8, m)])
            pose = random_pose(rng, 2.0)
        x = np.concatenate([pose, lines.ravel()])
        C = random_cov(rng, n, 0.03)
        M = StochasticMap()
        M.add(DiffDriveRobot("r", x[:3], C[:3, :3]))
        for f in range(m):
            s = slice(3 + 2 * f, 5 + 2 * f)
            M.add(ArLineFeature(f + 1, x[s], C[s, s]))
        M.set_state(x, C)
        pred = predict_measurements(M)
        obs = []
        for j in rng.permutation(m)[: m if fixed else int(rng.integers(2, m + 1))]:
            Co = random_cov(rng, 2, 0.02)
            zo = pred.feature(int(j))[0] + rng.multivariate_normal(np.zeros(2), Co)
            zo[0] = (zo[0] + np.pi) % (2 * np.pi) - np.pi
            obs.append(ArLineFeature(None, zo, Co))
        for _ in range(int(rng.integers(0, 2))):
            obs.append(ArLineFeature(None, [rng.uniform(-np.pi, np.pi), rng.uniform(15, 20)],
                                     random_cov(rng, 2, 0.02)))
        obs = [obs[i] for i in rng.permutation(len(obs))]
        pairings = list(match_nnsf(pred, obs, 0.99).pairings)
        if len(pairings) < min_pairs:
            continue
        pairings = [pairings[i] for i in rng.permutation(len(pairings))]
        feats = [pred.feature(j) for j in range(m)]
        return _Scene(M, pred, obs, pairings, x, C,
                      np.array([o.x for o in obs]), np.array([o.C for o in obs]),
                      np.array([f[0] for f in feats]), np.array([f[2] for f in feats]),
                      np.array([f[3] for f in feats]))


def _expected(sc: _Scene) -> tuple[np.ndarray, ...]:
    """``ν, R, H`` of the scene's pairings (in their order) and navbook's updated ``x, C``."""
    M = sc.M.copy()
    nu = estimate(M, sc.pred, sc.obs, sc.pairings)
    R = scipy.linalg.block_diag(*[sc.obs[p.observation].C for p in sc.pairings])
    H = np.zeros((nu.size, sc.n))
    for b, p in enumerate(sc.pairings):
        _, _, Hr, Hm, idx = sc.pred.feature(p.feature)
        H[2 * b:2 * b + 2, 0:3] = Hr
        H[2 * b:2 * b + 2, idx] = Hm
    return nu, R, H, M.x.copy(), M.C.copy()


# ---------------------------------------------------------------- stack_measurements
def _unpack_stack(out, p: int, n: int):
    out = as_tuple(out, 3, "stack_measurements must return (nu (p,), R (p, p), H (p, n))")
    return (as_array(out[0], (p,), "nu"), as_array(out[1], (p, p), "R"),
            as_array(out[2], (p, n), "H"))


def _call_stack(fn, sc: _Scene):
    p = 2 * len(sc.pairings)
    return _unpack_stack(call(fn, sc.pairs, sc.z_obs, sc.C_obs, sc.z_pred, sc.H_r, sc.H_m,
                              sc.n), p, sc.n)


@ex.check("stack_measurements", "ν: observed − predicted per pair, α unwrapped, pair order, "
          "30 scenes", 2)
def _nu(fn, rng):
    for k in range(NE + 30):
        sc = _scene_k(rng, k)
        nu, _, _ = _call_stack(fn, sc)
        want = _expected(sc)[0]
        pairs = sc.pairs
        raw = np.concatenate([sc.z_obs[i] - sc.z_pred[j] for i, j in pairs])

        def by_i(sc=sc, pairs=pairs):
            return np.concatenate([ArLineFeature.innovation(sc.z_obs[i], sc.z_pred[i])
                                   for i, _ in pairs])

        by_feature = sorted(range(len(pairs)), key=lambda b: pairs[b][1])
        sorted_nu = want.reshape(-1, 2)[by_feature].ravel()
        assert_close(nu, want, "nu", atol=1e-10, context=sc.context(k), hints=[
            ("missing angle wrap: the α difference must be unwrapped into [−π, π] "
             "(α and α ± 2π are the same direction; extracted lines have α in [−π, π), "
             "predicted ones in [0, 2π)).", raw),
            ("sign error: the innovation is observed − predicted, z_obs[i] − z_pred[j].",
             -want),
            ("z_pred is indexed by the pair's feature j, z_obs by its observation i.", by_i),
            ("stack the blocks in the order of the pairs as given, not sorted by feature.",
             sorted_nu),
        ])


@ex.check("stack_measurements", "R: block-diagonal of the paired observations' covariances, "
          "30 scenes", 1)
def _R(fn, rng):
    for k in range(NE + 30):
        sc = _scene_k(rng, k)
        _, R, _ = _call_stack(fn, sc)
        want = _expected(sc)[1]
        assert_close(R, want, "R", atol=1e-14, rtol=1e-10, context=sc.context(k), hints=[
            ("R must hold each observation's full 2×2 covariance, its off-diagonal entries "
             "(the α–r correlation) included.", np.diag(np.diag(want))),
            ("R's block b is the covariance of the pair's observation i, C_obs[i], not "
             "C_obs[j].",
             lambda sc=sc: scipy.linalg.block_diag(*[sc.C_obs[j] for _, j in sc.pairs])),
        ])


@ex.check("stack_measurements", "H: H_r at the robot's columns 0:3, H_m at the feature's "
          "3+2j:5+2j, 30 scenes", 2)
def _H(fn, rng):
    for k in range(NE + 30):
        sc = _scene_k(rng, k)
        _, _, H = _call_stack(fn, sc)
        want = _expected(sc)[2]
        pairs = sc.pairs

        def variant(col, robot=True, tr=False, pairs=pairs, sc=sc, want=want):
            W = np.zeros_like(want)
            for b, (i, j) in enumerate(pairs):
                rows = slice(2 * b, 2 * b + 2)
                if robot:
                    W[rows, 0:3] = sc.H_r[j]
                c = col(i, j)
                W[rows, c:c + 2] = sc.H_m[j].T if tr else sc.H_m[j]
            return W

        assert_close(H, want, "H", atol=1e-12, rtol=1e-9, context=sc.context(k), hints=[
            ("feature j occupies the state's columns 3+2j and 4+2j: the robot's three "
             "columns come first.", lambda: variant(lambda i, j: 2 * j)),
            ("H_r is missing: every row block also depends on the robot pose (columns 0:3).",
             lambda: variant(lambda i, j: 3 + 2 * j, robot=False)),
            ("H_m is transposed.", lambda: variant(lambda i, j: 3 + 2 * j, tr=True)),
            ("the columns are those of the pair's feature j, not of its observation i.",
             lambda: variant(lambda i, j: 3 + 2 * i)),
        ])


@ex.check("stack_measurements", "no pairs: ν (0,), R (0, 0), H (0, n)", 1)
def _empty(fn, rng):
    sc = _scene(rng)
    _unpack_stack(call(fn, [], sc.z_obs, sc.C_obs, sc.z_pred, sc.H_r, sc.H_m, sc.n), 0, sc.n)
    # and the same scene with its pairs: empty arrays alone are no answer
    got = _call_stack(fn, sc)
    for g, w, name in zip(got, _expected(sc)[:3], ("nu", "R", "H"), strict=True):
        value_gate(g, w, name, atol=1e-9, angular=None, context=sc.context(0))


# ---------------------------------------------------------------- stack_update
def _unpack_update(out, n: int):
    out = as_tuple(out, 2, "stack_update must return (x_new (n,), C_new (n, n))")
    return as_array(out[0], (n,), "x_new"), as_array(out[1], (n, n), "C_new")


def _wrong(x, C, nu, R, H, blocks: int | None = None) -> dict[str, tuple]:
    """Updated ``(x, C)`` of known mistakes, each a thunk (some may be singular)."""
    inv = np.linalg.inv
    S = H @ C @ H.T + R
    K = C @ H.T @ inv(S)

    def with_gain(G):
        return lambda: (x + G() @ nu, C - G() @ H @ C)

    out = {
        "noR": with_gain(lambda: C @ H.T @ inv(H @ C @ H.T)),
        "S": with_gain(lambda: C @ H.T @ S),
        "noS": with_gain(lambda: C @ H.T),
        "sign": lambda: (x - K @ nu, C + K @ H @ C),
        "plus": lambda: (x + K @ nu, C + K @ H @ C),
    }
    if blocks:
        Sb = scipy.linalg.block_diag(*[S[b:b + blocks, b:b + blocks]
                                       for b in range(0, S.shape[0], blocks)])
        out["block"] = with_gain(lambda: C @ H.T @ inv(Sb))

        def robot_only():
            xr, Cr = x.copy(), C.copy()
            xr[:3] += (K @ nu)[:3]
            Cr[:3, :3] -= (K @ H @ C)[:3, :3]
            return xr, Cr

        out["robot"] = robot_only
    return out


_X_HINTS = {
    "noR": "R is missing from S = H C Hᵀ + R (the observations' own uncertainty).",
    "S": "you multiplied by S instead of S⁻¹: K = C Hᵀ S⁻¹.",
    "noS": "S⁻¹ is missing: the gain is K = C Hᵀ S⁻¹, not C Hᵀ.",
    "sign": "sign error: x_new = x + K ν (ν is observed − predicted).",
    "block": ("S⁻¹ must be the inverse of the whole stacked S, not of its diagonal blocks one "
              "pairing at a time: the off-diagonal blocks H_a C H_bᵀ couple the pairings "
              "through the robot and the features' correlations."),
    "robot": ("only the robot's entries changed: the features are updated too. K = C Hᵀ S⁻¹ "
              "has a row for every entry of the state, and C_new = C − K H C is the whole "
              "matrix (the cross-covariances carry the observation to every feature)."),
}
_C_HINTS = {**_X_HINTS,
            "plus": "the update removes uncertainty: C_new = C − K H C, not C + K H C.",
            "sign": "the update removes uncertainty: C_new = C − K H C, not C + K H C."}


def _pick(wrong: dict, which: int) -> list[tuple[str, object]]:
    hints = _X_HINTS if which == 0 else _C_HINTS
    return [(hints[k], (lambda t=t: t()[which])) for k, t in wrong.items() if k in hints]


def _map_case(fn, rng, k: int = NE):
    sc = _scene_k(rng, k)
    nu, R, H, wx, wC = _expected(sc)
    xn, Cn = _unpack_update(call(fn, sc.x, sc.C, nu, R, H), sc.n)
    return sc, nu, R, H, wx, wC, xn, Cn


@ex.check("stack_update", "x_new = x + K ν equals navbook.slam.estimate, 30 map scenes", 2)
def _upd_x(fn, rng):
    for k in range(NE + 30):
        sc, nu, R, H, wx, wC, xn, Cn = _map_case(fn, rng, k)
        assert_close(xn, wx, "x_new", atol=1e-9, rtol=1e-8, angular=sc.angular,
                     context=sc.context(k),
                     hints=_pick(_wrong(sc.x, sc.C, nu, R, H, blocks=2), 0))


@ex.check("stack_update", "C_new = C − K H C equals navbook.slam.estimate, 30 map scenes", 2)
def _upd_C(fn, rng):
    for k in range(NE + 30):
        sc, nu, R, H, wx, wC, xn, Cn = _map_case(fn, rng, k)
        assert_close(Cn, wC, "C_new", atol=1e-11, rtol=1e-7, context=sc.context(k),
                     hints=_pick(_wrong(sc.x, sc.C, nu, R, H, blocks=2), 1))


def _filterpy(x, C, nu, R, H):
    ekf = ExtendedKalmanFilter(dim_x=x.size, dim_z=nu.size)
    ekf.x = x.copy()
    ekf.P = C.copy()
    ekf.update(nu, HJacobian=lambda _x: H, Hx=lambda _x: np.zeros(nu.size), R=R)
    return np.asarray(ekf.x, float).reshape(-1), np.asarray(ekf.P, float)


@ex.check("stack_update", "any H (p, n) and SPD R, p = 1..n: filterpy's "
          "ExtendedKalmanFilter.update (Joseph form), 30 cases", 2)
def _upd_dense(fn, rng):
    for k in range(30):
        n = int(rng.integers(3, 11))
        p = int(rng.integers(1, n + 1))
        x = rng.normal(0, 1, n)
        C = random_cov(rng, n, 0.1)
        H = rng.normal(0, 1, (p, n))
        R = random_cov(rng, p, 0.1)
        nu = rng.normal(0, 0.3, p)
        xn, Cn = _unpack_update(call(fn, x, C, nu, R, H), n)
        wx, wC = _filterpy(x, C, nu, R, H)
        ctx = (f"\n  (case {k}: n = {n}, p = {p}; x = {fmt(x)}, nu = {fmt(nu)},\n   H = {fmt(H)},"
               f"\n   R = {fmt(R)})")
        wrong = _wrong(x, C, nu, R, H)
        assert_close(xn, wx, "x_new", atol=1e-9, rtol=1e-8, angular=[2], context=ctx,
                     hints=_pick(wrong, 0))
        assert_close(Cn, wC, "C_new", atol=1e-11, rtol=1e-7, context=ctx, hints=_pick(wrong, 1))


@ex.check("stack_update", "C_new symmetric PSD, trace and every variance not larger, "
          "20 map scenes", 1)
def _upd_psd(fn, rng):
    for k in range(NE + 20):
        sc, nu, R, H, wx, wC, xn, Cn = _map_case(fn, rng, k)
        ctx = sc.context(k)
        value_gate(xn, wx, "x_new", angular=[2], context=ctx)
        value_gate(Cn, wC, "C_new", atol=1e-11, context=ctx)
        assert_covariance(Cn, "C_new", ctx)
        tr0, tr1 = float(np.trace(sc.C)), float(np.trace(Cn))
        if not tr1 < tr0:
            fail(f"trace(C_new) = {tr1:.6g} is not smaller than trace(C) = {tr0:.6g}: an "
                 f"update removes uncertainty, C_new = C − K H C (K H C is PSD){ctx}")
        grow = np.diag(Cn) - np.diag(sc.C)
        i = int(np.argmax(grow))
        if grow[i] > 1e-12 * float(np.abs(sc.C).max()):
            fail(f"the variance C_new[{i}, {i}] = {Cn[i, i]:.6g} is larger than before, "
                 f"{sc.C[i, i]:.6g}: no variance grows in an update{ctx}")


@ex.check("stack_update", "invariant to the order of the stacked pairings, 20 map scenes", 1)
def _upd_order(fn, rng):
    for k in range(NE + 20):
        sc, nu, R, H, wx, wC, xn, Cn = _map_case(fn, rng, k)
        value_gate(xn, wx, "x_new", angular=[2], context=sc.context(k))
        value_gate(Cn, wC, "C_new", atol=1e-11, context=sc.context(k))
        nb = nu.size // 2
        perm = rng.permutation(nb)
        while nb > 1 and (perm == np.arange(nb)).all():
            perm = rng.permutation(nb)
        rows = np.concatenate([[2 * b, 2 * b + 1] for b in perm])
        xp, Cp = _unpack_update(call(fn, sc.x, sc.C, nu[rows], R[np.ix_(rows, rows)],
                                     H[rows]), sc.n)
        why = (f"\n  stack_update gave another result with the pairings stacked in the order "
               f"{perm.tolist()} (rows of ν and H, rows and columns of R permuted alike): the "
               f"stacked update must not depend on the order of its blocks")
        assert_close(xp, xn, "x_new (pairings reordered)", atol=1e-10, rtol=1e-9,
                     context=sc.context(k) + why)
        assert_close(Cp, Cn, "C_new (pairings reordered)", atol=1e-12, rtol=1e-8,
                     context=sc.context(k) + why)
