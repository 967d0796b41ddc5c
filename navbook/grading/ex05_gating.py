"""Checks of exercise 5: Mahalanobis gating and the NNSF ambiguity rule (oracle: navbook.slam)."""

from __future__ import annotations

import numpy as np

from navbook.features import ArLineFeature, PointFeature
from navbook.grading.core import Exercise
from navbook.grading.tools import (
    _short,
    as_array,
    as_float,
    as_tuple,
    assert_close,
    call,
    fail,
    fmt,
    random_cov,
)
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import match_nnsf, predict_measurements
from navbook.stats import chi2inv
from navbook.stats import mahalanobis as nb_mahalanobis

EXERCISE = Exercise(
    key="ex05_gating",
    title="Mahalanobis gating and the nearest-neighbour standard filter",
    functions=("mahalanobis", "line_innovation", "match_nnsf"),
    forbidden=("navbook.stats.mahalanobis", "navbook.features.ArLineFeature.innovation",
               "navbook.features.Feature.innovation", "navbook.geometry.diffangleunwrap",
               "navbook.slam.match_nnsf", "navbook.extraction.mahalanobis_ar"),
)
ex = EXERCISE


# ---------------------------------------------------------------- mahalanobis
@ex.check("mahalanobis", "d = νᵀ S⁻¹ ν for 40 random ν, S of sizes 1..5", 2)
def _maha(fn, rng):
    edges = [(np.zeros(2), np.eye(2)), (np.array([2.0]), np.array([[4.0]])),
             (np.array([1.0, -2.0]), np.diag([0.5, 2.0])),
             (np.array([0.3, 0.1, -0.2]), np.array([[2.0, 0.5, 0.1], [0.5, 1.0, 0.2],
                                                     [0.1, 0.2, 0.7]]))]
    for k in range(len(edges) + 40):
        n = 1 + k % 5
        S = random_cov(rng, n, rng.uniform(0.05, 2.0))
        nu = rng.normal(0, 1, n) * np.sqrt(np.diag(S)) * rng.uniform(0.2, 3)
        if k < len(edges):
            nu, S = edges[k]
        got = as_float(call(fn, nu, S), "mahalanobis(nu, S)")
        want = nb_mahalanobis(nu, S)
        assert_close(got, want, "mahalanobis(nu, S)", rtol=1e-7, atol=1e-10,
                     context=f"\n  (case {k}: nu = {fmt(nu)}, S = {fmt(S)})", hints=[
                         ("you computed νᵀ S ν; the distance uses the inverse, νᵀ S⁻¹ ν "
                          "(the manual prints νᵀ S ν: an erratum).", float(nu @ S @ nu)),
                         ("that is the distance itself; return the *squared* distance "
                          "νᵀ S⁻¹ ν, compared with a χ² gate.", np.sqrt(want)),
                         ("S⁻¹ is missing: νᵀ ν.", float(nu @ nu)),
                     ])


# ---------------------------------------------------------------- line innovation
@ex.check("line_innovation", "observed − predicted (α, r), α difference in [−π, π], 60 cases", 2)
def _innov(fn, rng):
    # hand-built: differences in each quadrant, wrap-around from both sides, α outside the
    # principal range ("any range"), equal lines
    edges = [((0.3, 2.0), (0.1, 1.9)), ((2.0, 1.0), (0.3, 1.2)), ((0.1, 1.0), (2.9, 1.0)),
             ((3.5, 1.0), (0.5, 1.1)), ((-0.1, 2.0), (2 * np.pi - 0.05, 2.1)),
             ((2 * np.pi - 0.05, 2.0), (0.1, 2.1)), ((-3.0, 1.0), (8.0, 1.0)),
             ((9.0, 0.5), (-4.0, 0.4)), ((1.0, 1.0), (1.0, 1.0)), ((4.5, 3.0), (-1.7, 3.0))]
    for k in range(len(edges) + 60):
        zo = np.array([rng.uniform(-np.pi / 2, 3 * np.pi / 2), rng.uniform(0, 5)])
        zp = np.array([(zo[0] + rng.normal(0, 0.3)) % (2 * np.pi), zo[1] + rng.normal(0, 0.2)])
        if k < len(edges):
            zo, zp = np.array(edges[k][0]), np.array(edges[k][1])
        elif k % 3 == 0:  # a line near α = 0 seen on the other side of the wrap
            zo[0] = rng.uniform(-0.2, 0.0)
            zp[0] = rng.uniform(2 * np.pi - 0.2, 2 * np.pi)
        got = as_array(call(fn, zo, zp), (2,), "line_innovation(z_obs, z_pred)")
        want = ArLineFeature.innovation(zo, zp)
        raw = zo - zp
        assert_close(got, want, "line_innovation(z_obs, z_pred)", labels=["α", "r"],
                     atol=1e-10, context=f"\n  (case {k}: z_obs = {fmt(zo)}, z_pred = {fmt(zp)})",
                     hints=[("missing angle wrap: the α difference must be unwrapped into "
                             "[−π, π] (α and α ± 2π are the same direction).", raw),
                            ("sign error: the innovation is observed − predicted.", -want),
                            ])


