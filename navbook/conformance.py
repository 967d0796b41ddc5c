"""Does a feature type keep the contract the SLAM code relies on? (``check_feature``)

A new feature type plugs into navbook through :class:`navbook.features.Feature`: a
``dim``, a ``kind`` and three class methods. Nothing else in navbook names the type, so
every estimator, drawing and file uses it — *if* the methods keep their promises. This
module tests those promises numerically, as scikit-learn's ``check_estimator`` does for
estimators, so that the author of a feature type (and project 3 of the book) gets a
precise report instead of a filter that quietly diverges:

- ``predict`` returns ``(dim,)``, ``(dim, 3)``, ``(dim, dim)`` arrays, and its Jacobians
  match central finite differences (differenced through ``innovation``, so angles wrap);
- ``predict_many`` gives the same numbers as ``predict``;
- ``integrate`` inverts ``predict`` (predicting what was integrated gives back ``z``),
  its ``G_r`` matches finite differences, its ``C_f`` is symmetric positive
  semi-definite and equals ``G_r C_r G_rᵀ + G_z C_z G_zᵀ``;
- ``innovation`` of an observation with itself is zero;
- the type is registered under its ``kind`` and a map holding it survives a JSON round
  trip.

The checks run the feature's own code, in this process: use them on code you trust
(your own) or inside a sandbox.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ConformanceReport", "check_feature"]

Sampler = Callable[[np.random.Generator], tuple[NDArray[np.float64], NDArray[np.float64]]]


@dataclass
class ConformanceReport:
    """The outcome of :func:`check_feature`: one ``(check, passed, detail)`` per check."""

    cls: type
    results: list[tuple[str, bool, str]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(ok for _, ok, _ in self.results)

    def failures(self) -> list[tuple[str, str]]:
        return [(name, detail) for name, ok, detail in self.results if not ok]

    def summary(self) -> str:
        lines = [f"{self.cls.__name__} ({getattr(self.cls, 'kind', '?')}): "
                 f"{sum(ok for _, ok, _ in self.results)} of {len(self.results)} checks "
                 "passed"]
        lines += [f"  {'ok  ' if ok else 'FAIL'} {name}: {detail}"
                  for name, ok, detail in self.results]
        return "\n".join(lines)


def _default_sample(dim: int) -> Sampler:
    def sample(rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        x_r = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        return rng.uniform(-5, 5, dim), x_r
    return sample


def _fd(f: Callable[[NDArray[np.float64]], NDArray[np.float64]], x: NDArray[np.float64],
        diff: Callable[[Any, Any], NDArray[np.float64]], h: float = 1e-6
        ) -> NDArray[np.float64]:
    """Central differences of ``f`` at ``x``, differences taken by ``diff(a, b)``."""
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append(np.asarray(diff(f(x + e), f(x - e)), dtype=float) / (2 * h))
    return np.stack(cols, axis=-1)


def _random_cov(rng: np.random.Generator, d: int, scale: float) -> NDArray[np.float64]:
    A = rng.standard_normal((d, d)) * scale
    return A @ A.T + 1e-6 * scale**2 * np.eye(d)


def _worst(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b) / (1 + np.abs(b)))) if a.size else 0.0


def check_feature(cls: type, rng: np.random.Generator | None = None, *, samples: int = 20,
                  sample: Sampler | None = None, tol: float = 1e-6) -> ConformanceReport:
    """Test the feature type ``cls`` against the contract of
    :class:`navbook.features.Feature`.

    Parameters
    ----------
    cls : type
        A subclass of :class:`navbook.features.Feature`.
    rng : numpy.random.Generator, optional
        Source of the random cases (default: seeded with 0).
    samples : int
        Random (feature, pose) cases per check.
    sample : callable, optional
        ``sample(rng) -> (x_f (dim,), x_r (3,))``: cases in the type's domain (e.g. lines
        with ``r > 0`` seen from the robot). Default: ``x_f`` uniform in ``[−5, 5]^dim``
        and a pose in ``[−3, 3]² × [−π, π)``.
    tol : float
        Relative tolerance of the finite-difference and identity checks.

    Returns
    -------
    ConformanceReport
        Never raises for a broken feature: every failure is a line of the report.
    """
    from navbook.features import FEATURE_TYPES, Feature
    from navbook.map import StochasticMap
    from navbook.robots import DiffDriveRobot

    rng = rng if rng is not None else np.random.default_rng(0)
    rep = ConformanceReport(cls)
    if not (isinstance(cls, type) and issubclass(cls, Feature)):
        rep.results.append(("a Feature subclass", False, f"{cls!r} is not one"))
        return rep
    d = int(getattr(cls, "dim", 0) or 0)
    kind = getattr(cls, "kind", None)
    rep.results.append(("dim and kind", d > 0 and isinstance(kind, str) and bool(kind),
                        f"dim = {d}, kind = {kind!r}"))
    if d <= 0:
        return rep
    reg = kind in FEATURE_TYPES and FEATURE_TYPES.get(kind) is cls
    who = "this class" if reg else "missing or another class"
    rep.results.append(("registered under its kind", bool(reg),
                        f"FEATURE_TYPES[{kind!r}] is {who}"))
    draw = sample or _default_sample(d)

    def diff(a: Any, b: Any) -> NDArray[np.float64]:
        return np.asarray(cls.innovation(a, b), dtype=float)

    def attempt(name: str, fn: Callable[[], tuple[bool, str]]) -> None:
        try:
            ok, detail = fn()
        except Exception as e:  # the report names any failure, it does not raise
            ok, detail = False, f"raised {type(e).__name__}: {str(e)[:80]}"
        rep.results.append((name, ok, detail))

    cases = [draw(rng) for _ in range(samples)]

    def shapes() -> tuple[bool, str]:
        for x_f, x_r in cases:
            z, Hr, Hm = cls.predict(x_f, x_r)
            got = tuple(np.shape(a) for a in (z, Hr, Hm))
            if got != ((d,), (d, 3), (d, d)):
                return False, f"shapes {got}, expected {((d,), (d, 3), (d, d))}"
        return True, f"{samples} cases"

    def jacobians() -> tuple[bool, str]:
        worst = 0.0
        for x_f, x_r in cases:
            _, Hr, Hm = cls.predict(x_f, x_r)
            Jr = _fd(lambda v, x_f=x_f: cls.predict(x_f, v)[0], np.asarray(x_r, float), diff)
            Jm = _fd(lambda v, x_r=x_r: cls.predict(v, x_r)[0], np.asarray(x_f, float), diff)
            worst = max(worst, _worst(Hr, Jr), _worst(Hm, Jm))
        return worst < tol * 100, f"largest relative difference {worst:.1e}"

    def many() -> tuple[bool, str]:
        x_r = cases[0][1]
        X = np.array([c[0] for c in cases])
        Z, Hr, Hm = cls.predict_many(X, x_r)
        worst = 0.0
        for i, x_f in enumerate(X):
            z, hr, hm = cls.predict(x_f, x_r)
            worst = max(worst, _worst(Z[i], z), _worst(Hr[i], hr), _worst(Hm[i], hm))
        return worst < tol, f"largest relative difference {worst:.1e}"

    def zero_innovation() -> tuple[bool, str]:
        worst = 0.0
        for x_f, x_r in cases:
            z = cls.predict(x_f, x_r)[0]
            worst = max(worst, float(np.max(np.abs(diff(z, z)))))
        return worst == 0.0, f"largest |innovation(z, z)| {worst:.1e}"

    def integrate() -> tuple[bool, str]:
        worst_rt = worst_g = worst_c = 0.0
        asym = 0.0
        min_eig = np.inf
        for x_f, x_r in cases:
            z = np.asarray(cls.predict(x_f, x_r)[0], dtype=float)
            C_z = _random_cov(rng, d, 0.05)
            C_r = _random_cov(rng, 3, 0.05)
            x_new, C_f, G_r = cls.integrate(z, C_z, x_r, C_r)
            worst_rt = max(worst_rt, float(np.max(np.abs(diff(cls.predict(x_new, x_r)[0],
                                                              z)))))
            Jr = _fd(lambda v, z=z, C_z=C_z, C_r=C_r: cls.integrate(z, C_z, v, C_r)[0],
                     np.asarray(x_r, float), diff)
            Jz = _fd(lambda v, C_z=C_z, x_r=x_r, C_r=C_r: cls.integrate(v, C_z, x_r, C_r)[0],
                     z, diff)
            worst_g = max(worst_g, _worst(G_r, Jr))
            want = Jr @ C_r @ Jr.T + Jz @ C_z @ Jz.T
            worst_c = max(worst_c, _worst(C_f, want))
            C_f = np.asarray(C_f, dtype=float)
            asym = max(asym, float(np.max(np.abs(C_f - C_f.T))))
            min_eig = min(min_eig, float(np.linalg.eigvalsh((C_f + C_f.T) / 2).min()))
        ok = (worst_rt < tol and worst_g < 100 * tol and worst_c < 100 * tol
              and asym <= 1e-12 * max(1.0, float(np.max(np.abs(C_f)))) and min_eig > -1e-12)
        return ok, (f"predict(integrate(z)) − z {worst_rt:.1e}; G_r vs differences "
                    f"{worst_g:.1e}; C_f vs G_r C_r G_rᵀ + G_z C_z G_zᵀ {worst_c:.1e}; "
                    f"C_f asymmetry {asym:.1e}, smallest eigenvalue {min_eig:.1e}")

    def round_trip() -> tuple[bool, str]:
        m = StochasticMap("conformance", 0.0)
        m.add(DiffDriveRobot("r", np.zeros(3), 1e-4 * np.eye(3)))
        x_f = cases[0][0]
        m.add(cls(None, x_f, 1e-3 * np.eye(d)), id=m.next_id())
        with tempfile.TemporaryDirectory(prefix="navbook-conf-") as tmp:
            path = Path(tmp) / "map.json"
            m.save(path)
            back = StochasticMap.load(path)
        ok = ([e.cls for e in back] == [cls] and np.array_equal(back.x, m.x)
              and np.array_equal(back.C, m.C))
        return ok, f"{os.path.basename(str(path))}: the type and state come back exactly"

    attempt("predict returns (dim,), (dim, 3), (dim, dim)", shapes)
    attempt("predict's Jacobians H_r, H_m match finite differences", jacobians)
    attempt("predict_many matches predict", many)
    attempt("innovation(z, z) is zero", zero_innovation)
    attempt("integrate inverts predict, its G_r and C_f are right, C_f is symmetric PSD",
            integrate)
    attempt("a map holding it survives a JSON round trip", round_trip)
    return rep
