"""Partial autograding of the three part-end projects (``navbook project check``).

A project is larger than an exercise: part of it is measured here, part is read by an
instructor against the rubric on the project's page (``chapters/projects.md``). What is
measured is computed from **data only** — a world file, a settings file — by navbook's
own code on the trusted side; no submitted code runs here, so no sandbox is needed:

- ``p1_building``: *map a simulated building of your own*. ``building.json`` (a world,
  :func:`navbook.sim.read_world`) and an optional ``project.toml`` (``steps``, ``seed``
  and a ``[sim]`` table of :class:`navbook.sim.SimConfig` fields). The checker simulates
  the building, runs EKF-SLAM (NNSF) and measures the map against the true walls and
  beacons and the filter against the true path.
- ``p2_tuning``: *tune the filter on a real dataset until its NIS is consistent*.
  ``tuning.toml`` names a dataset and the noise parameters to change (a ``[set]`` table,
  as ``navbook slam --set``). The checker runs SLAM with and without them and measures
  the NIS (:func:`navbook.consistency.nis_test`) and what the tuning cost.
- ``p3_feature``: *add a feature type through the extension points* — code, so its
  measured part is an exercise graded in the sandbox like the others; this module only
  names its rubric.

Each criterion is all or nothing or, where the project page says so, half credit; the
instructor's criteria have ``score = None`` until graded by hand.
"""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navbook.io.errors import NavbookInputError, excerpt
from navbook.io.files import read_text

__all__ = ["Criterion", "ProjectReport", "PROJECTS", "check_project", "ProjectFileError"]

#: the most simulated steps a project run may ask for (bounded time: about a minute)
MAX_PROJECT_STEPS = 3000
#: the noise parameters project 2 may change (a tuning of the model, not of the gates)
TUNABLE = ("kl", "kr", "stdrho", "Cb", "compensa", "compensr")


class ProjectFileError(NavbookInputError):
    """A project file (``project.toml``, ``tuning.toml``) that cannot be used."""

    kind = "project file"


@dataclass
class Criterion:
    """One line of a project's rubric.

    Attributes
    ----------
    name : str
    points : float
        What the criterion is worth.
    score : float or None
        What was earned; ``None`` for a criterion an instructor grades by hand.
    message : str
        What was measured (or what the instructor looks for).
    """

    name: str
    points: float
    score: float | None
    message: str

    @property
    def auto(self) -> bool:
        return self.score is not None


@dataclass
class ProjectReport:
    """The measured part of one project submission."""

    project: str
    title: str
    criteria: list[Criterion] = field(default_factory=list)

    @property
    def score(self) -> float:
        """Points earned on the measured criteria."""
        return float(sum(c.score for c in self.criteria if c.score is not None))

    @property
    def max_auto(self) -> float:
        return float(sum(c.points for c in self.criteria if c.auto))

    @property
    def max_score(self) -> float:
        return float(sum(c.points for c in self.criteria))

    def table(self) -> str:
        lines = [f"{self.project}: {self.title}"]
        for c in self.criteria:
            got = f"{c.score:g}/{c.points:g}" if c.auto else f"  ?/{c.points:g} (instructor)"
            lines.append(f"  {got:>18}  {c.name}")
            lines.extend(f"{'':22}{m}" for m in c.message.splitlines())
        lines.append(f"measured: {self.score:g} of {self.max_auto:g} points; "
                     f"{self.max_score - self.max_auto:g} more are graded by an instructor")
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        """Gradescope-style: the measured criteria as tests, the others listed."""
        return {"score": self.score, "max_score": self.max_score,
                "output": f"{self.project}: {self.title}",
                "tests": [{"name": c.name, "score": c.score, "max_score": c.points,
                           "output": c.message, "visibility": "visible"}
                          for c in self.criteria]}


def _read_toml(path: Path) -> dict[str, Any]:
    text = read_text(path, ProjectFileError, max_bytes=64 << 10)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProjectFileError(f"is not valid TOML ({excerpt(e)})", file=os.fspath(path)
                               ) from None


def _int_field(d: dict[str, Any], key: str, default: int, lo: int, hi: int,
               path: Path) -> int:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ProjectFileError(f"must be an integer in {lo}..{hi}, got {excerpt(repr(v))}",
                               file=os.fspath(path), field=key)
    return v


# ---------------------------------------------------------------------------- project 1
def _nearest_world_feature(f: Any, world_lines: np.ndarray, beacons: np.ndarray
                           ) -> tuple[str, int, float]:
    """The true wall or beacon a map entry stands for, and how far it is from it
    (lines: the larger of |Δα| [rad] and |Δr| [m]; points: the distance [m])."""
    from navbook.features import ArLineFeature, PointFeature
    from navbook.geometry import diffangleunwrap

    x = np.asarray(f.x, dtype=float)
    if issubclass(f.cls, ArLineFeature) and len(world_lines):
        a, r = x
        # a line (α, r) is the same line as (α + π, −r)
        d = np.array([min(max(abs(diffangleunwrap(a, wa)), abs(r - wr)),
                          max(abs(diffangleunwrap(a + math.pi, wa)), abs(-r - wr)))
                      for wa, wr in world_lines])
        k = int(np.argmin(d))
        return "wall", k, float(d[k])
    if issubclass(f.cls, PointFeature) and len(beacons):
        d = np.hypot(*(beacons - x[:2]).T)
        k = int(np.argmin(d))
        return "beacon", k, float(d[k])
    return "none", -1, math.inf