# ---------------------------------------------------------------- NNSF
def _problem(rng: np.random.Generator):
    """Predicted points and observations with clear, ambiguous and new cases."""
    k = int(rng.integers(3, 8))
    zp = rng.uniform(-8, 8, (k, 2))
    Cp = np.array([random_cov(rng, 2, 0.08) for _ in range(k)])
    obs, Co = [], []
    for j in range(k):
        r = rng.random()
        if r < 0.5:      # a clear match
            obs.append(zp[j] + rng.normal(0, 0.05, 2))
        elif r < 0.7:    # two observations of one feature: ambiguous for the feature
            obs.append(zp[j] + rng.normal(0, 0.05, 2))
            obs.append(zp[j] + rng.normal(0, 0.05, 2))
    if k >= 2 and rng.random() < 0.6:   # two features close together, one observation
        zp[1] = zp[0] + rng.normal(0, 0.05, 2)
        obs.append(zp[0] + rng.normal(0, 0.02, 2))
    for _ in range(int(rng.integers(0, 3))):  # new ones far from everything
        obs.append(rng.uniform(-8, 8, 2) + np.array([30.0, 0.0]))
    order = rng.permutation(len(obs))
    zo = np.array(obs).reshape(-1, 2)[order]
    for _ in range(len(zo)):
        Co.append(random_cov(rng, 2, 0.08))
    return zo, np.array(Co).reshape(-1, 2, 2), zp, Cp


def _edge_scene(alpha: float):
    """A hand-built scene (S_ij = I): an observation whose distance lies between the gates
    of 1 and 2 degrees of freedom (a candidate), one between those of 2 and 3 (new), a
    feature that is the candidate of two observations and an observation with two
    candidates, all in the same scene."""
    g1, g2, g3 = (chi2inv(alpha, d) for d in (1, 2, 3))
    zp = np.array([[0.0, 0.0], [20.0, 0.0], [40.0, 0.0], [60.0, 0.0], [61.2, 0.0],
                   [-20.0, 5.0]])
    zo = np.array([[np.sqrt((g1 + g2) / 2), 0.0],          # between the 1- and 2-dof gates
                   [20.0, np.sqrt((g2 + g3) / 2)],         # between the 2- and 3-dof gates
                   [40.1, 0.0], [39.9, 0.1],               # two observations of feature 2
                   [60.6, 0.0],                            # two candidates: features 3, 4
                   [-20.0, 5.2],                           # a clear match
                   [100.0, 100.0]])                        # new
    Cp = np.repeat(0.5 * np.eye(2)[None], len(zp), axis=0)
    Co = np.repeat(0.5 * np.eye(2)[None], len(zo), axis=0)
    return zo, Co, zp, Cp


def _oracle(zo, Co, zp, Cp, alpha):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", np.zeros(3), np.zeros((3, 3))))
    for j in range(len(zp)):
        m.add(PointFeature(j + 1, zp[j], Cp[j]))
    pred = predict_measurements(m)
    obs = [PointFeature(i + 1, zo[i], Co[i]) for i in range(len(zo))]
    return match_nnsf(pred, obs, alpha)


def _is_int(v) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _norm(out):
    """``(pairs, new, ambiguous)`` as documented: a tuple of three lists, ``pairs`` a list of
    ``(i, j)`` tuples, ``new`` and ``ambiguous`` lists of int (sorted for comparison)."""
    out = as_tuple(out, 3, "match_nnsf must return three lists: (pairs, new, ambiguous)")
    for name, v in zip(("pairs", "new", "ambiguous"), out, strict=True):
        if type(v) is not list:
            fail(f"match_nnsf: {name} should be a list, got a {type(v).__name__}: "
                 f"{_short(v)}\n  Hint: build it with [] and .append(...), or list(...).")
    for p in out[0]:
        if type(p) is not tuple or len(p) != 2 or not all(_is_int(v) for v in p):
            fail(f"match_nnsf: every pair should be a tuple (i, j) of two ints, got "
                 f"{_short(p)}")
    for name, v in zip(("new", "ambiguous"), out[1:], strict=True):
        bad = [i for i in v if not _is_int(i)]
        if bad:
            fail(f"match_nnsf: {name} should be a list of int, got {_short(bad[0])}")
    pairs = sorted((int(i), int(j)) for i, j in out[0])
    new = sorted(int(i) for i in out[1])
    amb = sorted(int(i) for i in out[2])
    return pairs, new, amb


