"""The stochastic map: one state vector, one dense covariance, an index of entities.

Toolbox counterpart: ``@map`` (manual 2.9; the SLAM step that uses it is spec §8).

The state is ``x = [x_R; f_1; …; f_m]`` — the robot first (when there is one), then the
features in insertion order — with one dense covariance ``C (n, n)``. There are no
per-block Python objects: the entity index only records, per entity, its id, its class,
where it sits in the state and its extras (e.g. a line's segment endpoints).

Storage grows amortised: ``x`` and ``C`` are views of larger buffers, so :meth:`add`
costs ``O(n · dim)`` and only an occasional reallocation copies the whole matrix. The
views :attr:`StochasticMap.x` and :attr:`StochasticMap.C` are writable (the SLAM loop
updates them in place) but are invalidated by the next :meth:`~StochasticMap.add`; take
them again after adding. :meth:`~StochasticMap.state` returns copies.

Map files are JSON::

    {"format": "navbook-map", "version": 1, "name": "global map", "time": 0.0,
     "state": [...],                       # n numbers
     "covariance": [[...], ...],           # n rows of n numbers, or "zero"
     "entities": [{"type": "robotdd", "id": 0, "index": [0, 1, 2],
                   "extras": {"name": "Piggy", "rl": 0.2, ...}},
                  {"type": "point", "id": 101, "index": [3, 4], "extras": {}}, ...]}

``index`` lists the entity's 0-based positions in ``state``; ``type`` is the feature
class's ``kind`` (see :func:`navbook.features.get_feature_class`), so a new feature type
registered with :mod:`navbook.features` is saved and loaded with no change here.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterable, Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from navbook.features import Feature, get_feature_class
from navbook.io.errors import NavbookInputError, excerpt
from navbook.io.files import parse_json, read_text
from navbook.robots import DiffDriveRobot, Robot, get_robot_class  # noqa: F401

__all__ = ["StochasticMap", "MapEntry", "MapFileError"]

FORMAT = "navbook-map"
VERSION = 1
#: Largest |coordinate| (m, rad, or a line's r in m) of a map loaded from a file: the
#: setups' bound on ``robot.x``. A feature at 1e15 m makes every innovation covariance
#: lose all its digits (the matching then fails in LinAlgError).
MAX_COORDINATE = 1e6
#: Longest state of a loaded map (its dense covariance is 2 GB).
MAX_LOADED_STATE = 16384
#: Largest |covariance entry| of a loaded map (m², rad²): the setups' bound on ``robot.C``.
MAX_VARIANCE = 1e8


class MapFileError(NavbookInputError):
    """A map JSON file that cannot be read; the message names the file, line or field."""

    kind = "map file"


class _Rec:
    """Index record of one entity (internal; mutable so that a robot can be prepended)."""

    __slots__ = ("id", "cls", "start", "dim", "extras")

    def __init__(self, id: int, cls: type, start: int, dim: int, extras: dict[str, Any]):
        self.id = id
        self.cls = cls
        self.start = start
        self.dim = dim
        self.extras = extras


class MapEntry:
    """One entity of a :class:`StochasticMap`, as yielded by iterating over the map.

    Attributes
    ----------
    id : int
        Entity identifier.
    cls : type
        Its class (a :class:`~navbook.features.Feature` subclass, or
        :class:`~navbook.robots.DiffDriveRobot`).
    kind : str
        ``cls.kind``, the type name of map files.
    slice : slice
        Its positions in the map state: ``map.x[e.slice]``, ``map.C[e.slice, e.slice]``.
    extras : dict
        Type-specific attributes (line endpoints, robot name and kinematics); mutable,
        changes are kept by the map.
    """

    __slots__ = ("_map", "id", "cls", "slice", "extras")

    def __init__(self, m: StochasticMap, rec: _Rec) -> None:
        self._map = m
        self.id = rec.id
        self.cls = rec.cls
        self.slice = slice(rec.start, rec.start + rec.dim)
        self.extras = rec.extras

    @property
    def kind(self) -> str:
        return self.cls.kind

    @property
    def dim(self) -> int:
        return self.slice.stop - self.slice.start

    @property
    def x(self) -> NDArray[np.float64]:
        """Current state of the entity, shape ``(dim,)``: a read-only copy (write
        ``map.x[e.slice]`` to change the map)."""
        return _frozen(self._map.x[self.slice].copy())

    @property
    def C(self) -> NDArray[np.float64]:
        """Current covariance block, shape ``(dim, dim)``: a read-only copy (write
        ``map.C[e.slice, e.slice]`` to change the map)."""
        return _frozen(self._map.C[self.slice, self.slice].copy())

    def feature(self) -> Feature:
        """The entity as a stand-alone feature object (world frame, copies)."""
        if not issubclass(self.cls, Feature):
            raise TypeError(f"entity {self.id} is a {self.kind}, not a feature")
        return self.cls.from_state(self.id, self.x, self.C, _copy_extras(self.extras))

    def __repr__(self) -> str:
        return (f"MapEntry(id={self.id}, kind={self.kind!r}, "
                f"slice={self.slice.start}:{self.slice.stop})")


def _copy_extras(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` made read-only: a snapshot of the map whose writes would be lost raises."""
    a.flags.writeable = False
    return a


