"""Joint compatibility branch and bound (JCBB, Neira & Tardós 2001).

Toolbox counterpart: none (the toolbox has NNSF only, :func:`navbook.slam.match_nnsf`).
NNSF judges every pairing on its own; when two observations could each be two features,
its conservative rule drops both. JCBB judges a *hypothesis* — one map feature or none
for every observation — as a whole: the stacked innovation ``ν_H`` of all its pairings
has the covariance ``S_H = H_H C H_Hᵀ + R_H`` *with* the correlations between the
pairings (they share the robot), and the hypothesis is jointly compatible when its joint
NIS ``ν_Hᵀ S_H⁻¹ ν_H < chi2inv(alpha, dim ν_H)``. Among the jointly compatible
hypotheses JCBB takes one with the most pairings, the smallest joint NIS breaking ties
(branches that can at best tie are cut once their joint NIS, which adding pairings
never lowers, reaches the best one).

The search (:func:`jcbb`) is depth first over the observations, each either paired
with one of its individually compatible features (``d_ij < chi2inv(alpha, dim)``, the
candidates of :func:`navbook.slam.match_nnsf`) not yet taken, or left unpaired; a branch
is cut when even pairing every remaining observation cannot beat the best hypothesis
found (the bound), or when it is not jointly compatible (a subset of a jointly
compatible hypothesis need not be one, but JCBB's pruning assumes it, as the paper
does). ``max_nodes`` bounds the work of one step: when the budget is spent, the best
hypothesis so far is returned (and :attr:`JcbbResult.complete` says so).

``run_slam(..., associate="jcbb")`` (CLI ``navbook slam --associate jcbb``) uses it;
observations without any candidate are new features, as with NNSF; those with
candidates that the chosen hypothesis leaves unpaired are dropped (ambiguous).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from navbook.slam import Matching, Pairing, match_nnsf, register_association
from navbook.stats import chi2inv

if TYPE_CHECKING:
    from collections.abc import Sequence

    from navbook.features import Feature
    from navbook.io import Experiment, Step
    from navbook.map import StochasticMap
    from navbook.slam import MeasurementPrediction

__all__ = ["JcbbResult", "jcbb", "joint_nis", "JointCompatibility", "match_jcbb",
           "DEFAULT_MAX_NODES"]

#: Default node budget of one step's search.
DEFAULT_MAX_NODES = 20000


class JointCompatibility:
    """The stacked innovations and their joint covariance of every candidate pairing.

    For the ``q`` candidate pairs ``(i, j)`` the innovation rows ``ν_p`` and the
    Jacobian rows ``H_p`` (robot and feature columns) are formed once;
    ``S_pq = H_p C H_qᵀ + [i_p = i_q] R_i``. A hypothesis is a set of pairs with
    distinct observations and distinct features; its joint NIS uses the sub-blocks.

    Parameters
    ----------
    m : StochasticMap
        The map the prediction was made from (before the update).
    prediction : MeasurementPrediction
    observations : sequence of Feature
    pairs : sequence of (int, int)
        ``(observation, feature position)`` candidates.
    """

    def __init__(self, m: StochasticMap, prediction: MeasurementPrediction,
                 observations: Sequence[Feature], pairs: Sequence[tuple[int, int]]) -> None:
        self.pairs = [(int(i), int(j)) for i, j in pairs]
        nus, rows, cols_all = [], [], []
        self.rows: list[slice] = []
        r0 = 0
        for i, j in self.pairs:
            obs = observations[i]
            z, _, Hr, Hm, idx = prediction.feature(j)
            nus.append(type(obs).innovation(obs.x, z))
            rows.append((Hr, Hm, idx))
            cols_all.extend(int(c) for c in idx)
            d = len(z)
            self.rows.append(slice(r0, r0 + d))
            r0 += d
        cols = np.array(sorted({0, 1, 2, *cols_all}), dtype=np.intp)
        where = {int(c): k for k, c in enumerate(cols)}
        H = np.zeros((r0, cols.size))
        R = np.zeros((r0, r0))
        for (Hr, Hm, idx), sl in zip(rows, self.rows, strict=True):
            H[sl, 0:3] = Hr                 # cols 0, 1, 2 are the robot
            H[sl, [where[int(c)] for c in idx]] = Hm
        for p, (i, _j) in enumerate(self.pairs):
            for q, (i2, _j2) in enumerate(self.pairs):
                if i == i2:
                    R[self.rows[p], self.rows[q]] = observations[i].C
        self.nu = np.concatenate(nus) if nus else np.zeros(0)
        S = H @ m.C[np.ix_(cols, cols)] @ H.T + R
        self.S = 0.5 * (S + S.T)

    def nis(self, hypothesis: Sequence[int]) -> float:
        """Joint NIS ``ν_Hᵀ S_H⁻¹ ν_H`` of pairs ``hypothesis`` (positions in
        :attr:`pairs`); ``inf`` when ``S_H`` is not positive definite."""
        if not hypothesis:
            return 0.0
        r = np.concatenate([np.arange(self.rows[p].start, self.rows[p].stop)
                            for p in hypothesis])
        try:
            L = np.linalg.cholesky(self.S[np.ix_(r, r)])
        except np.linalg.LinAlgError:
            return float("inf")
        w = np.linalg.solve(L, self.nu[r])
        return float(w @ w)

    def dof(self, hypothesis: Sequence[int]) -> int:
        return int(sum(self.rows[p].stop - self.rows[p].start for p in hypothesis))


def joint_nis(m: StochasticMap, prediction: MeasurementPrediction,
              observations: Sequence[Feature], pairs: Sequence[tuple[int, int]]
              ) -> tuple[float, int]:
    """The joint NIS of one hypothesis and its degrees of freedom.

    Parameters
    ----------
    pairs : sequence of (int, int)
        ``(observation, feature position)`` pairs of the hypothesis.

    Returns
    -------
    (float, int)
        ``ν_Hᵀ S_H⁻¹ ν_H`` and ``dim ν_H``; the hypothesis is jointly compatible when the
        first is below ``chi2inv(alpha, second)``.
    """
    jc = JointCompatibility(m, prediction, observations, pairs)
    h = list(range(len(pairs)))
    return jc.nis(h), jc.dof(h)


@dataclass
class JcbbResult:
    """The best hypothesis of :func:`jcbb`.

    Attributes
    ----------
    pairs : list of (int, int)
        ``(observation, feature position)``, in observation order.
    nis : float
        Its joint NIS.
    nodes : int
        Search nodes visited.
    complete : bool
        Whether the search ended before the node budget.
    """

    pairs: list[tuple[int, int]]
    nis: float
    nodes: int
    complete: bool


def jcbb(m: StochasticMap, prediction: MeasurementPrediction,
         observations: Sequence[Feature], candidates: NDArray[np.bool_], alpha: float,
         *, max_nodes: int = DEFAULT_MAX_NODES) -> JcbbResult:
    """Joint compatibility branch and bound (Neira & Tardós 2001).

    Parameters
    ----------
    m : StochasticMap
    prediction : MeasurementPrediction
    observations : sequence of Feature
    candidates : ndarray of bool, shape (n_obs, n_features)
        Individual compatibility (:attr:`navbook.slam.Matching.candidates`).
    alpha : float
        Confidence level of the joint gate ``chi2inv(alpha, dim ν_H)``.
    max_nodes : int
        Node budget.

    Returns
    -------
    JcbbResult
    """
    cand = np.asarray(candidates, dtype=bool)
    obs_list = [i for i in range(cand.shape[0]) if cand[i].any()]
    pairs = [(i, int(j)) for i in obs_list for j in np.flatnonzero(cand[i])]
    if not pairs:
        return JcbbResult([], 0.0, 0, True)
    jc = JointCompatibility(m, prediction, observations, pairs)
    options: dict[int, list[int]] = {i: [] for i in obs_list}
    for p, (i, _j) in enumerate(pairs):
        options[i].append(p)
    # try the individually nearest candidates first: good hypotheses early, tight bounds
    for i in obs_list:
        options[i].sort(key=lambda p: jc.nis([p]))
    n = len(obs_list)
    gates: dict[int, float] = {}
    best: list[Any] = [[], float("inf")]
    nodes = 0

    def gate(dof: int) -> float:
        if dof not in gates:
            gates[dof] = chi2inv(alpha, dof)
        return gates[dof]

    def promising(k_max: int, v: float) -> bool:
        """Whether a branch that can reach ``k_max`` pairings with a joint NIS of at
        least ``v`` (adding pairings never lowers it) can beat the best so far."""
        kb = len(best[0])
        return k_max > kb or (k_max == kb and kb > 0 and v < best[1])

    def search(level: int, hyp: list[int], v: float, used: set[int]) -> None:
        nonlocal nodes
        if nodes >= max_nodes:
            return
        nodes += 1
        if level == n:
            if promising(len(hyp), v):
                best[0], best[1] = list(hyp), v
            return
        i = obs_list[level]
        rest = n - level - 1
        for p in options[i]:
            j = pairs[p][1]
            if j in used:
                continue
            if not promising(len(hyp) + 1 + rest, v):
                break                           # the bound: cannot beat the best
            h2 = hyp + [p]
            v2 = jc.nis(h2)
            if v2 < gate(jc.dof(h2)) and promising(len(h2) + rest, v2):
                used.add(j)
                search(level + 1, h2, v2, used)
                used.discard(j)
        if promising(len(hyp) + rest, v):
            search(level + 1, hyp, v, used)     # observation i unpaired

    search(0, [], 0.0, set())
    out = sorted(pairs[p] for p in best[0])
    return JcbbResult(out, best[1] if best[0] else 0.0, nodes, nodes < max_nodes)


def match_jcbb(m: StochasticMap, prediction: MeasurementPrediction,
               observations: Sequence[Feature], step: Step | None, alpha: float, *,
               max_nodes: int = DEFAULT_MAX_NODES) -> Matching:
    """JCBB as a data association for :func:`navbook.slam.slam_step`
    (:data:`navbook.slam.Associate`).

    Individual compatibility and the distance table come from
    :func:`navbook.slam.match_nnsf` with the same ``alpha``; observations with no
    candidate are new; those with candidates that the best jointly compatible
    hypothesis leaves unpaired are ambiguous (dropped).

    Returns
    -------
    navbook.slam.Matching
    """
    nn = match_nnsf(prediction, observations, alpha)
    assert nn.candidates is not None and nn.distances is not None
    res = jcbb(m, prediction, observations, nn.candidates, alpha, max_nodes=max_nodes)
    paired = {i for i, _ in res.pairs}
    pairings = [Pairing(i, j, prediction.ids[j], float(nn.distances[i, j]))
                for i, j in res.pairs]
    has = nn.candidates.any(axis=1)
    ambiguous = [i for i in range(len(observations)) if has[i] and i not in paired]
    return Matching(pairings, list(nn.new), ambiguous, nn.distances, nn.candidates,
                    nn.gates)


class _JcbbAssociation:
    def __init__(self, max_nodes: int = DEFAULT_MAX_NODES) -> None:
        self.max_nodes = max_nodes
        self.incomplete_steps = 0

    def __call__(self, m: StochasticMap, prediction: MeasurementPrediction,
                 observations: Sequence[Feature], step: Step, alpha: float) -> Matching:
        return match_jcbb(m, prediction, observations, step, alpha,
                          max_nodes=self.max_nodes)


def jcbb_association(experiment: Experiment) -> _JcbbAssociation:
    """The factory of ``run_slam(..., associate="jcbb")``; the setup key
    ``params.jcbbnodes`` sets the node budget."""
    extra = getattr(experiment.params, "extra", {}) or {}
    v = extra.get("jcbbnodes", DEFAULT_MAX_NODES)
    try:
        nodes = int(float(v))
        if nodes < 1 or nodes != float(v):
            raise ValueError
    except (TypeError, ValueError):
        raise experiment.field_error("jcbbnodes", "must be an integer >= 1, got "
                                     f"{str(v)[:40]!r}") from None
    return _JcbbAssociation(nodes)


register_association("jcbb", jcbb_association)