def _variants(D, gate):
    cand = D < gate
    po, pf = cand.sum(1), cand.sum(0)
    n = D.shape[0]
    out = {}
    greedy = [(i, int(np.argmin(np.where(cand[i], D[i], np.inf)))) for i in range(n) if po[i]]
    out["greedy"] = (sorted(greedy), [i for i in range(n) if not po[i]], [])
    obs_only = [(i, int(np.flatnonzero(cand[i])[0])) for i in range(n) if po[i] == 1]
    out["obs_only"] = (obs_only, [i for i in range(n) if not po[i]],
                       [i for i in range(n) if po[i] > 1])
    good = [(i, int(np.flatnonzero(cand[i])[0])) for i in range(n)
            if po[i] == 1 and pf[np.flatnonzero(cand[i])[0]] == 1]
    matched = {i for i, _ in good}
    out["amb_new"] = (good, [i for i in range(n) if i not in matched], [])
    return out


@ex.check("match_nnsf", "pairs, new and ambiguous observations of 40 scenes", 4)
def _nnsf(fn, rng):
    for k in range(2 + 40):
        if k < 2:  # the hand-built scenes first, drawing nothing (their answers may show)
            alpha = (0.95, 0.99)[k]
            zo, Co, zp, Cp = _edge_scene(alpha)
        else:
            zo, Co, zp, Cp = _problem(rng)
            alpha = float(rng.choice([0.95, 0.99]))
        res = _oracle(zo, Co, zp, Cp, alpha)
        want = (sorted((p.observation, p.feature) for p in res.pairings), sorted(res.new),
                sorted(res.ambiguous))
        got = _norm(call(fn, zo, Co, zp, Cp, alpha))
        if got == want:
            continue
        D = res.distances
        gate = chi2inv(alpha, 2)
        var = _variants(D, gate)
        wrong_gate = _variants(D, chi2inv(1 - alpha, 2))["amb_new"]
        if got[0] == want[0]:
            hint = ("ambiguous observations are dropped, not new: only an observation with no "
                    "candidate at all is a new feature." if got[1] == var["amb_new"][1] else
                    "the pairs are right; an observation with no candidate is new, one with "
                    "candidates but no accepted pairing is ambiguous.")
        elif got[0] == var["greedy"][0]:
            hint = ("an observation with several candidates, or a feature with several "
                    "candidate observations, is ambiguous: do not pair it with the nearest "
                    "one, drop it.")
        elif got[0] == var["obs_only"][0]:
            hint = ("a pairing also needs the *feature* to have exactly one candidate "
                    "observation (count candidates per column too).")
        elif got[0] == wrong_gate[0]:
            hint = "the gate is chi2inv(alpha, 2) (e.g. 5.99 for alpha = 0.95), not 1 − alpha."
        else:
            hint = ("a candidate is d_ij < chi2inv(alpha, 2) with S_ij = C_obs,i + C_pred,j; "
                    "accept it only if it is the only candidate of its row and of its column.")
        with np.printoptions(precision=2, suppress=True, linewidth=150):
            Dt = np.array2string(np.where(np.isfinite(D), D, -1), separator=", ")
        fail(f"match_nnsf (alpha = {alpha}) returned\n    pairs {got[0]}, new {got[1]}, "
             f"ambiguous {got[2]}\n  expected\n    pairs {want[0]}, new {want[1]}, "
             f"ambiguous {want[2]}\n  distances d_ij (rows: observations, gate "
             f"{gate:.3f}):\n{Dt}\n  (case {k})\n  Hint: {hint}")


@ex.check("match_nnsf", "no observations, or no predicted features", 1)
def _nnsf_empty(fn, rng):
    zp = rng.uniform(-5, 5, (3, 2))
    Cp = np.array([random_cov(rng, 2) for _ in range(3)])
    got = _norm(call(fn, np.zeros((0, 2)), np.zeros((0, 2, 2)), zp, Cp, 0.95))
    if got != ([], [], []):
        fail(f"with no observations, match_nnsf should return ([], [], []), got {got}")
    zo = rng.uniform(-5, 5, (2, 2))
    Co = np.array([random_cov(rng, 2) for _ in range(2)])
    got = _norm(call(fn, zo, Co, np.zeros((0, 2)), np.zeros((0, 2, 2)), 0.95))
    if got != ([], [0, 1], []):
        fail(f"with an empty map every observation is new: expected ([], [0, 1], []), got {got}")
