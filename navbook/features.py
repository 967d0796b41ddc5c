"""Map features behind one small interface: points and (α, r)-lines.

Toolbox counterparts: ``@entity``, ``@pointfeature``, ``@arlinefeature`` (manual 2.6–2.8;
exact equations in ``spec/ALGORITHMS.md`` section 5).

A feature *type* is a subclass of :class:`Feature` with two class attributes and three
class methods; the SLAM code uses nothing else::

    z, H_r, H_m = Cls.predict(x_f, x_r)              # world feature seen from robot pose
    x_f, C_f, G_r = Cls.integrate(z, C_z, x_r, C_r)  # robot-frame observation into world
    nu = Cls.innovation(z_obs, z_pred)               # observed - predicted

``dim`` is the state size and ``kind`` the type name used in map JSON files. Defining a
subclass with a ``kind`` in its class body registers it in :data:`FEATURE_TYPES` (see
:func:`get_feature_class`); :func:`register_feature` registers a class explicitly, e.g.
under an alias. The registry's rules are :mod:`navbook.registry`'s.

A feature *instance* (``PointFeature(id, x, C)``, ``ArLineFeature(id, x, C)``) is one
feature with its own estimate ``x (dim,)`` and covariance ``C (dim, dim)``, in the robot
frame when it comes from the extraction and in the world frame when it sits in a map.

Three hooks let a type keep per-feature data in the map without any code elsewhere
naming it: :meth:`Feature.world_extras` (the extras of a new map feature),
:meth:`Feature.merge_extras` (record a matched observation, e.g. a line's segments) and
:meth:`Feature.differences` (what :func:`navbook.slam.compare_modes` reports). Drawing is
dispatched by class through :data:`navbook.plotting.DRAWERS`.

Two vectorised helpers have generic fallbacks that loop over the scalar methods, so a new
type need not implement them: :meth:`Feature.predict_many` (many features, one robot pose)
and :meth:`Feature.innovation` broadcasting over leading axes.

Angle conventions of the original (spec §5 and §8): :meth:`ArLineFeature.predict` and
:meth:`ArLineFeature.integrate` return α in ``[0, 2π)``; a negative ``r`` means "not
visible from the origin" — ``(α, −r) ≡ (α + π, r)`` — and is kept as is. Lines fresh from
the extraction and map states after an EKF update are never re-wrapped; the innovation
unwraps the α difference with :func:`navbook.geometry.diffangleunwrap`, so both work.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navbook.geometry import diffangleunwrap, setangletorange
from navbook.registry import Registry

__all__ = [
    "Feature",
    "PointFeature",
    "ArLineFeature",
    "register_feature",
    "RangeBearingFeature",
    "get_feature_class",
    "feature_types",
    "FEATURE_TYPES",
    "merge_segments",
]

#: The feature types by ``kind`` (a :class:`navbook.registry.Registry`: one case rule,
#: an error on a duplicate kind, :class:`navbook.registry.UnknownNameError` on lookup).
FEATURE_TYPES: Registry[type[Feature]] = Registry("feature type")


def register_feature(cls: type[Feature], kind: str | None = None, *,
                     replace: bool = False) -> type[Feature]:
    """Register a feature class under ``kind`` (default: ``cls.kind``).

    Subclasses of :class:`Feature` that set ``kind`` in their class body are registered
    automatically (``class Mine(Feature, replace=True)`` to take over a kind); use this
    for an alias or a class defined without ``kind``. Usable as a decorator.

    Parameters
    ----------
    cls : type
        A subclass of :class:`Feature` with integer ``dim >= 1``.
    kind : str, optional
        Type name, as written in the ``type`` field of a map JSON entity.
    replace : bool
        Allow taking a kind that another class holds. Without it that is a
        :class:`navbook.registry.DuplicateNameError` (re-defining the same class — a
        re-run notebook cell — is not a duplicate).

    Returns
    -------
    type
        ``cls`` itself.
    """
    if not (isinstance(cls, type) and issubclass(cls, Feature)):
        raise TypeError(f"{cls!r} is not a subclass of navbook.features.Feature")
    name = kind if kind is not None else getattr(cls, "kind", None)
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"feature class {cls.__name__} needs a non-empty string kind")
    dim = getattr(cls, "dim", None)
    if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
        raise ValueError(f"feature class {cls.__name__} needs an integer dim >= 1, got {dim!r}")
    return FEATURE_TYPES.register(name, cls, replace=replace)


def get_feature_class(kind: str) -> type[Feature]:
    """Return the feature class registered under ``kind`` (case-insensitive).

    Raises
    ------
    navbook.registry.UnknownNameError
        (a ``KeyError``) if no class is registered under that name; the message suggests
        the closest kind and lists the known ones.
    """
    return FEATURE_TYPES.get(kind)


def feature_types() -> dict[str, type[Feature]]:
    """A copy of the registry ``{kind: class}``."""
    return FEATURE_TYPES.as_dict()


def _vec(a: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    """``a`` as a new float array of shape ``(n,)`` (never the caller's array)."""
    v = np.array(a, dtype=float).reshape(-1) if np.ndim(a) else np.array([a], float)
    if v.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {np.shape(a)}")
    if np.isnan(v).any():
        raise ValueError(f"{name} contains NaN: {v!r}")
    return v


def _mat(a: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    m = np.asarray(a, dtype=float)
    if m.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n}, {n}), got {m.shape}")
    if np.isnan(m).any():
        raise ValueError(f"{name} contains NaN")
    return m