def _read_only(r: Robot) -> Robot:
    """The robot with read-only ``x`` and ``C`` (see :attr:`StochasticMap.robot`)."""
    for name in ("x", "C"):
        v = getattr(r, name, None)
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
    return r


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        return {str(k): _jsonable(w) for k, w in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(w) for w in v]
    return v


class StochasticMap:
    """Stochastic map of a robot and features (toolbox ``map``).

    Parameters
    ----------
    name : str
        Map name (the manual's ``'global map'``).
    time : float
        Discrete time index or timestamp.

    Examples
    --------
    The manual's mini-tutorial (section 1.2.3):

    >>> from navbook.features import PointFeature, ArLineFeature
    >>> G = StochasticMap('global map', 0)
    >>> G.add(DiffDriveRobot('Piggy', [1, 2, np.pi / 6], 0.001 * np.eye(3),
    ...                      0.2, 0.2, 0.5, 4, 0))
    0
    >>> G.add(PointFeature(101, [-2, 2], [[0.01, 0.002], [0.002, 0.03]]))
    101
    >>> G.add(ArLineFeature(201, [-np.pi / 3, 2], 0.001 * np.eye(2)))
    201
    >>> G.size, [e.id for e in G]
    (7, [101, 201])
    """

    def __init__(self, name: str = "global map", time: float = 0.0) -> None:
        self.name = str(name)
        self.time = float(time)
        self._n = 0
        self._xb = np.zeros(0)
        self._Cb = np.zeros((0, 0))
        self._recs: list[_Rec] = []
        self._by_id: dict[int, _Rec] = {}
        self._groups: dict[type, tuple[list[int], NDArray[np.intp]]] | None = None

    # ------------------------------------------------------------------ storage
    @property
    def size(self) -> int:
        """Length ``n`` of the state vector."""
        return self._n

    @property
    def x(self) -> NDArray[np.float64]:
        """The state, shape ``(n,)``: a writable view, invalidated by the next ``add``."""
        return self._xb[: self._n]

    @property
    def C(self) -> NDArray[np.float64]:
        """The covariance, shape ``(n, n)``: a writable (non-contiguous) view, invalidated by
        the next ``add``."""
        return self._Cb[: self._n, : self._n]

    @property
    def capacity(self) -> int:
        """State length the buffers can hold before the next reallocation."""
        return self._xb.shape[0]

    def reserve(self, n: int) -> None:
        """Make room for a state of length ``n`` (avoids reallocations while growing)."""
        if n > self.capacity:
            xb = np.zeros(n)
            Cb = np.zeros((n, n))
            k = self._n
            xb[:k] = self._xb[:k]
            Cb[:k, :k] = self._Cb[:k, :k]
            self._xb, self._Cb = xb, Cb

    def _grow(self, extra: int) -> None:
        need = self._n + extra
        if need > self.capacity:
            self.reserve(max(need, int(self.capacity * 1.5) + 8))

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Copies of the state ``x (n,)`` and covariance ``C (n, n)`` (toolbox ``getstate``)."""
        return self.x.copy(), self.C.copy()

    def set_state(self, x: ArrayLike, C: ArrayLike) -> None:
        """Overwrite state and covariance (toolbox ``setstate``).

        Parameters
        ----------
        x : array_like, shape (n,)
        C : array_like, shape (n, n)
            Stored as given (not symmetrised, not checked for definiteness).

        Raises
        ------
        ValueError
            On a shape that does not match the map's entities, or NaN.
        """
        n = self._n
        xv = np.asarray(x, dtype=float).reshape(-1)
        Cv = np.asarray(C, dtype=float)
        if xv.shape != (n,) or Cv.shape != (n, n):
            raise ValueError(f"map state must have shapes ({n},) and ({n}, {n}), "
                             f"got {np.shape(x)} and {Cv.shape}")
        if np.isnan(xv).any() or np.isnan(Cv).any():
            raise ValueError("map state or covariance contains NaN")
        self._xb[:n] = xv
        self._Cb[:n, :n] = Cv

    # ------------------------------------------------------------------ entities
    @property
    def has_robot(self) -> bool:
        return bool(self._recs) and issubclass(self._recs[0].cls, Robot)

    @property
    def n_entities(self) -> int:
        """Number of entities, the robot included."""
        return len(self._recs)

    def next_id(self) -> int:
        """The id a new feature gets: one more than the largest id in the map (0 if empty).

        The original numbers a new SLAM feature by the number of entities before it
        (spec §8). In every map SLAM builds (robot 0, then features numbered by this
        method) the ids are 0, 1, 2, … and the two rules agree, in compat mode too; they
        differ only when ids have gaps (a robot 0 with features 3 and 7: the original's
        rule gives 3, which is taken). ``max + 1`` never clashes.
        """
        return max(self._by_id, default=-1) + 1

    @property
    def ids(self) -> list[int]:
        """Ids of all entities, in state order (robot first)."""
        return [r.id for r in self._recs]

    def _check_id(self, id: int) -> int:
        if isinstance(id, bool) or int(id) != id:
            raise ValueError(f"entity id must be an integer, got {id!r}")
        if int(id) in self._by_id:
            raise ValueError(f"map already holds an entity with id {int(id)}")
        return int(id)

    def _check_cross(self, cross: ArrayLike | None, d: int, n: int) -> NDArray[np.float64] | None:
        if cross is None:
            return None
        cr = np.asarray(cross, dtype=float)
        if cr.shape != (d, n):
            raise ValueError(f"cross-covariance must have shape ({d}, {n}) (new entity by "
                             f"existing state), got {cr.shape}")
        if np.isnan(cr).any():
            raise ValueError("cross-covariance contains NaN")
        return cr

    def add(self, entity: Feature | Robot, cross: ArrayLike | None = None,
            id: int | None = None) -> int:
        """Append a feature, or put a robot first (toolbox ``addentity``).

        Parameters
        ----------
        entity : Feature or Robot
            Its ``x`` and ``C`` become the new state block (world frame).
        cross : array_like, shape (dim, n), optional
            Cross-covariance of the new entity with the existing state (zeros if omitted,
            as in the original). For a robot, ``n`` is the current state length too.
        id : int, optional
            Identifier; default ``entity.id``, or :meth:`next_id` when that is ``None``.

        Returns
        -------
        int
            The id given to the entity.

        Raises
        ------
        ValueError
            On a duplicate id, a second robot, or a wrong shape.
        """
        if isinstance(entity, Robot):
            return self._add_robot(entity, cross, id)
        if not isinstance(entity, Feature):
            raise TypeError(f"can only add a Feature or a Robot, got {entity!r}")
        return self.add_many([entity], cross=cross,
                             ids=None if id is None else [id])[0]

    def add_many(self, features: Sequence[Feature], C_new: ArrayLike | None = None,
                 cross: ArrayLike | None = None, ids: Sequence[int] | None = None
                 ) -> list[int]:
        """Append several features at once (one buffer write for all of them).

        Parameters
        ----------
        features : sequence of Feature
            Their ``x`` are stacked into the state in order; ``D = Σ dim``.
        C_new : array_like, shape (D, D), optional
            Joint covariance of the new features (default: block diagonal of their ``C``).
        cross : array_like, shape (D, n), optional
            Cross-covariance of the new features with the existing state (default zeros).
        ids : sequence of int, optional
            Their ids; default each feature's ``id``, or, when that is ``None``, what
            :meth:`next_id` would give after adding the features before it.

        Returns
        -------
        list of int
            The ids given.
        """
        feats = list(features)
        for f in feats:
            if not isinstance(f, Feature):
                raise TypeError(f"can only add Feature objects, got {f!r}")
        if ids is not None and len(ids) != len(feats):
            raise ValueError(f"got {len(ids)} ids for {len(feats)} features")
        dims = [f.dim for f in feats]
        D = int(sum(dims))
        n = self._n
        cr = self._check_cross(cross, D, n)
        if C_new is not None:
            Cn = np.asarray(C_new, dtype=float)
            if Cn.shape != (D, D):
                raise ValueError(f"C_new must have shape ({D}, {D}), got {Cn.shape}")
            if np.isnan(Cn).any():
                raise ValueError("C_new contains NaN")
        else:
            Cn = None
        # assign and validate ids before touching the buffers
        new_ids: list[int] = []
        seen = set(self._by_id)
        for k, f in enumerate(feats):
            want = ids[k] if ids is not None else f.id
            if want is None:  # as next_id() would give after the features before it
                want = max(seen, default=-1) + 1
            if isinstance(want, bool) or int(want) != want:
                raise ValueError(f"entity id must be an integer, got {want!r}")
            if int(want) in seen:
                raise ValueError(f"map already holds an entity with id {int(want)}")
            seen.add(int(want))
            new_ids.append(int(want))
        self._grow(D)
        xb, Cb = self._xb, self._Cb
        pos = n
        for f, d in zip(feats, dims, strict=True):
            xb[pos:pos + d] = f.x
            if Cn is None:
                Cb[pos:pos + d, pos:pos + d] = f.C
            pos += d
        if Cn is not None:
            Cb[n:n + D, n:n + D] = Cn
        else:
            # off-diagonal blocks among the new features: zero (buffer may hold stale data)
            pos = n
            for d in dims:
                Cb[pos:pos + d, n:pos] = 0.0
                Cb[n:pos, pos:pos + d] = 0.0
                pos += d
        if cr is None:
            Cb[n:n + D, :n] = 0.0
            Cb[:n, n:n + D] = 0.0
        else:
            Cb[n:n + D, :n] = cr
            Cb[:n, n:n + D] = cr.T
        pos = n
        for f, d, fid in zip(feats, dims, new_ids, strict=True):
            rec = _Rec(fid, type(f), pos, d, _copy_extras(f.extras()))
            self._recs.append(rec)
            self._by_id[fid] = rec
            pos += d
        self._n = n + D
        self._groups = None
        return new_ids

    def _add_robot(self, r: Robot, cross: ArrayLike | None, id: int | None) -> int:
        if self.has_robot:
            raise ValueError("map already holds a robot; use set_robot to replace it")
        rid = self._check_id(r.id if id is None else id)
        n = self._n
        cr = self._check_cross(cross, 3, n)
        xb = np.zeros(max(self.capacity, n + 3))
        Cb = np.zeros((xb.shape[0], xb.shape[0]))
        xb[0:3] = r.x
        xb[3:n + 3] = self._xb[:n]
        Cb[0:3, 0:3] = r.C
        Cb[3:n + 3, 3:n + 3] = self._Cb[:n, :n]
        if cr is not None:
            Cb[0:3, 3:n + 3] = cr
            Cb[3:n + 3, 0:3] = cr.T
        self._xb, self._Cb = xb, Cb
        for rec in self._recs:
            rec.start += 3
        rec = _Rec(rid, type(r), 0, 3, r.params())
        self._recs.insert(0, rec)
        self._by_id[rid] = rec
        self._n = n + 3
        self._groups = None
        return rid

    @property
    def robot(self) -> Robot | None:
        """The robot with its current pose and covariance, or ``None`` (toolbox
        ``getrobot``).

        A snapshot: its ``x`` and ``C`` are read-only copies, so ``m.robot.x[0] = 1``
        raises instead of silently changing nothing. Write the map's state in place
        (``m.x[0] = 1``) or replace the robot (``m.set_robot(m.robot.copy(x=...))``).
        """
        if not self.has_robot:
            return None
        rec = self._recs[0]
        r = rec.cls(x=self._xb[0:3].copy(), C=self._Cb[0:3, 0:3].copy(), id=rec.id,
                    **rec.extras)
        return _read_only(r)

    def set_robot(self, r: Robot) -> None:
        """Replace the robot: its pose, pose covariance and parameters (toolbox
        ``setrobot``). Cross-covariances with the features are kept.

        Raises
        ------
        ValueError
            If the map holds no robot (the original silently ignores this; use
            :meth:`add` to add one).
        """
        if not self.has_robot:
            raise ValueError("map holds no robot; use add() to add one")
        if not isinstance(r, Robot):
            raise TypeError(f"expected a navbook.robots.Robot, got {r!r}")
        old = self._recs[0]
        if r.id != old.id:
            self._check_id(r.id)
            del self._by_id[old.id]
            old.id = r.id
            self._by_id[r.id] = old
        old.cls = type(r)
        old.extras = r.params()
        self._xb[0:3] = r.x
        self._Cb[0:3, 0:3] = r.C

    def __iter__(self) -> Iterator[MapEntry]:
        """The features (not the robot) in insertion order."""
        for rec in self._recs:
            if issubclass(rec.cls, Feature):
                yield MapEntry(self, rec)

    def __len__(self) -> int:
        """Number of features (the robot not counted)."""
        return len(self._recs) - (1 if self.has_robot else 0)

    def entities(self) -> list[MapEntry]:
        """All entities in state order, the robot included."""
        return [MapEntry(self, rec) for rec in self._recs]

    def entity(self, id: int) -> MapEntry:
        """The entity with identifier ``id``.

        Raises
        ------
        KeyError
            If there is none.
        """
        try:
            return MapEntry(self, self._by_id[int(id)])
        except KeyError:
            raise KeyError(f"map has no entity with id {id!r}") from None

    def __contains__(self, id: object) -> bool:
        return isinstance(id, (int, np.integer)) and int(id) in self._by_id

    def feature(self, id: int) -> Feature:
        """The feature ``id`` as a stand-alone object (world frame, copies)."""
        return self.entity(id).feature()

    def groups(self) -> dict[type, tuple[list[int], NDArray[np.intp]]]:
        """Features grouped by class, for vectorised code.

        Returns
        -------
        dict
            ``{cls: (ids, idx)}`` with ``idx`` of shape ``(m, cls.dim)`` holding the state
            positions of the ``m`` features of that class in insertion order, so that
            ``cls.predict_many(map.x[idx], map.x[:3])`` predicts them all. Cached until
            the next ``add``.
        """
        if self._groups is None:
            g: dict[type, tuple[list[int], list[NDArray[np.intp]]]] = {}
            for rec in self._recs:
                if issubclass(rec.cls, Feature):
                    ids, rows = g.setdefault(rec.cls, ([], []))
                    ids.append(rec.id)
                    rows.append(np.arange(rec.start, rec.start + rec.dim))
            self._groups = {c: (ids, np.array(rows, dtype=np.intp).reshape(-1, c.dim))
                            for c, (ids, rows) in g.items()}
        return {c: (list(ids), idx.copy()) for c, (ids, idx) in self._groups.items()}

    def remove(self, ids: Iterable[int]) -> None:
        """Remove features from the map: their state rows and covariance rows and columns.

        Toolbox counterpart: none (the original never forgets a feature). The remaining
        entities keep their ids, their order and their joint covariance (removing a
        Gaussian's components is marginalisation: the other blocks are unchanged).
        ``O(n²)``.

        Parameters
        ----------
        ids : iterable of int
            Ids of features in the map (not the robot); each at most once.

        Raises
        ------
        KeyError
            An id the map does not hold.
        ValueError
            The robot's id, or an id given twice.
        """
        drop = [int(i) for i in ids]
        if len(set(drop)) != len(drop):
            raise ValueError(f"remove: an id is given twice in {drop}")
        if not drop:
            return
        for i in drop:
            if i not in self._by_id:
                raise KeyError(f"map has no entity with id {i!r}")
            if not issubclass(self._by_id[i].cls, Feature):
                raise ValueError(f"remove: entity {i} is not a feature (the robot stays)")
        gone = set(drop)
        n = self._n
        keep = np.ones(n, dtype=bool)
        for i in drop:
            r = self._by_id[i]
            keep[r.start:r.start + r.dim] = False
        k = np.flatnonzero(keep)
        m = k.size
        self._xb[:m] = self._xb[k]
        self._Cb[:m, :m] = self._Cb[np.ix_(k, k)]
        recs, pos = [], 0
        for r in self._recs:
            if r.id in gone:
                del self._by_id[r.id]
                continue
            r.start = pos
            pos += r.dim
            recs.append(r)
        self._recs = recs
        self._n = m
        self._groups = None

    # ------------------------------------------------------------------ copies, display
    def copy(self) -> StochasticMap:
        """A deep copy (buffers trimmed to the state size)."""
        m = StochasticMap(self.name, self.time)
        n = self._n
        m._xb = self._xb[:n].copy()
        m._Cb = self._Cb[:n, :n].copy()
        m._n = n
        for rec in self._recs:
            r = _Rec(rec.id, rec.cls, rec.start, rec.dim, _copy_extras(rec.extras))
            m._recs.append(r)
            m._by_id[r.id] = r
        return m

    def draw(self, ax: Any = None, **kw: Any) -> Any:
        """Draw the map (delegates to :func:`navbook.plotting.draw_map`).

        Returns the matplotlib artists created.
        """
        from navbook.plotting import draw_map

        return draw_map(self, ax=ax, **kw)

    def __repr__(self, max_features: int = 20) -> str:
        lines = [f'Map "{self.name}": time = {self.time:g}, '
                 f"{len(self)} features, state size {self._n}"]
        r = self.robot
        lines.append("Robot:" if r is not None else "Robot: none")
        if r is not None:
            lines.extend("  " + s for s in repr(r).splitlines())
        lines.append("Features:" if len(self) else "Features: none")
        for k, e in enumerate(self):
            if k == max_features:
                lines.append(f"  ... ({len(self) - max_features} more)")
                break
            lines.extend("  " + s for s in repr(e.feature()).splitlines())
        return "\n".join(lines)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """The map as a JSON-serialisable dict (format in the module docstring)."""
        ents = []
        for rec in self._recs:
            ents.append({"type": rec.cls.kind, "id": rec.id,
                         "index": list(range(rec.start, rec.start + rec.dim)),
                         "extras": _jsonable(rec.extras)})
        return {"format": FORMAT, "version": VERSION, "name": self.name, "time": self.time,
                "state": self.x.tolist(), "covariance": self.C.tolist(), "entities": ents}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the map as JSON to ``path``.

        Numbers are written with ``repr`` precision, so :meth:`load` restores them exactly.

        Raises
        ------
        MapFileError
            When the state, the covariance or an extra holds inf (JSON has no such
            number), naming the file and the field; nothing is written then.
        """
        try:
            text = self.to_json()
        except MapFileError as e:
            raise MapFileError(e.reason, file=os.fspath(path), field=e.field) from None
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)

    def to_json(self) -> str:
        """The map as JSON text: one line per covariance row and per entity.

        Raises
        ------
        MapFileError
            When a number is not finite (named by its JSON path, e.g. ``state[4]``).
        """
        for key, a in (("state", self.x), ("covariance", self.C)):
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                where = "".join(f"[{int(i)}]" for i in bad[0])
                raise MapFileError(f"cannot be written as JSON: {a[tuple(bad[0])]!r} is not "
                                   "a finite number", field=f"{key}{where}")
        d = self.to_dict()
        for i, e in enumerate(d["entities"]):
            try:
                json.dumps(e, allow_nan=False)
            except ValueError:
                raise MapFileError("cannot be written as JSON: holds a number that is not "
                                   "finite", field=f"entities[{i}].extras") from None

        def dumps(v: Any) -> str:
            return json.dumps(v, allow_nan=False)

        out = ["{"]
        for key in ("format", "version", "name", "time", "state"):
            out.append(f" {dumps(key)}: {dumps(d[key])},")
        rows = ",\n".join("  " + dumps(r) for r in d["covariance"])
        out.append(f' "covariance": [\n{rows}\n ],' if rows else ' "covariance": [],')
        ents = ",\n".join("  " + dumps(e) for e in d["entities"])
        out.append(f' "entities": [\n{ents}\n ]' if ents else ' "entities": []')
        out.append("}")
        return "\n".join(out) + "\n"

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> StochasticMap:
        """Read a map JSON file written by :meth:`save` (or by hand, e.g. an a-priori map).

        Raises
        ------
        MapFileError
            On malformed JSON (with line and column) or an invalid field (named by its
            JSON path, e.g. ``entities[2].index``).
        """
        name = os.fspath(path)
        text = read_text(path, MapFileError)
        return cls.from_dict(parse_json(text, name, MapFileError), source=name)

    @classmethod
    def from_dict(cls, d: Any, source: str = "<dict>") -> StochasticMap:
        """Build a map from :meth:`to_dict` output; errors as in :meth:`load`."""

        def fail(field: str, msg: str) -> MapFileError:
            return MapFileError(msg, file=source, field=field)

        if not isinstance(d, dict):
            raise fail("<top>", "expected a JSON object")
        fmt = d.get("format", FORMAT)
        if fmt != FORMAT:
            raise fail("format", f"expected {FORMAT!r}, got {excerpt(repr(fmt))}")
        for key in ("state", "covariance", "entities"):
            if key not in d:
                raise fail(key, "missing")
        x = _number_array(d["state"], 1, fail, "state", "a flat list of numbers")
        n = x.shape[0]
        if n > MAX_LOADED_STATE:
            raise fail("state", f"has {n} elements: a map of more than {MAX_LOADED_STATE} "
                       f"(a {8 * MAX_LOADED_STATE ** 2 / 2**30:.0f} GB covariance) is not "
                       "loaded")
        if isinstance(d["covariance"], str) and d["covariance"] == "zero":
            C = np.zeros((n, n))              # a map of exactly known features
        else:
            C = _number_array(d["covariance"], 2, fail, "covariance",
                              f"{n} rows of {n} numbers (the state has {n} elements)")
        if C.shape != (n, n):
            raise fail("covariance", f"must be {n} rows of {n} numbers (the state has {n} "
                       f"elements), got shape {C.shape}")
        _check_loaded(x, C, fail)
        ents = d["entities"]
        if not isinstance(ents, list):
            raise fail("entities", "must be a list")
        t = d.get("time", 0.0)
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not _finite_float(t):
            raise fail("time", f"must be a finite number (s), got {excerpt(repr(t))}")
        name = d.get("name", "global map")
        if not isinstance(name, str):
            raise fail("name", f"must be a string, got {excerpt(repr(name))}")
        m = cls(name, float(t))
        m._xb, m._Cb, m._n = x.copy(), C.copy(), n
        pos = 0
        for k, e in enumerate(ents):
            where = f"entities[{k}]"
            if not isinstance(e, dict):
                raise fail(where, "must be an object with type, id, index, extras")
            kind = e.get("type")
            robot_cls = None
            if isinstance(kind, str):
                with contextlib.suppress(KeyError):
                    robot_cls = get_robot_class(kind)
            if robot_cls is not None:
                ecls: type = robot_cls
                if k != 0:
                    raise fail(f"{where}.type", "the robot must be the first entity")
            else:
                if not isinstance(kind, str) or len(kind) > 80:
                    raise fail(f"{where}.type", f"unknown entity type {excerpt(repr(kind))}")
                try:
                    ecls = get_feature_class(kind)
                except (KeyError, TypeError) as exc:  # UnknownNameError is a KeyError
                    raise fail(f"{where}.type", excerpt(exc.args[0] if exc.args else exc,
                                                        200)) from None
            eid = e.get("id")
            if isinstance(eid, bool) or not isinstance(eid, int) or abs(eid) >= 2**63:
                raise fail(f"{where}.id", f"must be an integer, got {excerpt(repr(eid))}")
            if eid in m._by_id:
                raise fail(f"{where}.id", f"duplicate id {eid}")
            idx = e.get("index")
            want = list(range(pos, pos + ecls.dim))
            if idx != want:
                raise fail(f"{where}.index", f"a {kind!r} entity with dim {ecls.dim} following the "
                           f"previous entities must have index {excerpt(want)}, got "
                           f"{excerpt(repr(idx))}")
            extras = e.get("extras", {})
            if not isinstance(extras, dict):
                raise fail(f"{where}.extras", "must be an object")
            bad = _nonfinite(extras)
            if bad is not None:
                raise fail(f"{where}.extras.{excerpt(bad)}", "must be finite numbers")
            unknown = _unknown_extras(ecls, extras)
            if unknown:
                raise fail(f"{where}.extras", f"unknown key {excerpt(repr(unknown))} for a "
                           f"{kind!r} entity")
            try:
                if issubclass(ecls, Robot):
                    probe = ecls(x=x[pos:pos + 3], C=C[pos:pos + 3, pos:pos + 3], id=eid,
                                 **extras)
                    extras = probe.params()
                else:
                    probe = ecls.from_state(eid, x[pos:pos + ecls.dim],
                                            C[pos:pos + ecls.dim, pos:pos + ecls.dim], extras)
                    extras = dict(probe.extras())
            except (TypeError, ValueError, OverflowError) as exc:
                raise fail(f"{where}.extras", excerpt(exc, 160)) from None
            rec = _Rec(eid, ecls, pos, ecls.dim, extras)
            m._recs.append(rec)
            m._by_id[eid] = rec
            pos += ecls.dim
        if pos != n:
            raise fail("entities", f"cover {pos} state elements, but the state has {n}")
        return m


