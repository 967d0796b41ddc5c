"""FastSLAM 1.0 (Montemerlo, Thrun, Koller & Wegbreit 2002).

Not in the toolbox. The SLAM posterior factors into the robot's path and, given the
path, independent features (Rao–Blackwellisation): each of ``N`` particles carries a
pose and one small EKF ``(x_f (dim,), C_f (dim, dim))`` per feature. One step:

1. **motion**: every particle draws its displacement from the step's odometry,
   ``Δ_i ~ N(Δ, C_Δ)`` in its own frame (:func:`navbook.graphslam.relative_motion`:
   the robot's Chong–Kleeman model), ``x_i ← x_i ⊕ Δ_i``;
2. **observation**: the same extraction as EKF-SLAM (:func:`navbook.slam.observe`);
3. **association** per particle: each observation is predicted against the particle's
   features of its class (``Feature.predict``'s model, ``S = H_m C_f H_mᵀ + C_z``); the
   most likely one is taken when ``νᵀ S⁻¹ ν < chi2inv(alpha, dim)``, else the observation
   starts a new feature (``Feature.integrate`` from the particle's pose). A feature takes
   at most one observation per step. ``associate="labels"`` uses a simulated run's known
   association instead (the same for every particle);
4. **update**: the matched features' EKFs, ``K = C_f H_mᵀ S⁻¹``;
5. **weights**: ``log w_i += Σ log N(ν; 0, S)``; a new feature contributes the density
   on the gate's boundary, ``−½ chi2inv(alpha, dim) − ½ log det(2π C_z)``;
6. **resampling**, low-variance (systematic) with the passed ``Generator``, when the
   effective sample size ``1 / Σ w_i²`` falls below ``resample_threshold · N``.

Everything per step is vectorised over particles and features (arrays ``(N, m, dim)``
and ``(N, m, dim, dim)`` per feature class, with a mask of the slots in use); the loop is
over the step's observations. :func:`run_fastslam` returns a :class:`FastSlamResult`, a
:class:`navbook.slam.SlamResult`: its history rows are the particles' weighted mean pose
(circular mean of θ) and covariance, its map holds that pose and the heaviest particle's
features (no robot–feature cross-covariance: the factored form has none).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from navbook.features import ArLineFeature, Feature
from navbook.geometry import circular_mean, setangletorange
from navbook.graphslam import predict_batch, relative_motion
from navbook.map import StochasticMap
from navbook.robots import Compat, odometry_readings, odometry_sensor
from navbook.slam import (
    Matching,
    Pairing,
    SlamResult,
    StepResult,
    _phase,
    _step_time,
    check_slam,
    initial_map,
    observe,
    resolve_experiment,
)
from navbook.stats import chi2inv, effective_sample_size, systematic_resample

if TYPE_CHECKING:
    from navbook.io import Experiment

__all__ = ["ParticleSet", "FastSlamResult", "low_variance_resample", "effective_size",
           "weighted_pose", "run_fastslam"]


# ---------------------------------------------------------------------------- helpers
def effective_size(w: NDArray[np.float64]) -> float:
    """Effective sample size ``1 / Σ w_i²`` of normalised weights ``(N,)``
    (:func:`navbook.stats.effective_sample_size`)."""
    return effective_sample_size(w)


def low_variance_resample(w: NDArray[np.float64], rng: np.random.Generator
                          ) -> NDArray[np.intp]:
    """Low-variance (systematic) resampling: indexes ``(N,)`` drawn by weight
    (:func:`navbook.stats.systematic_resample`, Thrun, Burgard & Fox 2005, table 4.4)."""
    return systematic_resample(w, rng)


def weighted_pose(X: NDArray[np.float64], w: NDArray[np.float64]
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Weighted mean ``(3,)`` (circular for θ, in ``[0, 2π)``) and covariance ``(3, 3)``
    of poses ``X (N, 3)`` with normalised weights ``w (N,)``."""
    mean = np.array([float(w @ X[:, 0]), float(w @ X[:, 1]), circular_mean(X[:, 2], w)])
    D = X - mean
    D[:, 2] = (D[:, 2] + math.pi) % (2 * math.pi) - math.pi
    C = (D * w[:, None]).T @ D
    return mean, 0.5 * (C + C.T)