def _map_matches(m: Any, world: Any, tol: float) -> dict[tuple[str, int], int]:
    """How many map features stand for each true wall or beacon (within ``tol``)."""
    lines, beacons = world.wall_lines(), world.beacons
    count: dict[tuple[str, int], int] = {}
    for f in m:
        kind, k, d = _nearest_world_feature(f, lines, beacons)
        if d <= tol:
            count[kind, k] = count.get((kind, k), 0) + 1
    return count


def check_building(folder: str | os.PathLike[str]) -> ProjectReport:
    """Project 1: simulate the submitted building, map it with EKF-SLAM, measure.

    Parameters
    ----------
    folder : path
        Holds ``building.json`` and optionally ``project.toml``.
    """
    from navbook import sim
    from navbook.consistency import chi2_bounds, error_bands, nees, steps_verdict
    from navbook.slam import run_slam

    folder = Path(folder)
    rep = ProjectReport("p1_building", "map a simulated building of your own")
    world = sim.read_world(folder / "building.json")
    opts = _read_toml(folder / "project.toml") if (folder / "project.toml").exists() else {}
    unknown = sorted(set(opts) - {"steps", "seed", "sim"})
    if unknown:
        raise ProjectFileError(f"unknown key {excerpt(unknown[0])} (known: steps, seed, sim)",
                               file=os.fspath(folder / "project.toml"), field=unknown[0])
    steps = _int_field(opts, "steps", 1000, 100, MAX_PROJECT_STEPS, folder / "project.toml")
    seed = _int_field(opts, "seed", 1, 0, 2**31 - 1, folder / "project.toml")
    simset = opts.get("sim", {})
    if not isinstance(simset, dict):
        raise ProjectFileError("must be a table of SimConfig fields",
                               file=os.fspath(folder / "project.toml"), field="sim")
    cfg = sim.SimConfig().with_fields(simset, source=os.fspath(folder / "project.toml"))

    length = float(np.sum(np.hypot(*np.diff(world.path, axis=0).T)))
    building = len(world.walls) >= 12 and world.closed and length >= 20
    rep.criteria.append(Criterion(
        "a building: at least 12 walls, a closed path of at least 20 m", 2,
        2.0 if building else 0.0,
        f"{len(world.walls)} walls, {len(world.beacons)} beacons, path "
        f"{'closed' if world.closed else 'open'}, {length:.1f} m long"))

    run = sim.simulate(world, steps=steps, seed=seed, config=cfg)
    with tempfile.TemporaryDirectory(prefix="navbook-p1-") as tmp:
        setup = sim.write_experiment(run, Path(tmp) / "building")
        res = run_slam(setup)
        truth_run = run_slam(setup, associate="labels")
    h = res.history_array()
    k = min(len(h), len(run.truth))
    x, C = h[:k, 4:7], h[:k, [7, 8, 9, 8, 10, 11, 9, 11, 12]].reshape(-1, 3, 3)
    xt = run.truth[:k, 2:5]
    bands = error_bands(h[:k, 0], x, C, xt)
    last_in = bool(np.all(np.abs(bands.error[-1]) <= bands.sigma3[-1]))
    e = bands.error[-1]
    rep.criteria.append(Criterion(
        "the final pose is inside its 3σ bounds", 2, 2.0 if last_in else 0.0,
        f"after {k} steps: error x {e[0]:+.3f} m, y {e[1]:+.3f} m, θ {e[2]:+.4f} rad; "
        f"3σ {bands.sigma3[-1][0]:.3f} m, {bands.sigma3[-1][1]:.3f} m, "
        f"{bands.sigma3[-1][2]:.4f} rad"))

    seen = _map_matches(truth_run.map, world, tol=0.2)
    got = _map_matches(res.map, world, tol=0.2)
    dup = sorted(key for key, n in got.items() if n > 1)
    mapped = sum(1 for key in seen if key in got)
    frac = mapped / len(seen) if seen else 0.0
    score = (1.0 if not dup else 0.0) + (1.0 if frac >= 0.8 else 0.0)
    rep.criteria.append(Criterion(
        "one map feature per wall or beacon seen, at least 80 % of them mapped", 2, score,
        f"{len(seen)} walls and beacons seen, {mapped} mapped ({100 * frac:.0f} %); "
        f"{len(dup)} mapped more than once"
        + (f" (first: {dup[0][0]} {dup[0][1] + 1})" if dup else "")))

    lo, hi = chi2_bounds(3)
    eps = nees(x, C, xt)
    v = steps_verdict(eps, lo, hi)
    rep.criteria.append(Criterion(
        "the filter is consistent on the run (NEES, the 95 %-of-steps rule)", 2,
        2.0 if v == "consistent" else 0.0,
        f"{100 * float(np.mean((eps >= lo) & (eps <= hi))):.1f} % of the {k} steps inside "
        f"the 95 % bounds: {v}"))
    rep.criteria.append(Criterion(
        "the write-up: the building, what SLAM got right and wrong, and why", 4, None,
        "see the rubric on the project page"))
    return rep