def _finite_float(v: float) -> bool:
    try:
        return bool(np.isfinite(float(v)))
    except OverflowError:          # an integer of 400 digits
        return False


def _number_array(v: Any, ndim: int, fail: Any, field: str, what: str
                  ) -> NDArray[np.float64]:
    """``v`` (JSON) as a float array of ``ndim`` dimensions, or ``fail(field, ...)``."""
    try:
        a = np.asarray(v, dtype=float)
    except OverflowError:           # 1 followed by 400 zeros
        raise fail(field, "holds a number too large for a float") from None
    except (TypeError, ValueError):  # a string, null, rows of different lengths
        raise fail(field, f"must be {what}") from None
    if a.ndim != ndim and not (ndim == 2 and a.size == 0):
        raise fail(field, f"must be {what}, got shape {a.shape}")
    return a.reshape(a.shape if a.ndim == ndim else (0, 0))


def _check_loaded(x: NDArray[np.float64], C: NDArray[np.float64], fail: Any) -> None:
    """A loaded state within :data:`MAX_COORDINATE`, a covariance symmetric positive
    semi-definite (relative tolerance 1e-9) within :data:`MAX_VARIANCE`."""
    for key, a, bound in (("state", x, MAX_COORDINATE), ("covariance", C, MAX_VARIANCE)):
        bad = np.argwhere(~np.isfinite(a) | (np.abs(a) > bound))
        if bad.size:
            i = tuple(int(j) for j in bad[0])
            where = "".join(f"[{j}]" for j in i)
            raise fail(f"{key}{where}", f"must be a finite number of magnitude at most "
                       f"{bound:g}, got {float(a[i]):.6g}")
    if not C.size:
        return
    scale = max(float(np.abs(C).max()), 1e-300)
    asym = np.abs(C - C.T)
    if float(asym.max()) > 1e-9 * scale:
        i, j = (int(k) for k in np.unravel_index(int(np.argmax(asym)), asym.shape))
        raise fail(f"covariance[{i}][{j}]", f"the covariance must be symmetric: "
                   f"C[{i}][{j}] = {C[i, j]:.6g} but C[{j}][{i}] = {C[j, i]:.6g}")
    d = np.diagonal(C)
    if float(d.min()) < 0:
        i = int(np.argmin(d))
        raise fail(f"covariance[{i}][{i}]", f"a variance must not be negative, got "
                   f"{d[i]:.6g}")
    import scipy.linalg

    Cs = (C + C.T) / 2
    Cs[np.diag_indices_from(Cs)] += 1e-9 * scale
    try:
        scipy.linalg.cholesky(Cs, lower=True, check_finite=False, overwrite_a=True)
    except np.linalg.LinAlgError:
        lam = float(np.linalg.eigvalsh((C + C.T) / 2)[0])
        raise fail("covariance", f"the covariance must be positive semi-definite (smallest "
                   f"eigenvalue {lam:.3g})") from None