@dataclass
class _ClassMaps:
    """The features of one class in every particle: ``x (N, cap, d)``, ``C (N, cap, d, d)``,
    ``used (N, cap)``, ``ids (N, cap)`` (the map id each slot will get, or −1)."""

    x: NDArray[np.float64]
    C: NDArray[np.float64]
    used: NDArray[np.bool_]
    order: NDArray[np.int64]      # creation order (for map ids), -1 when unused
    busy: NDArray[np.bool_]       # slots already updated in this step

    @classmethod
    def empty(cls, n: int, d: int, cap: int = 8) -> _ClassMaps:
        return cls(np.zeros((n, cap, d)), np.zeros((n, cap, d, d)),
                   np.zeros((n, cap), dtype=bool), -np.ones((n, cap), dtype=np.int64),
                   np.zeros((n, cap), dtype=bool))

    def grow(self) -> None:
        n, cap, d = self.x.shape
        self.x = np.concatenate([self.x, np.zeros((n, cap, d))], axis=1)
        self.C = np.concatenate([self.C, np.zeros((n, cap, d, d))], axis=1)
        self.used = np.concatenate([self.used, np.zeros((n, cap), dtype=bool)], axis=1)
        self.order = np.concatenate([self.order, -np.ones((n, cap), dtype=np.int64)], axis=1)
        self.busy = np.concatenate([self.busy, np.zeros((n, cap), dtype=bool)], axis=1)

    def take(self, idx: NDArray[np.intp]) -> None:
        self.x, self.C = self.x[idx], self.C[idx]
        self.used, self.order, self.busy = self.used[idx], self.order[idx], self.busy[idx]


@dataclass
class ParticleSet:
    """The particles of a FastSLAM run.

    Attributes
    ----------
    X : ndarray, shape (N, 3)
        Poses [m, m, rad].
    logw : ndarray, shape (N,)
        Log weights, normalised (``logsumexp = 0``).
    maps : dict
        ``{feature class: _ClassMaps}``.
    count : ndarray of int, shape (N,)
        Features created per particle (the next creation number).
    """

    X: NDArray[np.float64]
    logw: NDArray[np.float64]
    maps: dict[type, _ClassMaps] = field(default_factory=dict)
    count: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def n(self) -> int:
        return int(self.X.shape[0])

    @property
    def weights(self) -> NDArray[np.float64]:
        return np.exp(self.logw)

    def take(self, idx: NDArray[np.intp]) -> None:
        """Keep particles ``idx`` (copies: no two particles share an array)."""
        self.X = self.X[idx]
        self.count = self.count[idx]
        for cm in self.maps.values():
            cm.take(idx)
        self.logw = np.full(self.n, -math.log(self.n))


def _normalise(logw: NDArray[np.float64]) -> NDArray[np.float64]:
    a = float(logw.max())
    return logw - (a + math.log(float(np.exp(logw - a).sum())))


