"""Monte Carlo localization (a particle filter) on navbook's odometry and feature models.

The pose is represented by ``N`` particles ``X (N, 3)`` with normalised weights
``w (N,)``; nothing is linearised. Each step (Thrun, Burgard & Fox 2005, tables 8.2, 8.3):

1. **sample the motion**: every particle is moved by the robot's odometry with wheel
   displacements drawn from the Chong–Kleeman error model the EKF linearises,
   ``s̃ = s + N(0, k |s|)`` per encoder increment and wheel (:func:`sample_motion`, the
   simulator's own noise model). The compatibility quirks 1 and 2 concern the EKF's
   linearisation only; quirk 3 (no motion from fewer than three readings) is honoured;
2. **weight** by the measurement likelihood (:func:`log_likelihood`) with *unknown*
   association, evaluated per particle: each observation is scored by the map feature
   of its class that explains it best from that particle, ``max_j N(ν_ij; 0, S_ij)``
   (``S_ij = C_obs + H_m C_f H_mᵀ``: the map's uncertainty counts, as in the EKF), mixed
   with a clutter density. Why the maximum and not the sum over features: the sum is the
   exact likelihood of an observation that stems from *one* unknown feature with equal
   prior odds, but for beacons metres apart and lines of distinct directions seen with
   centimetre noise all terms but one are below rounding, so the sum *is* the maximum
   there; where it is not (a particle between two features), the sum would credit an
   observation to two features at once, while the maximum keeps one cause per
   observation — the per-particle maximum-likelihood correspondence of Thrun et al. §8.3,
   which is also what each particle's EKF-style gating would choose. A likelihood field
   needs the walls, which a feature map does not have (lines are infinite), so it is not
   used. Lines are compared in their visible form (``r >= 0``) on both sides, since a line
   seen from a far particle can have ``r < 0``. The clutter density is that of an
   observation ``clutter_distance`` standard deviations from its prediction: an
   observation that no feature explains within that counts as clutter, not as evidence
   against the particle (6 for plain tracking; 1000 for global localization and augmented
   MCL, where far-off particles need the slope of the Gaussian to learn anything);
3. **anneal** (only when needed): if the full likelihood would leave fewer than
   ``min_ess · N`` effective particles, it is absorbed in stages ``p^δ_1, p^δ_2, …``
   (``Σ δ = 1``, each ``δ`` found by bisection to keep that many), resampling and
   roughening between stages (adaptive tempering as in annealed particle filters and SMC
   samplers; :func:`update_particles`). The step still uses the whole likelihood; the
   cloud contracts in stages instead of collapsing on the one luckiest particle, which is
   what a sensor much sharper than the odometry, or a uniform prior, would do;
4. **resample** with the low-variance sampler (:func:`navbook.stats.systematic_resample`)
   when the effective sample size falls below ``resample_threshold · N``, then roughen the
   copies with the regularised particle filter's Gaussian kernel ``N(0, h² Ĉ)`` (Musso,
   Oudjane & Le Gland 2001; ``h = regularize · (4 / (N (d + 2)))^{1/(d + 4)}``, ``Ĉ``
   the resampled cloud's covariance);
5. **augmented MCL** (table 8.3; option ``augmented``): short- and long-term averages
   of the likelihood, ``w_fast``, ``w_slow``; a fraction ``max(0, 1 − w_fast / w_slow)``
   of the particles is replaced by poses drawn uniformly over the map's extent when
   resampling. A step's likelihood is a product over its observations, so a step that
   sees fewer features would look less likely; the averages use its per-observation
   (geometric) mean instead.

The history row of a step is the particle set's weighted mean (``θ`` by
:func:`navbook.geometry.circular_mean`) and covariance (wrapped residuals), so
``navbook consistency`` reads it as any other filter's. The reported pairings are the
EKF's NNSF gate at that mean and covariance (for the ``n_matched`` column and NIS); the
filter itself uses no pairing.

Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navbook.features import ArLineFeature, Feature, PointFeature
from navbook.geometry import circular_mean, setangletorange, wrap_angle
from navbook.io.errors import NavbookInputError
from navbook.localization import (
    LocalizationStep,
    predict_against_map,
    register_localizer,
)
from navbook.robots import (
    Compat,
    DiffDriveRobot,
    Robot,
    _wheel_angles,
    odometry_readings,
    odometry_sensor,
)
from navbook.slam import innovation, match_nnsf, observe
from navbook.stats import effective_sample_size, normalize_log_weights, systematic_resample

if TYPE_CHECKING:
    from navbook.io import Experiment, Step
    from navbook.map import StochasticMap

__all__ = [
    "MclSettings",
    "ParticleSet",
    "ParticleStep",
    "sample_motion",
    "predict_particles",
    "log_likelihood",
    "particle_mean",
    "map_extent",
    "uniform_particles",
    "temper",
    "mcl_step",
]


@dataclass(frozen=True)
class MclSettings:
    """Settings of Monte Carlo localization (``run_localization(..., filter="pf",
    options={...})``, ``navbook localize --filter pf --particles N``).

    Attributes
    ----------
    particles : int
        ``N``.
    global_localization : bool
        Start from particles uniform over :func:`map_extent` (unknown start pose) instead
        of the setup's ``N(params.robot.x, params.robot.C)``.
    bounds : (x_min, x_max, y_min, y_max) or None
        The region of uniform particles [m]; default the map's extent.
    augmented : bool
        Inject uniform particles when the likelihood drops (augmented MCL; off by
        default: on the real datasets, which see two or three features at a time, the
        injected particles sometimes explain a step better than the track and the
        estimate jumps — benchmarks/study_filters.py measures it; switch it on for the
        kidnapped robot).
    alpha_slow, alpha_fast : float
        Smoothing factors of ``w_slow``, ``w_fast`` (``0 < α_slow ≪ α_fast < 1``). The
        defaults (0.05, 0.3) are faster than Thrun et al.'s example (0.001, 0.1): the
        runs here are hundreds of steps, not hours, and ``w_slow`` starts from 0.
    resample_threshold : float
        Resample when ``N_eff < resample_threshold · N``.
    min_ess : float
        Annealing target: at least ``min_ess · N`` effective particles after each stage
        of the update (0 switches annealing off).
    max_stages : int
        Most stages of the annealed update per step.
    regularize : float
        Factor on the kernel bandwidth of the roughening (0 switches it off).
    clutter_distance : float or None
        Default 1000 with ``global_localization`` or ``augmented``, else 6. The clutter
        density is the
        Gaussian's at this Mahalanobis distance (in standard
        deviations of the observation): an observation farther than that from every
        feature counts as clutter. Small values make the filter robust to spurious
        observations; global localization and the kidnapped robot need large ones (the
        likelihood is flat beyond it, so far-off particles learn nothing).
    """

    particles: int = 1000
    global_localization: bool = False
    bounds: tuple[float, float, float, float] | None = None
    augmented: bool = False
    alpha_slow: float = 0.05
    alpha_fast: float = 0.3
    resample_threshold: float = 0.5
    min_ess: float = 0.1
    max_stages: int = 100
    regularize: float = 0.5
    clutter_distance: float | None = None

    @property
    def clutter(self) -> float:
        """:attr:`clutter_distance` resolved: 6 for plain tracking, 1000 for global
        localization or augmented MCL (particles far from the robot must feel the
        Gaussian's slope)."""
        if self.clutter_distance is not None:
            return float(self.clutter_distance)
        return 1000.0 if self.global_localization or self.augmented else 6.0

    def check(self) -> None:
        """Raise :class:`navbook.io.NavbookInputError` on a value out of range."""
        def bad(name: str, why: str) -> NavbookInputError:
            return NavbookInputError(f"{why}, got {getattr(self, name)!r}",
                                     field=f"pf option {name}")

        if isinstance(self.particles, bool) or int(self.particles) != self.particles \
                or self.particles < 2:
            raise bad("particles", "must be an integer >= 2")
        if not 0 < self.alpha_slow < self.alpha_fast < 1:
            raise bad("alpha_slow", "need 0 < alpha_slow < alpha_fast < 1")
        for name in ("resample_threshold", "min_ess"):
            if not 0 <= getattr(self, name) <= 1:
                raise bad(name, "must lie in [0, 1]")
        if isinstance(self.max_stages, bool) or int(self.max_stages) != self.max_stages \
                or self.max_stages < 1:
            raise bad("max_stages", "must be an integer >= 1")
        if not (self.regularize >= 0 and math.isfinite(self.regularize)):
            raise bad("regularize", "must be >= 0")
        if not (self.clutter > 0 and math.isfinite(self.clutter)):
            raise bad("clutter_distance", "must be a positive number")
        if self.bounds is not None:
            b = np.asarray(self.bounds, dtype=float).reshape(-1)
            if b.size != 4 or not np.isfinite(b).all() or b[0] >= b[1] or b[2] >= b[3]:
                raise bad("bounds", "must be (x_min, x_max, y_min, y_max), min < max")


# ---------------------------------------------------------------------------- motion
def sample_motion(X: NDArray[np.float64], readings: Any, robot: Robot, sensor: Any,
                  rng: np.random.Generator, *, compat: bool | Compat = False
                  ) -> NDArray[np.float64]:
    """Move particles by one step's encoder readings with sampled wheel errors.

    For each pair of consecutive readings ``s_l = Δφ_l r_l``, ``s_r = Δφ_r r_r`` (as in
    :meth:`navbook.robots.DiffDriveRobot.predict`); per particle and increment
    ``s̃ = s + √(k|s|) ε``, ``ε ~ N(0, 1)`` (``k = kl, kr``), then the odometry's
    ``Δs = (s̃_r + s̃_l)/2``, ``Δθ = (s̃_r − s̃_l)/b``, ``x += Δs cos(θ + Δθ/2)``, … over
    the increments, written in closed form with cumulative sums (vectorised over
    particles and increments).

    Parameters
    ----------
    X : ndarray, shape (N, 3)
        Particles [m, m, rad].
    readings
        The step's odometry readings (:func:`navbook.robots.odometry_readings`).
    robot : DiffDriveRobot
        Wheel radii ``rl``, ``rr`` and wheelbase ``b`` [m].
    sensor : navbook.io.SensorSettings
        ``kl``, ``kr`` [m].
    rng : numpy.random.Generator
    compat : bool or Compat
        Only quirk 3 matters (fewer than three readings: no motion).

    Returns
    -------
    ndarray, shape (N, 3)
        The moved particles, ``θ`` in ``[0, 2π)``.
    """
    if not isinstance(robot, DiffDriveRobot):
        raise NavbookInputError(f"the particle filter samples the differential-drive "
                                f"odometry; robot type {type(robot).__name__} has none")
    q = Compat.resolve(compat)
    if isinstance(readings, np.ndarray) and readings.ndim == 2:
        readings = readings[:, :2]
    ang = _wheel_angles(readings)
    n = ang.shape[0]
    if n < 2 or (q.min_three_readings and n < 3):
        return X.copy()
    sl = np.diff(ang[:, 0]) * robot.rl
    sr = np.diff(ang[:, 1]) * robot.rr
    N = X.shape[0]
    e = rng.standard_normal((N, n - 1, 2))
    tl = sl + np.sqrt(float(sensor.kl) * np.abs(sl)) * e[:, :, 0]
    tr = sr + np.sqrt(float(sensor.kr) * np.abs(sr)) * e[:, :, 1]
    ds = 0.5 * (tr + tl)
    dth = (tr - tl) / robot.b
    cum = np.cumsum(dth, axis=1)
    ph = X[:, 2:3] + cum - 0.5 * dth
    out = np.empty_like(X)
    out[:, 0] = X[:, 0] + (ds * np.cos(ph)).sum(axis=1)
    out[:, 1] = X[:, 1] + (ds * np.sin(ph)).sum(axis=1)
    out[:, 2] = setangletorange(X[:, 2] + cum[:, -1])
    return out


# ---------------------------------------------------------------------------- weights
def _written_out(cls: type[Feature]) -> str | None:
    """``"point"`` or ``"line"`` when ``cls`` predicts as :class:`PointFeature` or
    :class:`ArLineFeature` do (a subclass that overrides ``predict`` gets the loop)."""
    f = getattr(cls.predict, "__func__", None)
    if f is PointFeature.predict.__func__:
        return "point"
    if f is ArLineFeature.predict.__func__:
        return "line"
    return None


def predict_particles(cls: type[Feature], X_f: NDArray[np.float64],
                      P: NDArray[np.float64]
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Map features ``X_f (k, d)`` seen from every particle ``P (N, 3)``.

    Points and lines are written out (equal to ``cls.predict``: tests/test_mcl.py); any
    other class loops over the particles with ``cls.predict_many``. Lines come in their
    visible form (``r >= 0``, :meth:`ArLineFeature.visible_form`), their ``H_m`` with the
    flip's sign.

    Returns
    -------
    Z : ndarray, shape (N, k, d)
    H_m : ndarray, shape (N, k, d, d)
    """
    N, k = P.shape[0], X_f.shape[0]
    x, y, th = P[:, 0:1], P[:, 1:2], P[:, 2:3]
    kind = _written_out(cls)
    if kind == "point":
        c, s = np.cos(th), np.sin(th)
        dx, dy = X_f[None, :, 0] - x, X_f[None, :, 1] - y
        Z = np.stack([dx * c + dy * s, -dx * s + dy * c], axis=-1)
        Hm = np.empty((N, k, 2, 2))
        Hm[..., 0, 0] = c
        Hm[..., 0, 1] = s
        Hm[..., 1, 0] = -s
        Hm[..., 1, 1] = c
        return Z, Hm
    if kind == "line":
        a, r = X_f[None, :, 0], X_f[None, :, 1]
        ca, sa = np.cos(a), np.sin(a)
        rr = r - x * ca - y * sa
        neg = rr < 0
        alpha = setangletorange(a - th + np.where(neg, math.pi, 0.0))
        Z = np.stack([alpha, np.abs(rr)], axis=-1)
        sgn = np.where(neg, -1.0, 1.0)
        Hm = np.zeros((N, k, 2, 2))
        Hm[..., 0, 0] = 1.0
        Hm[..., 1, 0] = sgn * (x * sa - y * ca)
        Hm[..., 1, 1] = sgn
        return Z, Hm
    Zs, Hs = [], []
    for p in P:
        z, _, hm = cls.predict_many(X_f, p)
        Zs.append(z)
        Hs.append(hm)
    return np.array(Zs).reshape(N, k, cls.dim), np.array(Hs).reshape(N, k, cls.dim, cls.dim)


def _residual(cls: type[Feature], zo: NDArray[np.float64], Z: NDArray[np.float64]
              ) -> NDArray[np.float64]:
    """``ν (N, a, k, d)`` of observations ``zo (a, d)`` against predictions ``Z (N, k, d)``."""
    kind = _written_out(cls)
    if kind is not None:
        nu = zo[None, :, None, :] - Z[:, None, :, :]
        if kind == "line":
            nu[..., 0] = wrap_angle(nu[..., 0])
        return nu
    return cls.innovation(zo[None, :, None, :], Z[:, None, :, :])


def _visible(cls: type[Feature], zo: NDArray[np.float64], Co: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if _written_out(cls) != "line":
        return zo, Co
    neg = zo[:, 1] < 0
    if not neg.any():
        return zo, Co
    zo, Co = zo.copy(), Co.copy()
    zo[neg] = ArLineFeature.visible_form(zo[neg])
    Co[neg, 0, 1] *= -1.0
    Co[neg, 1, 0] *= -1.0
    return zo, Co


def _log_gauss(nu: NDArray[np.float64], S: NDArray[np.float64]) -> NDArray[np.float64]:
    """``log N(ν; 0, S)`` over leading axes; closed form for d = 2."""
    d = nu.shape[-1]
    if d == 2:
        s00, s01, s11 = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
        det = s00 * s11 - s01 * s01
        n0, n1 = nu[..., 0], nu[..., 1]
        m2 = (s11 * n0 * n0 - 2.0 * s01 * n0 * n1 + s00 * n1 * n1) / det
        return -0.5 * m2 - 0.5 * np.log(det) - math.log(2.0 * math.pi)
    Sb = np.broadcast_to(S, nu.shape + (d,))
    sol = np.linalg.solve(Sb, nu[..., None])[..., 0]
    m2 = np.einsum("...i,...i->...", nu, sol)
    _, logdet = np.linalg.slogdet(Sb)
    return -0.5 * m2 - 0.5 * logdet - 0.5 * d * math.log(2.0 * math.pi)


def log_likelihood(P: NDArray[np.float64], observations: Sequence[Feature],
                   lmap: StochasticMap, clutter_distance: float = 6.0
                   ) -> NDArray[np.float64]:
    """Log-likelihood of a step's observations from every particle (module docstring,
    step 2): ``Σ_i log(max_j N(ν_ij; 0, S_ij) + c_i)`` over the observations ``i``,
    ``j`` over the map features of the observation's class.

    Parameters
    ----------
    P : ndarray, shape (N, 3)
        Particles.
    observations : sequence of Feature
        The local map (robot frame).
    lmap : StochasticMap
        The fixed map (features and their covariance).
    clutter_distance : float
        ``c_i = N(ν; 0, C_obs,i)`` at Mahalanobis distance ``clutter_distance``.

    Returns
    -------
    ndarray, shape (N,)
    """
    N = P.shape[0]
    ll = np.zeros(N)
    if not observations:
        return ll
    by_cls: dict[type, list[int]] = {}
    for i, o in enumerate(observations):
        by_cls.setdefault(type(o), []).append(i)
    groups = lmap.groups()
    for cls, obs_idx in by_cls.items():
        zo = np.array([observations[i].x for i in obs_idx])            # (a, d)
        Co = np.array([observations[i].C for i in obs_idx])            # (a, d, d)
        zo, Co = _visible(cls, zo, Co)
        d = cls.dim
        logdet = np.linalg.slogdet(Co)[1]
        log_c = -0.5 * clutter_distance ** 2 - 0.5 * logdet - 0.5 * d * math.log(2 * math.pi)
        if cls not in groups:
            ll += log_c.sum()
            continue
        _, idx = groups[cls]
        X_f = lmap.x[idx]
        C_f = lmap.C[idx[:, :, None], idx[:, None, :]]                # (k, d, d)
        Z, Hm = predict_particles(cls, X_f, P)
        nu = _residual(cls, zo, Z)                                     # (N, a, k, d)
        if np.any(C_f):
            Sm = np.einsum("nkij,kjl,nkml->nkim", Hm, C_f, Hm)        # (N, k, d, d)
            S = Co[None, :, None] + Sm[:, None]
        else:
            S = Co[None, :, None]
        best = _log_gauss(nu, S).max(axis=2)                           # (N, a)
        ll += np.logaddexp(best, log_c[None, :]).sum(axis=1)
    return ll


def temper(logw: NDArray[np.float64], ll: NDArray[np.float64], target: float,
           limit: float = 1.0) -> float:
    """The largest ``δ`` in ``(0, limit]`` with ``N_eff(w · exp(δ ll)) >= target``
    (bisection; ``limit`` when the whole of it leaves ``target`` effective particles, 0
    when not even a tiny step does).

    Parameters
    ----------
    logw : ndarray, shape (N,)
        Current normalised log-weights.
    ll : ndarray, shape (N,)
        Log-likelihood per particle.
    target : float
        Effective particles to keep.
    limit : float
        The exponent still to be absorbed.
    """
    def ess(beta: float) -> float:
        w, _ = normalize_log_weights(logw + beta * ll)
        return effective_sample_size(w)

    if target <= 0 or ess(limit) >= target:
        return float(limit)
    lo, hi = 0.0, float(limit)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if ess(mid) >= target:
            lo = mid
        else:
            hi = mid
    return lo


# ---------------------------------------------------------------------------- the set
def particle_mean(X: ArrayLike, w: ArrayLike | None = None
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted mean and covariance of poses ``X (N, 3)``: ``θ`` by the circular mean,
    the covariance over residuals with ``θ`` wrapped into ``[−π, π)``.

    Returns
    -------
    x : ndarray, shape (3,)
    C : ndarray, shape (3, 3)
        ``Σ w_i r_i r_iᵀ`` (weights normalised).
    """
    Xa = np.asarray(X, dtype=float)
    wa = (np.full(Xa.shape[0], 1.0 / Xa.shape[0]) if w is None
          else np.asarray(w, dtype=float) / np.sum(w))
    m = wa @ Xa
    m[2] = circular_mean(Xa[:, 2], wa)
    r = Xa - m
    r[:, 2] = wrap_angle(r[:, 2])
    C = (r * wa[:, None]).T @ r
    return m, 0.5 * (C + C.T)


def map_extent(lmap: StochasticMap, margin: float = 0.0
               ) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` of the map's points and line segment endpoints.

    Raises
    ------
    navbook.io.NavbookInputError
        The map has neither points nor line endpoints (give ``bounds``).
    """
    pts = []
    for e in lmap:
        if issubclass(e.cls, PointFeature):
            pts.append(np.asarray(e.x, dtype=float).reshape(1, 2))
        ends = e.extras.get("endpoints") if e.extras else None
        if ends is not None:
            pts.append(np.asarray(ends, dtype=float).reshape(-1, 2))
    if not pts:
        raise NavbookInputError("the map has no points and no line endpoints to take the "
                                "region of uniform particles from: give the pf option "
                                "bounds=(x_min, x_max, y_min, y_max)", field="pf option bounds")
    a = np.concatenate(pts)
    return (float(a[:, 0].min() - margin), float(a[:, 0].max() + margin),
            float(a[:, 1].min() - margin), float(a[:, 1].max() + margin))


def uniform_particles(n: int, bounds: Sequence[float], rng: np.random.Generator
                      ) -> NDArray[np.float64]:
    """``n`` poses uniform over the box ``bounds`` and ``θ ∈ [0, 2π)``: ``(n, 3)``."""
    b = np.asarray(bounds, dtype=float)
    u = rng.random((n, 3))
    return np.column_stack([b[0] + (b[1] - b[0]) * u[:, 0], b[2] + (b[3] - b[2]) * u[:, 1],
                            2.0 * math.pi * u[:, 2]])


@dataclass
class ParticleSet:
    """The filter's state between steps.

    Attributes
    ----------
    X : ndarray, shape (N, 3)
    logw : ndarray, shape (N,)
        Normalised log-weights.
    log_w_slow, log_w_fast : float or None
        Logs of augmented MCL's averages (``None`` before the first observation; both
        averages start from 0, as in Thrun et al.'s table 8.3, so that ``w_slow`` lags
        behind and nothing is injected while the filter settles).
    bounds : (x_min, x_max, y_min, y_max)
        Where injected particles are drawn.
    """

    X: NDArray[np.float64]
    logw: NDArray[np.float64]
    bounds: tuple[float, float, float, float]
    log_w_slow: float | None = None
    log_w_fast: float | None = None

    @property
    def weights(self) -> NDArray[np.float64]:
        return np.exp(self.logw)

    def mean(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return particle_mean(self.X, self.weights)


@dataclass
class ParticleStep(LocalizationStep):
    """A :class:`navbook.localization.LocalizationStep` of the particle filter, plus the
    particle set after the step.

    Attributes
    ----------
    particles : ndarray, shape (N, 3)
        The weighted posterior set (before the final resampling).
    weights : ndarray, shape (N,)
    stages : int
        Stages of the annealed update (1: the plain particle filter; 0: nothing seen).
    ess : float
        Effective sample size after weighting, before resampling.
    resampled : bool
    injected : int
        Uniform particles injected (augmented MCL).
    """

    particles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    weights: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    stages: int = 1
    ess: float = 0.0
    resampled: bool = False
    injected: int = 0


def _roughen(X: NDArray[np.float64], factor: float, rng: np.random.Generator) -> None:
    n = X.shape[0]
    if factor <= 0 or n < 2:
        return
    _, C = particle_mean(X)
    h = factor * (4.0 / (n * 5.0)) ** (1.0 / 7.0)
    ev, V = np.linalg.eigh(C)                    # a degenerate cloud has a singular C
    X += (rng.standard_normal((n, 3)) * (h * np.sqrt(np.maximum(ev, 0.0)))) @ V.T
    X[:, 2] = setangletorange(X[:, 2])


def _resample(ps: ParticleSet, w: NDArray[np.float64], n: int, settings: MclSettings,
              rng: np.random.Generator) -> None:
    X = ps.X[systematic_resample(w, rng, n)]
    _roughen(X, settings.regularize, rng)
    ps.X = X
    ps.logw = np.full(n, -math.log(n))


def update_particles(ps: ParticleSet, loglik: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                     n_obs: int, settings: MclSettings, rng: np.random.Generator,
                     ll_best: float = 0.0
                     ) -> tuple[int, float, bool, int, NDArray[np.float64], NDArray[np.float64]]:
    """Weight (annealed when needed), resample, roughen and inject (steps 3–5); changes
    ``ps``.

    The likelihood ``p(z | x)`` is absorbed in stages ``p^δ_1, p^δ_2, …`` with
    ``Σ δ = 1``, each ``δ`` the largest that keeps ``min_ess · N`` effective particles
    (:func:`temper`); between stages the set is resampled, roughened and re-weighed
    (``loglik``). With ``δ_1 = 1`` this is the plain particle filter.

    ``ll_best`` is the log-likelihood of observations explained perfectly (each at its
    own prediction, ``Σ_i log N(0; 0, C_obs,i)``): augmented MCL's averages are taken of
    ``(log p(z) − ll_best) / n_obs``, the mean log-ratio per observation, so that
    neither the number of observations nor their covariances move them (only how well
    they are explained). The average is that of the predicted set, before any stage.

    Returns
    -------
    stages : int
    ess : float
        Effective sample size after the last stage.
    resampled : bool
        Whether the set was resampled after the last stage.
    injected : int
    X, w : ndarray, shapes (N, 3), (N,)
        The weighted posterior set, before the final resampling (what the step reports).
    """
    N = ps.X.shape[0]
    if n_obs == 0:
        w = np.exp(ps.logw)
        return 0, effective_sample_size(w), False, 0, ps.X, w
    ll = loglik(ps.X)
    _, log_pz = normalize_log_weights(ps.logw + ll)          # log Σ w_i p(z | x_i)
    log_avg = (log_pz - ll_best) / n_obs
    if ps.log_w_slow is None or ps.log_w_fast is None:   # both start at 0 (table 8.3)
        ps.log_w_slow = math.log(settings.alpha_slow) + log_avg
        ps.log_w_fast = math.log(settings.alpha_fast) + log_avg
    else:
        ps.log_w_slow = float(np.logaddexp(math.log1p(-settings.alpha_slow) + ps.log_w_slow,
                                           math.log(settings.alpha_slow) + log_avg))
        ps.log_w_fast = float(np.logaddexp(math.log1p(-settings.alpha_fast) + ps.log_w_fast,
                                           math.log(settings.alpha_fast) + log_avg))
    p_inject = (max(0.0, 1.0 - math.exp(min(0.0, ps.log_w_fast - ps.log_w_slow)))
                if settings.augmented else 0.0)
    remaining, stages = 1.0, 0
    target = settings.min_ess * N
    while True:
        stages += 1
        last = stages >= settings.max_stages
        delta = remaining if last else temper(ps.logw, ll, target, remaining)
        w, _ = normalize_log_weights(ps.logw + delta * ll)
        remaining -= delta
        if remaining <= 1e-12 or last:
            break
        _resample(ps, w, N, settings, rng)
        ll = loglik(ps.X)
    ps.logw = np.log(np.maximum(w, 1e-300))
    X_post = ps.X
    ess = effective_sample_size(w)
    injected = int(rng.binomial(N, p_inject)) if p_inject > 0 else 0
    resampled = ess < settings.resample_threshold * N or injected > 0
    if resampled:
        if injected < N:
            _resample(ps, w, N - injected, settings, rng)
        if injected:
            kept = ps.X if injected < N else np.zeros((0, 3))
            ps.X = np.concatenate([kept, uniform_particles(injected, ps.bounds, rng)])
            ps.logw = np.full(N, -math.log(N))
    return stages, ess, resampled, injected, X_post, w


def initial_particles(lmap: StochasticMap, robot: Robot, settings: MclSettings,
                      rng: np.random.Generator) -> ParticleSet:
    """The prior: ``N(robot.x, robot.C)`` (the setup's start), or uniform over the map for
    global localization."""
    N = int(settings.particles)
    bounds = (tuple(float(v) for v in settings.bounds) if settings.bounds is not None
              else map_extent(lmap) if (settings.global_localization or settings.augmented)
              else (0.0, 1.0, 0.0, 1.0))
    if settings.global_localization:
        X = uniform_particles(N, bounds, rng)
    else:
        C = 0.5 * (robot.C + robot.C.T)
        w, V = np.linalg.eigh(C)
        X = robot.x + (rng.standard_normal((N, 3)) * np.sqrt(np.maximum(w, 0.0))) @ V.T
        X[:, 2] = setangletorange(X[:, 2])
    return ParticleSet(X, np.full(N, -math.log(N)), bounds)  # type: ignore[arg-type]


def mcl_step(ps: ParticleSet, lmap: StochasticMap, experiment: Experiment, step: Step, *,
             settings: MclSettings, rng: np.random.Generator,
             compat: bool | Compat = False) -> ParticleStep:
    """One Monte Carlo localization step (module docstring); sets ``lmap``'s robot to the
    particles' mean and covariance."""
    from navbook.slam import _step_time

    sid = odometry_sensor(experiment)
    readings = odometry_readings(step, sid)
    ps.X = sample_motion(ps.X, readings, lmap.robot, experiment.sensors[sid], rng,
                         compat=compat)
    t = _step_time(step, experiment)
    x_p, C_p = ps.mean()
    pred = lmap.robot.copy(x=x_p, C=C_p, time=t)
    lmap.time = t
    local = observe(experiment, step)
    def loglik(X: NDArray[np.float64]) -> NDArray[np.float64]:
        return log_likelihood(X, local, lmap, settings.clutter)

    ll_best = sum(-0.5 * float(np.linalg.slogdet(2.0 * math.pi * o.C)[1]) for o in local)
    # the report: the EKF's gate at the prior mean and covariance of the particles
    prediction = predict_against_map(lmap, pred)
    matching = match_nnsf(prediction, local, experiment.params.alpha)
    innov = innovation(lmap, prediction, local, matching)
    stages, ess, resampled, injected, X_post, w = update_particles(
        ps, loglik, len(local), settings, rng, ll_best)
    x_u, C_u = particle_mean(X_post, w) if local else (x_p, C_p)
    lmap.set_robot(lmap.robot.copy(x=x_u, C=C_u))
    return ParticleStep(step.k, t, len(readings), (x_p, C_p), (x_u.copy(), C_u.copy()),
                        local, matching, innov, particles=X_post.copy(), weights=w.copy(),
                        stages=stages, ess=ess, resampled=resampled, injected=injected)


def _factory(experiment: Experiment, lmap: StochasticMap, *, compat: Compat,
             rng: np.random.Generator | None = None, particles: int = 1000,
             global_localization: bool = False,
             bounds: tuple[float, float, float, float] | None = None,
             augmented: bool = False, alpha_slow: float = 0.05, alpha_fast: float = 0.3,
             resample_threshold: float = 0.5, min_ess: float = 0.1, max_stages: int = 100,
             regularize: float = 0.5, clutter_distance: float | None = None) -> Any:
    settings = MclSettings(particles, bool(global_localization), bounds, bool(augmented),
                           float(alpha_slow), float(alpha_fast), float(resample_threshold),
                           float(min_ess), int(max_stages), float(regularize),
                           None if clutter_distance is None else float(clutter_distance))
    settings.check()
    gen = rng if rng is not None else np.random.default_rng(0)
    if not isinstance(lmap.robot, DiffDriveRobot):
        raise NavbookInputError("the particle filter samples the differential-drive odometry "
                                f"(robotdd); got {type(lmap.robot).__name__}")
    ps = initial_particles(lmap, lmap.robot, settings, gen)

    def step(lm: StochasticMap, exp: Experiment, s: Step) -> ParticleStep:
        return mcl_step(ps, lm, exp, s, settings=settings, rng=gen, compat=compat)

    step.particles = ps  # type: ignore[attr-defined]
    return step


register_localizer("pf", _factory)