def _unknown_extras(ecls: type, extras: dict[str, Any]) -> str | None:
    """The first key of ``extras`` that ``ecls`` does not take (a robot's constructor
    keywords other than ``x``, ``C``, ``id``; a feature's :meth:`Feature.from_state`
    keywords), or ``None`` when it takes them all (or any keyword)."""
    import inspect

    init = ecls.__init__
    try:
        params = inspect.signature(init).parameters.values()
    except (TypeError, ValueError):
        return None
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    names -= {"self", "x", "C", "id"}
    for k in extras:
        if k not in names:
            return str(k)
    return None


def _nonfinite(v: Any, path: str = "", depth: int = 0) -> str | None:
    """The path (``formtype``, ``endpoints[0][1]``) of the first non-finite number in a
    JSON value, or ``None``."""
    if isinstance(v, float):
        return None if np.isfinite(v) else (path or "<value>")
    if depth > 64:
        return None
    if isinstance(v, dict):
        for k, w in v.items():
            p = _nonfinite(w, f"{path}.{k}" if path else str(k), depth + 1)
            if p is not None:
                return p
    elif isinstance(v, list):
        for i, w in enumerate(v):
            p = _nonfinite(w, f"{path}[{i}]", depth + 1)
            if p is not None:
                return p
    return None
