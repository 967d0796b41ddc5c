"""Exercise and check definitions, and the registry of exercises.

An :class:`Exercise` names the student module (``ex01_geometry.py`` for key
``ex01_geometry``), the functions the student writes, the navbook functions the student
must *not* call (they are the oracle), and a list of weighted :class:`Check` objects.
A check receives the student's function and a seeded :class:`numpy.random.Generator`;
it returns normally when the function passes and raises :class:`GradingFailure` with a
message that says what is wrong (and, when it can tell, why) otherwise.
"""

from __future__ import annotations

import importlib
import re
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "GradingFailure",
    "Check",
    "Exercise",
    "EXERCISE_MODULES",
    "get_exercise",
    "available_exercises",
    "exercise_for_file",
]

# Modules of navbook.grading that define one exercise each (attribute ``EXERCISE``).
# To add an exercise, write navbook/grading/exNN_topic.py and add its name here.
EXERCISE_MODULES: tuple[str, ...] = (
    "ex01_geometry",
    "ex02_odometry",
    "ex03_fitline",
    "ex04_beacons",
    "ex05_gating",
    "ex06_augment",
    "ex07_update",
    "ex08_localization",
    "ex09_line_model",
    "ex10_nees",
    "ex11_tuning",
)


class GradingFailure(AssertionError):
    """A check failed; the message is shown to the student."""


CheckFn = Callable[[Callable[..., Any], Any], None]


@dataclass(frozen=True)
class Check:
    """One weighted, all-or-nothing test of one student function.

    Attributes
    ----------
    function : str
        Name of the student function under test.
    name : str
        Short description, shown in the score table and ``results.json``.
    points : float
        Score when it passes (0 when it fails).
    run : callable
        ``run(fn, rng)``; raises :class:`GradingFailure` (or any exception) on failure.
    timeout : float
        Seconds before the check is stopped and scored 0.
    wants_seed : bool
        ``run`` takes a keyword ``seed``: the base seed itself, for a check whose truth is
        a secret of the grading seed (exercise 11's wheel noise), the same for every
        submission.
    """

    function: str
    name: str
    points: float
    run: CheckFn
    timeout: float = 3.0
    wants_seed: bool = False

    def seed(self, base: int) -> int:
        """A seed that depends on ``base`` and on the check's name only."""
        return (base * 1_000_003 + zlib.crc32(f"{self.function}:{self.name}".encode())) % 2**32

    def rng(self, base: int, submission: bytes | None = None) -> Any:
        """The check's :class:`numpy.random.Generator`: from ``base`` and the check's name,
        and, given the submitted file's bytes, from their SHA-256 as well, so that random
        cases are drawn per submission (the same file and base seed: the same cases)."""
        import hashlib

        import numpy as np

        if submission is None:
            return np.random.default_rng(self.seed(base))
        digest = hashlib.sha256(submission).digest()
        words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 32, 4)]
        return np.random.default_rng([self.seed(base), *words])


@dataclass
class Exercise:
    """An exercise: the student module, its functions, the forbidden oracle, the checks.

    Attributes
    ----------
    key : str
        File stem of the student module, e.g. ``"ex01_geometry"``.
    title : str
    functions : tuple of str
        The functions the student writes (each starts as a stub).
    forbidden : tuple of str
        Fully qualified navbook names (``"navbook.geometry.compound"``,
        ``"navbook.features.PointFeature.integrate"``) that a submission must not use:
        they compute what the student is asked to compute.
    checks : list of Check
    allowed_modules : tuple of str
        Self-contained navbook modules (``"navbook.geometry"``) the submission may import:
        copies of them are the only navbook the sandbox holds. None of their names may be
        forbidden.
    """

    key: str
    title: str
    functions: tuple[str, ...]
    forbidden: tuple[str, ...] = ()
    checks: list[Check] = field(default_factory=list)
    allowed_modules: tuple[str, ...] = ()

    @property
    def blocked_packages(self) -> tuple[str, ...]:
        """Top-level packages hidden from the submission: navbook, and every package a
        forbidden name belongs to (``filterpy`` for the EKF update)."""
        tops = ["navbook"] + [q.split(".")[0] for q in self.forbidden]
        return tuple(dict.fromkeys(tops))

    @property
    def prefix(self) -> str:
        """``"ex01"`` for ``"ex01_geometry"``: how submitted files are recognised."""
        return self.key.split("_", 1)[0]

    @property
    def max_score(self) -> float:
        return float(sum(c.points for c in self.checks))

    def check(self, function: str, name: str, points: float = 1.0,
              timeout: float = 3.0) -> Callable[[CheckFn], CheckFn]:
        """Decorator registering ``run(fn, rng)`` as a check of ``function``."""
        if function not in self.functions:
            raise ValueError(f"{function!r} is not a function of exercise {self.key}")

        def deco(run: CheckFn) -> CheckFn:
            import inspect

            wants = "seed" in inspect.signature(run).parameters
            self.checks.append(Check(function, name, float(points), run, float(timeout),
                                     wants))
            return run

        return deco

    def points_of(self, function: str) -> float:
        return float(sum(c.points for c in self.checks if c.function == function))


_CACHE: dict[str, Exercise] = {}
_ERRORS: dict[str, str] = {}


def get_exercise(key: str) -> Exercise:
    """Load the exercise ``key`` (e.g. ``"ex01_geometry"`` or just ``"ex01"``).

    Raises
    ------
    KeyError
        If no exercise has that key.
    ImportError
        If the exercise's checks cannot be loaded (e.g. its oracle module is missing).
    """
    name = _resolve(key)
    if name not in _CACHE:
        mod = importlib.import_module(f"navbook.grading.{name}")
        _CACHE[name] = mod.EXERCISE
    return _CACHE[name]


def _resolve(key: str) -> str:
    for name in EXERCISE_MODULES:
        if key == name or key == name.split("_", 1)[0]:
            return name
    raise KeyError(f"no exercise {key!r}; known: {', '.join(EXERCISE_MODULES)}")


def available_exercises() -> tuple[list[Exercise], dict[str, str]]:
    """All exercises that load, and ``{key: reason}`` for those that do not."""
    ok: list[Exercise] = []
    bad: dict[str, str] = {}
    for name in EXERCISE_MODULES:
        try:
            ok.append(get_exercise(name))
        except Exception as exc:  # an oracle module not importable: report, don't crash
            bad[name] = f"{type(exc).__name__}: {exc}"
    return ok, bad


_PREFIX = re.compile(r"^(ex\d\d)")


def exercise_for_file(stem: str) -> str | None:
    """The exercise key a submitted file belongs to, from its name (``ex03...py``)."""
    m = _PREFIX.match(stem.lower())
    if not m:
        return None
    for name in EXERCISE_MODULES:
        if name.startswith(m.group(1) + "_"):
            return name
    return None