# ---------------------------------------------------------------------------- one step
def _integrate_all(cls: type[Feature], z: NDArray[np.float64], Cz: NDArray[np.float64],
                   X: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``cls.integrate`` of one observation from every pose ``X (k, 3)`` (no pose
    uncertainty): ``(k, d)``, ``(k, d, d)``."""
    k, d = X.shape[0], cls.dim
    xf, Cf = np.empty((k, d)), np.empty((k, d, d))
    zero = np.zeros((3, 3))
    for i in range(k):
        xf[i], Cf[i], _ = cls.integrate(z, Cz, X[i], zero)
    return xf, Cf


def _observe_one(ps: ParticleSet, cls: type[Feature], z: NDArray[np.float64],
                 Cz: NDArray[np.float64], gate: float, slot: int | None
                 ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Associate, update or create one observation in every particle.

    ``slot`` given (known association): that slot in every particle. Returns the log
    likelihood per particle ``(N,)`` and which particles matched an existing feature.
    """
    N, d = ps.n, cls.dim
    cm = ps.maps.setdefault(cls, _ClassMaps.empty(N, d))
    if slot is not None:
        while slot >= cm.used.shape[1]:
            cm.grow()
    cap = cm.used.shape[1]
    Xr = np.broadcast_to(ps.X[:, None, :], (N, cap, 3)).reshape(-1, 3)
    zp, _, Hm = predict_batch(cls, cm.x.reshape(-1, d), Xr)
    zp, Hm = zp.reshape(N, cap, d), Hm.reshape(N, cap, d, d)
    nu = np.asarray(cls.innovation(z[None, None, :], zp)).reshape(N, cap, d)
    S = np.einsum("nkij,nkjl,nkml->nkim", Hm, cm.C, Hm) + Cz
    valid = cm.used & ~cm.busy
    Sv = np.where(valid[..., None, None], S, np.eye(d))
    sol = np.linalg.solve(Sv, nu[..., None])[..., 0]
    d2 = np.einsum("nki,nki->nk", nu, sol)
    _, logdet = np.linalg.slogdet(2 * math.pi * Sv)
    ll = -0.5 * (d2 + logdet)
    rows = np.arange(N)
    if slot is None:
        ll_m = np.where(valid, ll, -np.inf)
        best = np.argmax(ll_m, axis=1) if cap else np.zeros(N, dtype=np.intp)
        d2b = d2[rows, best] if cap else np.full(N, np.inf)
        match = valid[rows, best] & (d2b < gate) if cap else np.zeros(N, dtype=bool)
    else:
        best = np.full(N, slot, dtype=np.intp)
        match = cm.used[:, slot].copy()
    _, logdet_z = np.linalg.slogdet(2 * math.pi * Cz)
    out = np.full(N, -0.5 * (gate + logdet_z))
    # update the matched features' EKFs
    m = np.flatnonzero(match)
    if m.size:
        b = best[m]
        H, Sm, C = Hm[m, b], S[m, b], cm.C[m, b]
        K = np.einsum("nij,nkj->nik", C, H) @ np.linalg.inv(Sm)        # (k, d, d)
        cm.x[m, b] += np.einsum("nij,nj->ni", K, nu[m, b])
        Cn = C - K @ Sm @ np.swapaxes(K, 1, 2)
        cm.C[m, b] = 0.5 * (Cn + np.swapaxes(Cn, 1, 2))
        cm.busy[m, b] = True
        out[m] = ll[m, b]
    # new features
    f = np.flatnonzero(~match)
    if f.size:
        if slot is None:
            free = ~cm.used[f]
            if not free.any(axis=1).all():
                cm.grow()
                free = ~cm.used[f]
            s = np.argmax(free, axis=1)
        else:
            s = np.full(f.size, slot, dtype=np.intp)
        xf, Cf = _integrate_all(cls, z, Cz, ps.X[f])
        cm.x[f, s], cm.C[f, s] = xf, Cf
        cm.used[f, s] = True
        cm.order[f, s] = ps.count[f]
        ps.count[f] += 1
        cm.busy[f, s] = True
    return out, match


@dataclass
class FastSlamResult(SlamResult):
    """The outcome of :func:`run_fastslam` (a :class:`navbook.slam.SlamResult`).

    Extra attributes: ``particles`` (the final :class:`ParticleSet`), ``n_eff`` (the
    effective sample size after every step, ``(K,)``), ``resamples`` (how many steps
    resampled), ``method`` (``"fastslam"``).
    """

    particles: ParticleSet | None = None
    n_eff: NDArray[np.float64] | None = None
    resamples: int = 0
    method: str = "fastslam"

    def summary(self) -> str:
        x = self.map.x[0:3]
        where = self.experiment.path.name if self.experiment.path else self.experiment.name
        n = self.particles.n if self.particles is not None else 0
        return (f"FastSLAM 1.0 with {n} particles over {self.n_steps} steps of {where}: "
                f"{len(self.map)} features in the heaviest particle, {self.resamples} "
                f"resamplings; final robot pose x = {x[0]:.4f} m, y = {x[1]:.4f} m, "
                f"theta = {x[2]:.4f} rad; {self.seconds:.2f} s.")


def run_fastslam(experiment: Experiment | str | Any, start: int = 1,
                 steps: int | None = None, *, particles: int = 100,
                 rng: np.random.Generator | None = None, seed: int | None = 0,
                 overrides: dict[str, Any] | None = None,
                 associate: Literal["nn", "labels"] | None = None,
                 resample_threshold: float = 0.5, floor: float = 1e-12) -> FastSlamResult:
    """FastSLAM 1.0 over an experiment's data.

    Parameters
    ----------
    experiment : Experiment, str or path-like
        As for :func:`navbook.slam.run_slam`.
    start, steps, overrides
        As for :func:`navbook.slam.run_slam`.
    particles : int
        Number of particles ``N``.
    rng : numpy.random.Generator, optional
        All randomness (motion samples, resampling); default ``default_rng(seed)``.
    seed : int or None
        Used only when ``rng`` is not given.
    associate : None, "nn" or "labels"
        ``None``/``"nn"``: per-particle maximum likelihood with the gate
        ``chi2inv(params.alpha, dim)`` as the new-feature threshold; ``"labels"``: a
        simulated run's known association (:class:`navbook.sim.KnownAssociation`).
    resample_threshold : float
        Resample when the effective sample size is below this fraction of ``N``.
    floor : float
        Variance added to the odometry covariance's diagonal before drawing [m², rad²].

    Returns
    -------
    FastSlamResult
    """
    from navbook import io

    t0 = _time.perf_counter()
    if isinstance(particles, bool) or int(particles) != particles or particles < 1:
        raise ValueError(f"particles must be an integer >= 1, got {particles!r}")
    if not 0.0 <= resample_threshold <= 1.0:
        raise ValueError(f"resample_threshold must be in [0, 1], got {resample_threshold!r}")
    if associate not in (None, "nn", "nnsf", "labels"):
        raise ValueError(f"associate must be 'nn' or 'labels', got {associate!r}")
    rng = rng if rng is not None else np.random.default_rng(seed)
    exp = resolve_experiment(experiment, overrides)
    check_slam(exp)
    known = None
    if associate == "labels":
        from navbook.sim import KnownAssociation

        known = KnownAssociation(exp)
    m0 = initial_map(exp)
    robot = m0.robot
    assert robot is not None
    N = int(particles)
    L0 = np.linalg.cholesky(np.asarray(robot.C) + floor * np.eye(3))
    ps = ParticleSet(np.asarray(robot.x)[None, :] + rng.standard_normal((N, 3)) @ L0.T,
                     np.full(N, -math.log(N)), {}, np.zeros(N, dtype=np.int64))
    sid = odometry_sensor(exp)
    alpha = exp.params.alpha if exp.params.alpha is not None else 0.99
    slots: dict[tuple[type, int], int] = {}     # known association: world id -> slot
    history: list[StepResult] = []
    n_eff: list[float] = []
    resamples = 0
    for step in io.iter_steps(exp, start=start, steps=steps):
        with _phase(exp, step.k, "prediction"):
            readings = odometry_readings(step, sid)
            d, Cd = relative_motion(robot, readings, exp.sensors[sid])
            Ld = np.linalg.cholesky(Cd + floor * np.eye(3))
            D = d[None, :] + rng.standard_normal((N, 3)) @ Ld.T
            c, s = np.cos(ps.X[:, 2]), np.sin(ps.X[:, 2])
            ps.X = np.column_stack([ps.X[:, 0] + c * D[:, 0] - s * D[:, 1],
                                    ps.X[:, 1] + s * D[:, 0] + c * D[:, 1],
                                    np.mod(ps.X[:, 2] + D[:, 2], 2 * math.pi)])
        predicted = weighted_pose(ps.X, ps.weights)
        with _phase(exp, step.k, "observation"):
            local = observe(exp, step)
        for cm in ps.maps.values():
            cm.busy[:] = False
        ll = np.zeros(N)
        best_i = int(np.argmax(ps.logw))
        matched_obs: list[int] = []
        new_obs: list[int] = []
        dropped: list[int] = []
        with _phase(exp, step.k, "update"):
            for i, o in enumerate(local):
                cls = type(o)
                slot = None
                if known is not None:
                    wf = known.world_feature(step.k, o)
                    if wf is None:
                        dropped.append(i)
                        continue
                    slot = slots.setdefault((cls, wf), sum(1 for (c2, _) in slots if c2 is cls))
                gate = chi2inv(alpha, cls.dim)
                lli, match = _observe_one(ps, cls, np.asarray(o.x), np.asarray(o.C), gate,
                                          slot)
                ll += lli
                (matched_obs if match[best_i] else new_obs).append(i)
            ps.logw = _normalise(ps.logw + ll)
        w = ps.weights
        ne = effective_size(w)
        n_eff.append(ne)
        updated = weighted_pose(ps.X, w)
        if ne < resample_threshold * N:
            ps.take(low_variance_resample(w, rng))
            resamples += 1
        pairings = [Pairing(i, -1, -1, float("nan")) for i in matched_obs]
        history.append(StepResult(step.k, _step_time(step, exp), len(readings), predicted,
                                  updated, None, Matching(pairings, new_obs, dropped, None,
                                                          None, {}),
                                  list(range(len(new_obs))), None, _n_obs=len(local)))
    m = _heaviest_map(ps, m0, history)
    return FastSlamResult(m, history, exp, Compat.corrected(), _time.perf_counter() - t0,
                          particles=ps, n_eff=np.array(n_eff), resamples=resamples)


def _heaviest_map(ps: ParticleSet, m0: StochasticMap, history: list[StepResult]
                  ) -> StochasticMap:
    """The weighted mean pose and the heaviest particle's features (creation order)."""
    m = StochasticMap("global map", history[-1].time if history else 0.0)
    robot = m0.robot
    assert robot is not None
    x, C = weighted_pose(ps.X, ps.weights)
    m.add(robot.copy(x=x, C=C))
    i = int(np.argmax(ps.logw))
    feats: list[tuple[int, Feature]] = []
    for cls, cm in ps.maps.items():
        for s in np.flatnonzero(cm.used[i]):
            xf = cm.x[i, s].copy()
            if issubclass(cls, ArLineFeature):
                xf[0] = setangletorange(float(xf[0]))
            feats.append((int(cm.order[i, s]), cls.from_state(None, xf, cm.C[i, s], {})))
    for _, f in sorted(feats, key=lambda t: t[0]):
        m.add(f, id=m.next_id())
    return m
