"""Feature management for EKF-SLAM: keep one map feature per world feature on long runs.

Toolbox counterpart: none (the original adds every unmatched observation and never
forgets a feature). Why it is needed: NNSF's gate ``chi2inv(alpha, dim)`` rejects a
fraction ``1 − alpha`` of the correct pairings by design, and the original turns every
rejected observation into a new feature. From then on the two copies of one world
feature are both candidates of its observations, so the conservative NNSF drops them as
ambiguous, for good: on a long run the map fills with duplicates and the pairings per
step fall to zero (issue 23 of the project).

Three remedies, each an option of :class:`ManageOptions`, run as
:class:`navbook.slam.StepHooks` inside :func:`navbook.slam.slam_step`:

1. **A wider gate for adding a feature** (``newalpha``): an unmatched observation whose
   squared Mahalanobis distance to some map feature of its type is below
   ``chi2inv(newalpha, dim)`` is not added (it is recorded as ambiguous): it may well be
   that feature, seen a little outside the matching gate.
2. **Tentative features** (``confirm``, ``window``): a new feature is tentative until it
   has been seen ``confirm`` times (its first sighting included) within ``window`` steps
   of its birth; one that has not is removed (the provisional feature list of Thrun,
   Burgard & Fox, *Probabilistic Robotics*, 2005, section 10.3.3).
3. **Merging** (``mergealpha``): two map features of one type whose difference
   ``δ = x_a ⊖ x_b`` has ``δᵀ S⁻¹ δ < chi2inv(mergealpha, dim)``, with
   ``S = C_aa + C_bb − C_ab − C_ba``, are fused by the pseudo-measurement
   ``x_a − x_b = 0`` (noise-free) on the whole state, which keeps every
   cross-covariance right, and the younger one is removed
   (:func:`merge_features`).

:func:`navbook.slam.run_slam` turns the recommended set on with ``manage=True`` (CLI:
``navbook slam SETUP --manage``) or the setup key ``params.manage = 1``; the options are
also setup keys: ``params.newalpha``, ``params.confirm``, ``params.confirmwindow``,
``params.mergealpha`` (0 turns one off).

The default stays the original's (no management): the book's chapters show that
algorithm and its numbers. Measured on the simulated beacons world (seed 0, 1000 steps,
NNSF): without management 21 map features for 12 world features (8 beacons, 4 walls)
and 2358 pairings; with ``manage=True`` 12 features, none a duplicate, and 5742 pairings
(what JCBB and the known association reach). Known limit: a duplicate line held in the
other form ``(α + π, −r)`` is not merged.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from navbook.map import StochasticMap
from navbook.slam import Matching, StepHooks, register_manager
from navbook.stats import chi2inv

if TYPE_CHECKING:
    from collections.abc import Sequence

    from navbook.features import Feature
    from navbook.io import Experiment, Step
    from navbook.slam import MeasurementPrediction

__all__ = [
    "ManageOptions",
    "RECOMMENDED",
    "FeatureManager",
    "feature_manager",
    "merge_features",
    "feature_distance",
    "merge_candidates",
]


@dataclass(frozen=True)
class ManageOptions:
    """Which feature management to run (each ``None`` or 0: that piece off).

    Attributes
    ----------
    newalpha : float or None
        Confidence level of the gate for adding a feature, in ``(alpha, 1)``: an
        unmatched observation within ``chi2inv(newalpha, dim)`` of a map feature of its
        type is not added. Setup key ``params.newalpha``.
    confirm : int
        Sightings (the first one included) that confirm a new feature; 0: no tentative
        features. Setup key ``params.confirm``.
    window : int
        Steps, from the feature's birth, within which the ``confirm`` sightings must
        happen (``>= confirm``). Setup key ``params.confirmwindow``.
    mergealpha : float or None
        Confidence level of the gate under which two map features are merged, in (0, 1).
        Setup key ``params.mergealpha``.
    """

    newalpha: float | None = None
    confirm: int = 0
    window: int = 0
    mergealpha: float | None = None

    def check(self, where: str = "manage") -> None:
        """Raise ``ValueError`` on an option out of its range."""
        for k in ("newalpha", "mergealpha"):
            v = getattr(self, k)
            if v is not None and not (isinstance(v, (int, float)) and 0 < v < 1):
                raise ValueError(f"{where}: {k} must lie in (0, 1) (or be None), got {v!r}")
        for k in ("confirm", "window"):
            v = getattr(self, k)
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise ValueError(f"{where}: {k} must be an integer >= 0, got {v!r}")
        if self.confirm and self.window < self.confirm:
            raise ValueError(f"{where}: window ({self.window}) must be at least confirm "
                             f"({self.confirm})")


#: The recommended set (``run_slam(..., manage=True)``, ``navbook slam --manage``): a new
#: feature needs to be outside ``chi2inv(0.99999, dim)`` of every feature of its type;
#: confirmed after 3 sightings in 10 steps; merged at ``chi2inv(0.999, dim)``.
RECOMMENDED = ManageOptions(newalpha=0.99999, confirm=3, window=10, mergealpha=0.999)

_SETUP_KEYS = {"newalpha": "newalpha", "confirm": "confirm", "confirmwindow": "window",
               "mergealpha": "mergealpha"}


def _from_setup(exp: Experiment, base: ManageOptions) -> ManageOptions:
    """``base`` with the setup keys of ``exp`` (``params.newalpha``, ...) applied."""
    extra = getattr(exp.params, "extra", {}) or {}
    vals: dict[str, Any] = {}
    for key, name in _SETUP_KEYS.items():
        if key not in extra:
            continue
        v = extra[key]
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise exp.field_error(key, f"must be a number, got {str(v)[:40]!r}") from None
        if name in ("newalpha", "mergealpha"):
            vals[name] = None if f == 0 else f
        else:
            if f != int(f):
                raise exp.field_error(key, f"must be an integer, got {f!r}")
            vals[name] = int(f)
    out = dataclasses.replace(base, **vals)
    try:
        out.check("setup")
    except ValueError as e:
        field = next(iter(vals), "manage")
        key = {v: k for k, v in _SETUP_KEYS.items()}.get(field, field)
        raise exp.field_error(key, str(e).removeprefix("setup: ")) from None
    return out


# ---------------------------------------------------------------------------- merging
def _diff(cls: type, xa: NDArray[np.float64], xb: NDArray[np.float64]
          ) -> NDArray[np.float64]:
    return np.asarray(cls.innovation(xa, xb), dtype=float)


def feature_distance(m: StochasticMap, a: int, b: int) -> float:
    """Squared Mahalanobis distance of two map features of one type to each other.

    ``δ = x_a ⊖ x_b`` (the type's ``innovation``, angles unwrapped) and
    ``S = C_aa + C_bb − C_ab − C_ba`` (the covariance of ``δ``, cross-covariance
    included): ``δᵀ S⁻¹ δ``; ``inf`` when ``S`` is not positive definite.

    Parameters
    ----------
    m : StochasticMap
    a, b : int
        Feature ids.
    """
    ea, eb = m.entity(a), m.entity(b)
    if ea.cls is not eb.cls:
        raise ValueError(f"features {a} ({ea.kind}) and {b} ({eb.kind}) are of different "
                         "types")
    C = m.C
    sa, sb = ea.slice, eb.slice
    S = C[sa, sa] + C[sb, sb] - C[sa, sb] - C[sb, sa]
    d = _diff(ea.cls, m.x[sa], m.x[sb])
    try:
        L = np.linalg.cholesky(0.5 * (S + S.T))
    except np.linalg.LinAlgError:
        return math.inf
    w = np.linalg.solve(L, d)
    return float(w @ w)


def merge_candidates(m: StochasticMap, alpha: float,
                     ids: Sequence[int] | None = None) -> list[tuple[float, int, int]]:
    """Pairs of map features of one type inside each other's merge gate.

    Parameters
    ----------
    m : StochasticMap
    alpha : float
        Confidence level of the gate ``chi2inv(alpha, dim)``.
    ids : sequence of int, optional
        Only pairs with at least one of these features (default: all pairs).

    Returns
    -------
    list of (float, int, int)
        ``(d², id_a, id_b)`` with ``id_a < id_b`` in map order, smallest distance first.
        ``O(k² dim³)`` for ``k`` features of a type, vectorised.
    """
    out: list[tuple[float, int, int]] = []
    only = None if ids is None else set(int(i) for i in ids)
    x, C = m.x, m.C
    for cls, (fids, idx) in m.groups().items():
        k = len(fids)
        if k < 2:
            continue
        gate = chi2inv(alpha, cls.dim)
        ia, ib = np.triu_indices(k, 1)
        if only is not None:
            sel = np.array([fids[i] in only or fids[j] in only for i, j in zip(ia, ib,
                                                                            strict=True)],
                           dtype=bool)
            ia, ib = ia[sel], ib[sel]
            if ia.size == 0:
                continue
        Xa, Xb = x[idx[ia]], x[idx[ib]]
        ra, rb = idx[ia], idx[ib]
        Caa = C[ra[:, :, None], ra[:, None, :]]
        Cbb = C[rb[:, :, None], rb[:, None, :]]
        Cab = C[ra[:, :, None], rb[:, None, :]]
        S = Caa + Cbb - Cab - np.swapaxes(Cab, 1, 2)
        d = _diff(cls, Xa, Xb)
        # a cheap Euclidean-free screen: the gate of the diagonal alone
        var = np.diagonal(S, axis1=1, axis2=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            near = (d * d / np.where(var > 0, var, np.nan) < gate).all(axis=1)
        for p in np.flatnonzero(near):
            try:
                L = np.linalg.cholesky(0.5 * (S[p] + S[p].T))
            except np.linalg.LinAlgError:
                continue
            w = np.linalg.solve(L, d[p])
            d2 = float(w @ w)
            if d2 < gate:
                out.append((d2, fids[ia[p]], fids[ib[p]]))
    out.sort()
    return out


def merge_features(m: StochasticMap, keep: int, drop: int) -> float:
    """Fuse two map features that are one, and remove one of them.

    The pseudo-measurement ``h(x) = x_keep ⊖ x_drop = 0`` without noise is applied to the
    whole state as an EKF update with ``H = [… I … −I …]``: ``S = C_kk + C_dd − C_kd −
    C_dk``, and with ``S = L Lᵀ``, ``W = L⁻¹ H C``: ``x ← x − Wᵀ L⁻¹ δ``,
    ``C ← C − Wᵀ W``. Afterwards the two features have the same state and covariance
    and every cross-covariance (robot, other features) is the conditioned one, so
    removing ``drop`` (marginalisation) leaves the map exactly as if the constraint had
    been known. The extras are combined by the type's
    :meth:`navbook.features.Feature.fuse_extras` (lines: their segments).

    Parameters
    ----------
    m : StochasticMap
        Changed in place.
    keep, drop : int
        Feature ids (same type).

    Returns
    -------
    float
        The squared Mahalanobis distance ``δᵀ S⁻¹ δ`` of the two before the merge.

    Raises
    ------
    ValueError
        Different types, or ``S`` not positive definite (the two are the same random
        variable already: nothing to fuse).
    """
    import scipy.linalg

    ek, ed = m.entity(keep), m.entity(drop)
    if ek.cls is not ed.cls:
        raise ValueError(f"features {keep} ({ek.kind}) and {drop} ({ed.kind}) are of "
                         "different types")
    sk, sd = ek.slice, ed.slice
    x, C = m.x, m.C
    HC = C[sk, :] - C[sd, :]                              # H C, (dim, n)
    S = HC[:, sk] - HC[:, sd]                             # H C Hᵀ, (dim, dim)
    S = 0.5 * (S + S.T)
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise ValueError(f"features {keep} and {drop}: the covariance of their "
                         "difference is not positive definite") from None
    delta = _diff(ek.cls, x[sk], x[sd])
    W = scipy.linalg.solve_triangular(L, HC, lower=True, check_finite=False)
    v = scipy.linalg.solve_triangular(L, delta, lower=True, check_finite=False)
    x -= W.T @ v
    C -= W.T @ W
    ek.cls.fuse_extras(ek.extras, ed.extras, x[sk].copy())
    m.remove([drop])
    return float(v @ v)


# ---------------------------------------------------------------------------- hooks
class FeatureManager(StepHooks):
    """The hooks of :class:`ManageOptions` for one SLAM run (state: tentative features).

    Parameters
    ----------
    options : ManageOptions
    alpha : float
        The matching gate's confidence level (``params.alpha``): ``newalpha`` must
        exceed it.
    """

    def __init__(self, options: ManageOptions, alpha: float | None = None) -> None:
        options.check()
        if (options.newalpha is not None and alpha is not None
                and not options.newalpha > alpha):
            raise ValueError(f"manage: newalpha ({options.newalpha}) must exceed the "
                             f"matching gate's alpha ({alpha})")
        self.options = options
        self.tentative: dict[int, list[int]] = {}     # id -> [birth step, sightings]

    def on_matching(self, m: StochasticMap, prediction: MeasurementPrediction,
                    observations: Sequence[Feature], matching: Matching, step: Step
                    ) -> Matching:
        """The wider gate for new features: near ones become ambiguous instead."""
        a = self.options.newalpha
        D = matching.distances
        if a is None or D is None or not matching.new or D.shape[1] == 0:
            return matching
        new, held = [], []
        for i in matching.new:
            gate = chi2inv(a, type(observations[i]).dim)
            (held if float(np.min(D[i])) < gate else new).append(i)
        if not held:
            return matching
        return dataclasses.replace(matching, new=new,
                                   ambiguous=sorted(matching.ambiguous + held))

    def on_step_end(self, m: StochasticMap, step: Step, observations: Sequence[Feature],
                    matching: Matching, new_ids: list[int]) -> dict[str, Any] | None:
        o = self.options
        out: dict[str, Any] = {}
        k = step.k
        if o.confirm:
            for fid in new_ids:
                self.tentative[fid] = [k, 1]
            for pr in matching.pairings:
                t = self.tentative.get(pr.feature_id)
                if t is not None:
                    t[1] += 1
        if o.mergealpha is not None and len(m) > 1:
            merged = []
            used: set[int] = set()
            for _d, a, b in merge_candidates(m, o.mergealpha):
                if a in used or b in used or a not in m or b not in m:
                    continue
                try:
                    merge_features(m, a, b)
                except ValueError:
                    continue
                used.update((a, b))
                merged.append((a, b))
                ta, tb = self.tentative.get(a), self.tentative.pop(b, None)
                if ta is not None:
                    if tb is None:                          # b was confirmed: so is a
                        del self.tentative[a]
                    else:
                        ta[1] += tb[1]
            if merged:
                out["merged"] = merged
        if o.confirm:
            removed = []
            for fid, (birth, seen) in list(self.tentative.items()):
                if seen >= o.confirm:
                    del self.tentative[fid]
                elif k - birth + 1 >= o.window:
                    del self.tentative[fid]
                    if fid in m:
                        removed.append(fid)
            if removed:
                m.remove(removed)
                out["removed"] = removed
        return out or None


def feature_manager(experiment: Experiment, **options: Any) -> FeatureManager:
    """The feature manager of one run: :data:`RECOMMENDED`, then the setup keys of
    ``experiment`` (``params.newalpha``, ``params.confirm``, ``params.confirmwindow``,
    ``params.mergealpha``), then ``options`` (:class:`ManageOptions` fields).

    Raises
    ------
    navbook.io.SetupFileError
        A setup key out of range (naming the file, line and field).
    ValueError
        An unknown or out-of-range option.
    """
    known = {f.name for f in dataclasses.fields(ManageOptions)}
    bad = sorted(set(options) - known)
    if bad:
        raise ValueError(f"manage: unknown option {bad[0]!r}; known: {', '.join(sorted(known))}")
    opts = _from_setup(experiment, RECOMMENDED)
    opts = dataclasses.replace(opts, **options)
    return FeatureManager(opts, experiment.params.alpha)


register_manager("features", feature_manager)