class Feature:
    """Base class of all map features (toolbox ``@entity``).

    Subclasses set the class attributes ``dim`` (state size) and ``kind`` (type name in
    map files) and implement :meth:`predict`, :meth:`integrate` and, if the state holds
    angles, :meth:`innovation`.

    Parameters
    ----------
    id : int or None
        Identifier (the map assigns one when ``None``).
    x : array_like, shape (dim,)
        Feature state; copied (like ``C``), so the feature never shares the caller's
        array.
    C : array_like, shape (dim, dim), optional
        Its covariance (zeros if omitted); copied.
    """

    dim: ClassVar[int]
    kind: ClassVar[str]
    #: Human-readable type name used by ``repr`` (toolbox display text).
    typename: ClassVar[str] = "feature"

    def __init_subclass__(cls, replace: bool = False, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if "kind" in cls.__dict__:
            register_feature(cls, replace=replace)

    def __init__(self, id: int | None, x: ArrayLike, C: ArrayLike | None = None) -> None:
        self.id = None if id is None else int(id)
        self.x = _vec(x, self.dim, f"{type(self).__name__}.x")
        self.C = (np.zeros((self.dim, self.dim)) if C is None
                  else _mat(C, self.dim, f"{type(self).__name__}.C").copy())

    # ------------------------------------------------------------------ interface
    @classmethod
    def predict(cls, x_f: ArrayLike, x_r: ArrayLike
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Measurement prediction: the world feature ``x_f`` seen from robot pose ``x_r``.

        Parameters
        ----------
        x_f : array_like, shape (dim,)
            Feature in the world frame.
        x_r : array_like, shape (3,)
            Robot pose ``(x, y, θ)`` in the world frame [m, m, rad].

        Returns
        -------
        z : ndarray, shape (dim,)
            The feature in the robot frame.
        H_r : ndarray, shape (dim, 3)
            Jacobian of ``z`` with respect to ``x_r``.
        H_m : ndarray, shape (dim, dim)
            Jacobian of ``z`` with respect to ``x_f``.
        """
        raise NotImplementedError

    @classmethod
    def integrate(cls, z: ArrayLike, C_z: ArrayLike, x_r: ArrayLike, C_r: ArrayLike
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Transform a robot-frame observation into the world frame.

        Parameters
        ----------
        z : array_like, shape (dim,)
            Observation in the robot frame.
        C_z : array_like, shape (dim, dim)
            Its covariance.
        x_r : array_like, shape (3,)
            Robot pose in the world frame.
        C_r : array_like, shape (3, 3)
            Robot pose covariance.

        Returns
        -------
        x_f : ndarray, shape (dim,)
            The feature in the world frame.
        C_f : ndarray, shape (dim, dim)
            Its covariance ``G_r C_r G_rᵀ + G_z C_z G_zᵀ`` (robot uncertainty included).
        G_r : ndarray, shape (dim, 3)
            Jacobian of ``x_f`` with respect to ``x_r``; the new feature's
            cross-covariance with entity ``j`` of a map is ``G_r C_Rj``.
        """
        raise NotImplementedError

    @classmethod
    def innovation(cls, z_obs: ArrayLike, z_pred: ArrayLike) -> NDArray[np.float64]:
        """Innovation ``z_obs − z_pred`` (toolbox ``calcinnovation``).

        Both arguments have shape ``(..., dim)`` and broadcast. The default is the plain
        difference; types with angles override it to unwrap them.
        """
        return np.asarray(z_obs, dtype=float) - np.asarray(z_pred, dtype=float)

    @classmethod
    def predict_many(cls, X_f: ArrayLike, x_r: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """:meth:`predict` for ``m`` features of this type at once.

        Parameters
        ----------
        X_f : array_like, shape (m, dim)
        x_r : array_like, shape (3,)

        Returns
        -------
        Z : ndarray, shape (m, dim)
        H_r : ndarray, shape (m, dim, 3)
        H_m : ndarray, shape (m, dim, dim)

        Notes
        -----
        The generic version loops over :meth:`predict`; point and line features
        override it with vectorised code that gives the same numbers.
        """
        X = np.asarray(X_f, dtype=float).reshape(-1, cls.dim)
        m, d = X.shape[0], cls.dim
        Z = np.empty((m, d))
        Hr = np.empty((m, d, 3))
        Hm = np.empty((m, d, d))
        for i in range(m):
            Z[i], Hr[i], Hm[i] = cls.predict(X[i], x_r)
        return Z, Hr, Hm

    # ------------------------------------------------------------------ instances
    def extras(self) -> dict[str, Any]:
        """Type-specific, JSON-serialisable attributes besides id, x and C (default none)."""
        return {}

    @classmethod
    def from_state(cls, id: int | None, x: ArrayLike, C: ArrayLike,
                   extras: dict[str, Any] | None = None) -> Feature:
        """Build an instance from state, covariance and :meth:`extras` (map JSON load)."""
        return cls(id, x, C, **(extras or {}))

    def copy(self) -> Feature:
        """A deep copy."""
        return type(self).from_state(self.id, self.x.copy(), self.C.copy(),
                                     _copy_extras(self.extras()))

    # ------------------------------------------------------------------ hooks of the map
    def world_extras(self, x_r: NDArray[np.float64]) -> dict[str, Any]:
        """The extras of the map feature this robot-frame observation becomes.

        The SLAM loop calls it when it adds the observation to the map
        (:func:`navbook.slam.integrate_new`) with the updated robot pose ``x_r (3,)``;
        the result goes to :meth:`from_state`. Default: none (lines: the observed segments
        in the world frame).
        """
        return {}

    def merge_extras(self, extras: dict[str, Any], x_r: NDArray[np.float64],
                     x_f: NDArray[np.float64]) -> None:
        """Record this observation in the ``extras`` of the map feature it was matched to.

        The SLAM loop calls it after the EKF update, in place: ``extras`` is the map
        entry's dict, ``x_r (3,)`` the updated robot pose and ``x_f (dim,)`` the updated
        state of the map feature. Default: nothing (lines add their observed segments,
        world frame, to ``extras["endpoints"]``).
        """

    @classmethod
    def fuse_extras(cls, kept: dict[str, Any], removed: dict[str, Any],
                    x_f: NDArray[np.float64]) -> None:
        """Two map features found to be one were merged: record the ``removed`` one's
        extras in the ``kept`` one's, in place (:mod:`navbook.management`). ``x_f (dim,)``
        is the fused state. Default: nothing (lines: the segments of both, merged along
        the fused line).
        """

    @classmethod
    def differences(cls, x_a: ArrayLike, x_b: ArrayLike) -> dict[str, float]:
        """Named sizes of the difference between two estimates of one feature.

        :func:`navbook.slam.compare_modes` reports the largest of each name over the map.
        Default: ``{kind: max |x_a - x_b|}`` (points: ``point_position`` [m]; lines:
        ``line_alpha`` [rad], ``line_r`` [m]).
        """
        d = np.abs(np.asarray(x_a, dtype=float) - np.asarray(x_b, dtype=float))
        return {cls.kind: float(d.max(initial=0.0))}

    def draw(self, ax: Any = None, **kw: Any) -> Any:
        """Draw the feature (delegates to :func:`navbook.plotting.draw_feature`).

        Parameters
        ----------
        ax : matplotlib Axes, optional
        **kw
            Passed on (e.g. ``ids=True``, ``color='b'``, matplotlib keywords).

        Returns
        -------
        The matplotlib artists created.
        """
        from navbook.plotting import draw_feature

        return draw_feature(self, ax=ax, **kw)

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        assert isinstance(other, Feature)
        return (self.id == other.id and np.array_equal(self.x, other.x)
                and np.array_equal(self.C, other.C))

    __hash__ = None  # type: ignore[assignment]

    def _state_lines(self) -> list[str]:
        return [f"x = {np.array2string(self.x, precision=5)}"]

    def __repr__(self) -> str:
        head = f"{self.typename} id = {self.id}"
        c = np.array2string(self.C, precision=5, prefix="C = ")
        return "\n".join([head, *self._state_lines(), f"C = {c}"])

    def __str__(self) -> str:
        return repr(self)


def merge_segments(segments: NDArray[np.float64], alpha: float) -> NDArray[np.float64]:
    """Merge the segments of one line that overlap along it.

    Every segment is projected on the direction ``(−sin α, cos α)`` of the line; segments
    whose projections overlap or touch become one, from the endpoint with the smallest
    projection to the one with the largest (both kept as observed, so a single segment
    is unchanged). Disjoint segments stay apart (a door in a wall stays a gap).

    Parameters
    ----------
    segments : ndarray, shape (k, 2, 2)
        First and last point of each segment, world frame [m].
    alpha : float
        The line's angle [rad] (its normal direction).

    Returns
    -------
    ndarray, shape (k', 2, 2)
        ``k' ≤ k`` segments ordered along the line, each oriented along it.
    """
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    if len(seg) < 2:
        return seg
    u = np.array([-np.sin(alpha), np.cos(alpha)])
    t = seg @ u                                             # (k, 2) positions along the line
    flip = t[:, 0] > t[:, 1]
    seg = np.where(flip[:, None, None], seg[:, ::-1], seg)
    t = np.sort(t, axis=1)
    order = np.argsort(t[:, 0], kind="stable")
    seg, t = seg[order], t[order]
    reach = np.maximum.accumulate(t[:, 1])                  # furthest end so far
    first = np.flatnonzero(np.concatenate([[True], t[1:, 0] > reach[:-1]]))
    if len(first) == len(seg):
        return seg
    last = np.concatenate([first[1:], [len(seg)]]) - 1
    out = seg[first].copy()                                 # each run starts at its first start
    for r, (a, b) in enumerate(zip(first, last, strict=True)):
        if b > a:
            out[r, 1] = seg[a + int(np.argmax(t[a:b + 1, 1])), 1]
    return out


def _to_world(points: NDArray[np.float64], x_r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Robot-frame points ``(..., 2)`` in the world frame of the robot pose ``x_r``."""
    c, s = np.cos(x_r[2]), np.sin(x_r[2])
    Rm = np.array([[c, -s], [s, c]])
    return points @ Rm.T + x_r[:2]


def _copy_extras(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


# ---------------------------------------------------------------------- points
class PointFeature(Feature):
    """Point feature ``p = (x, y)`` [m] with 2×2 covariance (toolbox ``pointfeature``).

    Examples
    --------
    >>> p = PointFeature(201, [-1, 3], 0.001 * np.eye(2))
    >>> p.x
    array([-1.,  3.])
    """

    dim: ClassVar[int] = 2
    kind: ClassVar[str] = "point"
    typename: ClassVar[str] = "point feature"

    @classmethod
    def differences(cls, x_a: ArrayLike, x_b: ArrayLike) -> dict[str, float]:
        """``point_position``: the distance [m] of the two points."""
        return {"point_position": float(np.hypot(*(np.asarray(x_a) - np.asarray(x_b))))}

    @classmethod
    def predict(cls, x_f: ArrayLike, x_r: ArrayLike
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Point in the robot frame: ``p_R = (⊖x_WR) ⊕ (p_W, 0)`` (``pointfeature/predict``).

        ``H_r = [J1⊕(⊖x_WR, p_W) J⊖(x_WR)]`` and ``H_m = J2⊕(⊖x_WR)``, rows 1–2
        (spec §5), written out: with ``d = p_W − (x, y)``, ``p_R = Rᵀ(θ) d``,
        ``H_r = [[−c, −s, y_R], [s, −c, −x_R]]``, ``H_m = Rᵀ(θ)``.

        See :meth:`Feature.predict` for shapes.
        """
        px, py = (float(v) for v in np.asarray(x_f, dtype=float).reshape(2))
        xr, yr, th = (float(v) for v in np.asarray(x_r, dtype=float).reshape(3))
        c, s = math.cos(th), math.sin(th)
        dx, dy = px - xr, py - yr
        zx = dx * c + dy * s
        zy = -dx * s + dy * c
        z = np.array([zx, zy])
        H_r = np.array([[-c, -s, zy], [s, -c, -zx]])
        H_m = np.array([[c, s], [-s, c]])
        return z, H_r, H_m

    @classmethod
    def predict_many(cls, X_f: ArrayLike, x_r: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Vectorised :meth:`predict`; shapes as in :meth:`Feature.predict_many`."""
        X = np.asarray(X_f, dtype=float).reshape(-1, 2)
        xr, yr, th = (float(v) for v in np.asarray(x_r, dtype=float).reshape(3))
        c, s = math.cos(th), math.sin(th)
        dx, dy = X[:, 0] - xr, X[:, 1] - yr
        zx = dx * c + dy * s
        zy = -dx * s + dy * c
        m = X.shape[0]
        Hr = np.empty((m, 2, 3))
        Hr[:, 0, 0] = -c
        Hr[:, 0, 1] = -s
        Hr[:, 0, 2] = zy
        Hr[:, 1, 0] = s
        Hr[:, 1, 1] = -c
        Hr[:, 1, 2] = -zx
        Hm = np.broadcast_to(np.array([[c, s], [-s, c]]), (m, 2, 2)).copy()
        return np.stack([zx, zy], axis=-1), Hr, Hm

    @classmethod
    def integrate(cls, z: ArrayLike, C_z: ArrayLike, x_r: ArrayLike, C_r: ArrayLike
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Point into the world: ``p_W = x_WR ⊕ (p_R, 0)`` (``pointfeature/integrate``).

        ``G = [J1⊕(x_WR, p_R), J2⊕(x_WR)]``, ``C_W = G blkdiag(C_R, C_p) Gᵀ`` (upper-left
        2×2 block), ``G_r = G[0:2, 0:3]`` (spec §5). See :meth:`Feature.integrate`.
        """
        px, py = (float(v) for v in np.asarray(z, dtype=float).reshape(2))
        xr, yr, th = (float(v) for v in np.asarray(x_r, dtype=float).reshape(3))
        Cz = np.asarray(C_z, dtype=float).reshape(2, 2)
        Cr = np.asarray(C_r, dtype=float).reshape(3, 3)
        c, s = math.cos(th), math.sin(th)
        x_f = np.array([px * c - py * s + xr, px * s + py * c + yr])
        G_r = np.array([[1.0, 0.0, -px * s - py * c], [0.0, 1.0, px * c - py * s]])
        G_z = np.array([[c, -s], [s, c]])
        C_f = G_r @ Cr @ G_r.T + G_z @ Cz @ G_z.T
        return x_f, C_f, G_r


class RangeBearingFeature(PointFeature):
    """A point seen by a range–bearing sensor: world state ``p = (x, y)`` [m], robot-frame
    observation ``z = (ρ, φ)`` (range [m], bearing [rad] from the robot's x axis).

    Toolbox counterpart: none (the localization chapter derives this model). In a map it
    is a point (drawn and compared as one); only its measurement model differs from
    :class:`PointFeature`'s Cartesian one:
    ``ρ = |d|``, ``φ = atan2(d_y, d_x)`` with ``d = Rᵀ(θ) (p − (x_r, y_r))``.
    """

    kind: ClassVar[str] = "rbpoint"
    typename: ClassVar[str] = "range-bearing point feature"

    @classmethod
    def predict(cls, x_f: ArrayLike, x_r: ArrayLike
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``z = (ρ, φ)`` of world point ``x_f`` from pose ``x_r``; ``H = J_polar(d) ·
        [H_r, H_m]`` of :meth:`PointFeature.predict`, with
        ``J_polar = [[d_x/ρ, d_y/ρ], [−d_y/ρ², d_x/ρ²]]``. See :meth:`Feature.predict`."""
        Z, Hr, Hm = cls.predict_many(np.asarray(x_f, dtype=float).reshape(1, 2), x_r)
        return Z[0], Hr[0], Hm[0]

    @classmethod
    def predict_many(cls, X_f: ArrayLike, x_r: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Vectorised :meth:`predict`; shapes as in :meth:`Feature.predict_many`."""
        D, Hr_c, Hm_c = PointFeature.predict_many(X_f, x_r)
        dx, dy = D[:, 0], D[:, 1]
        rho2 = dx * dx + dy * dy
        rho = np.sqrt(rho2)
        J = np.empty((D.shape[0], 2, 2))
        J[:, 0, 0] = dx / rho
        J[:, 0, 1] = dy / rho
        J[:, 1, 0] = -dy / rho2
        J[:, 1, 1] = dx / rho2
        Z = np.stack([rho, np.arctan2(dy, dx)], axis=-1)
        return Z, J @ Hr_c, J @ Hm_c

    @classmethod
    def integrate(cls, z: ArrayLike, C_z: ArrayLike, x_r: ArrayLike, C_r: ArrayLike
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``p_W = x_WR ⊕ (ρ cos φ, ρ sin φ)``; ``G_z = R(θ) [[cos φ, −ρ sin φ],
        [sin φ, ρ cos φ]]``, ``G_r`` as for :meth:`PointFeature.integrate`. See
        :meth:`Feature.integrate`."""
        rho, phi = (float(v) for v in np.asarray(z, dtype=float).reshape(2))
        cp, sp = math.cos(phi), math.sin(phi)
        Jz = np.array([[cp, -rho * sp], [sp, rho * cp]])
        Cz = Jz @ np.asarray(C_z, dtype=float).reshape(2, 2) @ Jz.T
        return PointFeature.integrate([rho * cp, rho * sp], Cz, x_r, C_r)

    @classmethod
    def innovation(cls, z_obs: ArrayLike, z_pred: ArrayLike) -> NDArray[np.float64]:
        """``(ρ_obs − ρ_pred, diffangleunwrap(φ_obs, φ_pred))``, broadcasting over
        ``(..., 2)``."""
        zo = np.asarray(z_obs, dtype=float)
        zp = np.asarray(z_pred, dtype=float)
        dphi = diffangleunwrap(zo[..., 1], zp[..., 1])
        return np.stack(np.broadcast_arrays(zo[..., 0] - zp[..., 0], np.asarray(dphi)),
                        axis=-1)


# ---------------------------------------------------------------------- lines
class ArLineFeature(Feature):
    """Infinite (α, r)-line ``x cos α + y sin α = r`` (toolbox ``arlinefeature``).

    α in rad, r in m. **Erratum**: the manual prints ``x sin α + y cos α − r = 0``.
    A negative ``r`` encodes a line not visible from the origin of its frame:
    ``(α, −r) ≡ (α + π, r)``.

    Parameters
    ----------
    id, x, C
        As for :class:`Feature`; ``x = (α, r)``.
    endpoints : array_like, shape (k, 2, 2), optional
        First and last point ``(x, y)`` [m] of each of the ``k`` observed segments that
        support the line (in the same frame as the line). Stored as a map extra.

    Examples
    --------
    >>> l = ArLineFeature(10, [-np.pi / 3, 2], 0.001 * np.eye(2))
    >>> l.x.round(4)
    array([-1.0472,  2.    ])
    """

    dim: ClassVar[int] = 2
    kind: ClassVar[str] = "arline"
    typename: ClassVar[str] = "alpha,r line feature"

    def __init__(self, id: int | None, x: ArrayLike, C: ArrayLike | None = None,
                 endpoints: ArrayLike | None = None) -> None:
        super().__init__(id, x, C)
        if endpoints is None:
            self.endpoints: NDArray[np.float64] | None = None
        else:
            e = np.asarray(endpoints, dtype=float)
            if e.ndim == 2 and e.shape == (2, 2):
                e = e[None]
            if e.ndim != 3 or e.shape[1:] != (2, 2):
                raise ValueError(f"endpoints must have shape (k, 2, 2), got {e.shape}")
            self.endpoints = e.copy()

    def extras(self) -> dict[str, Any]:
        return {} if self.endpoints is None else {"endpoints": self.endpoints}

    def world_extras(self, x_r: NDArray[np.float64]) -> dict[str, Any]:
        """``{"endpoints": (k, 2, 2)}``: the observed segments in the world frame."""
        if self.endpoints is None:
            return {}
        return {"endpoints": _to_world(self.endpoints, x_r)}

    def merge_extras(self, extras: dict[str, Any], x_r: NDArray[np.float64],
                     x_f: NDArray[np.float64]) -> None:
        """Add the observed segments (world frame) to ``extras["endpoints"]``, merged with
        those it holds along the updated line ``x_f`` (:func:`merge_segments`)."""
        if self.endpoints is None:
            return
        seg = _to_world(self.endpoints, x_r)
        old = extras.get("endpoints")
        if old is not None:   # merged along the updated line: a handful of segments
            seg = merge_segments(np.concatenate([old, seg]), float(x_f[0]))
        extras["endpoints"] = seg

    @classmethod
    def fuse_extras(cls, kept: dict[str, Any], removed: dict[str, Any],
                    x_f: NDArray[np.float64]) -> None:
        """The segments of both lines, merged along the fused line ``x_f`` (world frame)."""
        a, b = kept.get("endpoints"), removed.get("endpoints")
        if b is None:
            return
        seg = np.asarray(b) if a is None else np.concatenate([a, b])
        kept["endpoints"] = merge_segments(seg, float(x_f[0]))

    @classmethod
    def differences(cls, x_a: ArrayLike, x_b: ArrayLike) -> dict[str, float]:
        """``line_alpha`` (|Δα| unwrapped, rad) and ``line_r`` (|Δr|, m)."""
        return {"line_alpha": abs(float(diffangleunwrap(x_a[0], x_b[0]))),
                "line_r": abs(float(x_a[1] - x_b[1]))}

    def _state_lines(self) -> list[str]:
        return [f"alpha = {self.x[0]:.5g}", f"r = {self.x[1]:.5g}"]

    @classmethod
    def predict(cls, x_f: ArrayLike, x_r: ArrayLike
                ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Line in the robot frame (``arlinefeature/predict``, spec §5).

        ``r_R = r_W − x cos α_W − y sin α_W``, ``α_R = wrap0(α_W − θ)`` in ``[0, 2π)``;
        ``H_r = [[0, 0, −1], [−cos α_W, −sin α_W, 0]]``,
        ``H_m = [[1, 0], [x sin α_W − y cos α_W, 1]]``. ``r_R`` may be negative (the line
        is then not visible from the robot); it is not re-normalised.
        See :meth:`Feature.predict` for shapes.
        """
        a, r = (float(v) for v in np.asarray(x_f, dtype=float).reshape(2))
        xr, yr, th = (float(v) for v in np.asarray(x_r, dtype=float).reshape(3))
        ca, sa = math.cos(a), math.sin(a)
        z = np.array([setangletorange(a - th), r - xr * ca - yr * sa])
        H_r = np.array([[0.0, 0.0, -1.0], [-ca, -sa, 0.0]])
        H_m = np.array([[1.0, 0.0], [xr * sa - yr * ca, 1.0]])
        return z, H_r, H_m

    @classmethod
    def predict_many(cls, X_f: ArrayLike, x_r: ArrayLike
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Vectorised :meth:`predict`; shapes as in :meth:`Feature.predict_many`."""
        X = np.asarray(X_f, dtype=float).reshape(-1, 2)
        xr, yr, th = (float(v) for v in np.asarray(x_r, dtype=float).reshape(3))
        a, r = X[:, 0], X[:, 1]
        ca, sa = np.cos(a), np.sin(a)
        m = X.shape[0]
        alpha = setangletorange(a - th)
        Hr = np.zeros((m, 2, 3))
        Hr[:, 0, 2] = -1.0
        Hr[:, 1, 0] = -ca
        Hr[:, 1, 1] = -sa
        Hm = np.zeros((m, 2, 2))
        Hm[:, 0, 0] = 1.0
        Hm[:, 1, 1] = 1.0
        Hm[:, 1, 0] = xr * sa - yr * ca
        return np.stack([alpha, r - xr * ca - yr * sa], axis=-1), Hr, Hm

    @classmethod
    def integrate(cls, z: ArrayLike, C_z: ArrayLike, x_r: ArrayLike, C_r: ArrayLike
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Line into the world (``arlinefeature/integrate``, spec §5).

        With ``β = α_R + θ``: ``α_W = wrap0(β)`` in ``[0, 2π)``,
        ``r_W = r_R + x cos β + y sin β`` (kept even when negative — re-normalising it
        changes the original's results); ``G_r = [[0, 0, 1], [cos β, sin β,
        y cos β − x sin β]]``, ``G_z = [[1, 0], [y cos β − x sin β, 1]]``,
        ``C_W = G_r C_R G_rᵀ + G_z C_l G_zᵀ``. See :meth:`Feature.integrate`.
        """
        a, r = (float(v) for v in np.asarray(z, dtype=float).reshape(2))
        xr, yr, th = (float(v) for v in np.asarray(x_r, dtype=float).reshape(3))
        Cz = np.asarray(C_z, dtype=float).reshape(2, 2)
        Cr = np.asarray(C_r, dtype=float).reshape(3, 3)
        b = a + th
        cb, sb = math.cos(b), math.sin(b)
        x_f = np.array([setangletorange(b), r + xr * cb + yr * sb])
        g = yr * cb - xr * sb
        G_r = np.array([[0.0, 0.0, 1.0], [cb, sb, g]])
        G_z = np.array([[1.0, 0.0], [g, 1.0]])
        C_f = G_r @ Cr @ G_r.T + G_z @ Cz @ G_z.T
        return x_f, C_f, G_r

    @classmethod
    def innovation(cls, z_obs: ArrayLike, z_pred: ArrayLike) -> NDArray[np.float64]:
        """``(diffangleunwrap(α_obs, α_pred), r_obs − r_pred)``, broadcasting over ``(..., 2)``.

        Toolbox ``arlinefeature/calcinnovation``. The r difference is taken as is, also
        when one of the r is negative (the original does the same).
        """
        zo = np.asarray(z_obs, dtype=float)
        zp = np.asarray(z_pred, dtype=float)
        if zo.ndim == 0 or zp.ndim == 0 or zo.shape[-1] != 2 or zp.shape[-1] != 2:
            raise ValueError(f"z_obs and z_pred must have shape (..., 2), got {zo.shape} "
                             f"and {zp.shape}")
        da = diffangleunwrap(zo[..., 0], zp[..., 0])
        dr = zo[..., 1] - zp[..., 1]
        return np.stack(np.broadcast_arrays(np.asarray(da), dr), axis=-1)

    @staticmethod
    def visible_form(x: ArrayLike) -> NDArray[np.float64]:
        """The line with ``r >= 0`` and ``α`` in ``[0, 2π)``: ``(α, −r) → (α + π, r)``.

        Parameters
        ----------
        x : array_like, shape (2,) or (..., 2)

        Returns
        -------
        ndarray, same shape
        """
        v = np.array(x, dtype=float)
        neg = v[..., 1] < 0
        v[..., 0] = np.where(neg, v[..., 0] + math.pi, v[..., 0])
        v[..., 1] = np.abs(v[..., 1])
        v[..., 0] = setangletorange(v[..., 0])
        return v