# ---------------------------------------------------------------------------- project 2
def _tunable(key: str) -> bool:
    last = key.rsplit(".", 1)[-1]
    return last in TUNABLE


def check_tuning(folder: str | os.PathLike[str], *, root: str | None = None
                 ) -> ProjectReport:
    """Project 2: run SLAM on the named dataset with and without the submitted noise
    parameters and measure the NIS and the cost of the tuning.

    Parameters
    ----------
    folder : path
        Holds ``tuning.toml``: ``dataset = "bakery1"`` and a ``[set]`` table.
    root : str, optional
        The data folder (default: where navbook finds the datasets).
    """
    from navbook import datasets
    from navbook.consistency import nis_test
    from navbook.slam import run_slam

    path = Path(folder) / "tuning.toml"
    rep = ProjectReport("p2_tuning", "tune the filter on a real dataset until its NIS "
                        "is consistent")
    d = _read_toml(path)
    name = d.get("dataset")
    real = ("sjursflat-beacons", "sjursflat-lines", "bakery1", "bakery3")
    if name not in real:
        raise ProjectFileError(f"must be one of {', '.join(real)}, got "
                               f"{excerpt(repr(name))}", file=os.fspath(path), field="dataset")
    overrides = d.get("set", {})
    if not isinstance(overrides, dict) or not overrides:
        raise ProjectFileError("must be a non-empty table of the parameters you tuned",
                               file=os.fspath(path), field="set")
    for key in overrides:
        if not _tunable(key):
            raise ProjectFileError(
                f"{excerpt(key)} is not a noise parameter; tune only "
                + ", ".join(TUNABLE), file=os.fspath(path), field=f"set.{excerpt(key, 40)}")
    exp = datasets.load(name, root=root)
    tuned_exp = exp.with_overrides(dict(overrides))
    base = run_slam(exp)
    tuned = run_slam(tuned_exp)
    b, t = nis_test(base.history), nis_test(tuned.history)
    measured = (f"untuned {b.nis_per_dof:.3f}, tuned {t.nis_per_dof:.3f} over "
                f"{int(t.dof.sum())} dof (95 % bounds if the innovations were white: "
                f"{t.bounds[0]:.3f}..{t.bounds[1]:.3f}); lag-1 autocorrelation "
                f"{t.whiteness[0].rho:+.2f}")
    rep.criteria.append(Criterion(
        "NIS per degree of freedom at least twice the untuned run's, and at most 1.25", 2,
        2.0 if 2 * b.nis_per_dof <= t.nis_per_dof <= 1.25 else 0.0, measured))
    rep.criteria.append(Criterion(
        "NIS per degree of freedom in 0.8..1.25", 2,
        2.0 if 0.8 <= t.nis_per_dof <= 1.25 else 0.0, f"tuned {t.nis_per_dof:.3f}"))
    keep = tuned.n_pairings >= 0.75 * base.n_pairings
    rep.criteria.append(Criterion(
        "the tuned filter still pairs at least 75 % as many observations", 2,
        2.0 if keep else 0.0,
        f"{tuned.n_pairings} pairings, untuned {base.n_pairings}"))
    nb, nt = len(base.map), len(tuned.map)
    rep.criteria.append(Criterion(
        "the map does not fragment: at most 25 % more features", 1,
        1.0 if nt <= 1.25 * nb else 0.0, f"{nt} features, untuned {nb}"))
    rep.criteria.append(Criterion(
        "the write-up: which parameters, why, and what the whiteness test says about "
        "the remaining error", 4, None, "see the rubric on the project page"))
    return rep


PROJECTS: dict[str, tuple[str, Callable[..., ProjectReport]]] = {
    "p1_building": ("map a simulated building of your own", check_building),
    "p2_tuning": ("tune the filter on a real dataset until its NIS is consistent",
                  check_tuning),
}


def check_project(name: str, folder: str | os.PathLike[str], **kw: Any) -> ProjectReport:
    """The measured part of project ``name`` for the submission in ``folder``."""
    if name not in PROJECTS:
        raise NavbookInputError(f"unknown project {excerpt(name)!r}; the measured ones are "
                                + ", ".join(PROJECTS) + " (p3_feature is graded as the "
                                "exercise it names)")
    return PROJECTS[name][1](folder, **kw)
