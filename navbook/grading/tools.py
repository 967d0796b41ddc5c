"""Building blocks for checks: calling student code, comparing, diagnosing.

Every helper raises :class:`~navbook.grading.core.GradingFailure` with a message meant for
the student: which output, which case, which entry, what was expected, and a hint when
the wrong value matches a known mistake (see :func:`diagnose`).
"""

from __future__ import annotations

import contextlib
import copy
import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from navbook.grading.core import GradingFailure

__all__ = [
    "fail",
    "random_phase",
    "in_random_case",
    "redact_expected",
    "call",
    "as_array",
    "as_tuple",
    "as_float",
    "fmt",
    "close",
    "assert_close",
    "value_gate",
    "diagnose",
    "angle_diff",
    "num_jacobian",
    "assert_covariance",
    "random_pose",
    "random_cov",
]

# The running check's generator and its state when the check began: once the state has
# moved, the check has drawn a random case, whose expected answer a message must not show
# (a submission could otherwise collect the answers of the cases it fails).
_PHASE: list[tuple[Any, Any]] = []


@contextlib.contextmanager
def random_phase(rng: np.random.Generator) -> Iterator[None]:
    """While a check runs with ``rng``: failures after its first random draw are random
    cases (:func:`in_random_case`), whose messages do not show the expected answer."""
    _PHASE.append((rng, copy.deepcopy(rng.bit_generator.state)))
    try:
        yield
    finally:
        _PHASE.pop()


def in_random_case() -> bool:
    """Whether the running check has drawn from its generator (hand-built edge cases come
    first and draw nothing)."""
    if not _PHASE:
        return False
    rng, state = _PHASE[-1]
    return bool(rng.bit_generator.state != state)


_EXPECTED_INLINE = re.compile(r"[,;]?\s*\(?\bexpected\b[^\n]*")


def redact_expected(msg: str) -> str:
    """``msg`` without what it says is expected: an ``expected …`` line and the more
    indented lines below it go, and so does ``, expected …`` up to the end of its line."""
    out: list[str] = []
    skip_indent: int | None = None
    hidden = False
    for line in msg.split("\n"):
        indent = len(line) - len(line.lstrip())
        if skip_indent is not None:
            if line.strip() and (indent > skip_indent or line.lstrip().startswith("[")):
                continue  # the expected value's further lines (a matrix)
            skip_indent = None
        if line.strip().lower().startswith("expected"):
            skip_indent = indent
            hidden = True
            continue
        new = _EXPECTED_INLINE.sub("", line)
        hidden |= new != line
        out.append(new)
    text = "\n".join(out)
    if hidden:
        text += ("\n  (a random case: its right answer is not shown; the hand-built cases, "
                 "which run first, show theirs)")
    return text


def fail(msg: str) -> None:
    """Raise :class:`GradingFailure` with ``msg`` (in a random case, without the expected
    answer: :func:`redact_expected`)."""
    raise GradingFailure(redact_expected(msg) if in_random_case() else msg)


def call(fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
    """Call the student's function with deep copies of the arguments.

    While grading, ``fn`` is a proxy (:class:`navbook.grading.runner.RemoteFunction`) that
    sends the arguments to the sandboxed worker as plain data and returns its plain-data
    answer; the copies keep our own inputs intact even for a local callable.
    """
    return fn(*copy.deepcopy(args), **copy.deepcopy(kw))


def fmt(a: Any, digits: int = 4) -> str:
    """Compact text for a number or an array."""
    arr = np.asarray(a, dtype=float)
    with np.printoptions(precision=digits, suppress=True, linewidth=200):
        return np.array2string(arr, separator=", ") if arr.ndim else f"{float(arr):.{digits}g}"


def as_array(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a finite float array of exactly ``shape``; else a clear failure.

    The documented return type is enforced: ``value`` must be a numpy ``ndarray`` (not a
    list or a tuple) of exactly ``shape`` (a flat ``(2k,)`` array is not a ``(k, 2)`` one).
    """
    if not isinstance(value, np.ndarray):
        fail(f"{what} should be a numpy array (ndarray) of shape {shape}, got a "
             f"{type(value).__name__}: {_short(value)}\n  Hint: return np.array(...), "
             "not a list or a tuple.")
    if value.dtype.kind not in "biuf":
        fail(f"{what} should be a real numeric array, got dtype {value.dtype}")
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        hint = ""
        if arr.size == int(np.prod(shape)):
            hint = f" (same number of entries: return a 1-D array, e.g. with .reshape({shape}))" \
                if len(shape) == 1 else " (did you return the transpose or a flat array?)"
        fail(f"{what} should have shape {shape}, got shape {arr.shape}{hint}")
    if not np.isfinite(arr).all():
        fail(f"{what} contains NaN or inf: {fmt(arr)}")
    return arr


def as_tuple(value: Any, n: int, what: str) -> tuple[Any, ...]:
    """``value`` if it is a tuple of exactly ``n`` items; else a clear failure.

    The stubs document several return values as a tuple (``return a, b``), which is what
    the sandbox's answer channel carries (it keeps tuples and lists apart): a list, an
    array or a tuple of another length fails. ``what`` names the documented return,
    e.g. ``"odometry_jacobians must return (F_x, F_u)"``.
    """
    if type(value) is not tuple:
        got = type(value).__name__
        hint = (" Hint: write `return a, b` (a tuple), not `return [a, b]`."
                if isinstance(value, list) else "")
        fail(f"{what}: a tuple of {n}, got a {got}: {_short(value)}{hint}")
    if len(value) != n:
        fail(f"{what}: a tuple of {n}, got a tuple of {len(value)}")
    return value


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 200 else text[:197] + "..."


def as_float(value: Any, what: str) -> float:
    """``value`` as a finite float: a Python or numpy real number (or a 0-d array)."""
    if isinstance(value, bool) or not (isinstance(value, int | float | np.integer | np.floating)
                                       or (isinstance(value, np.ndarray) and value.ndim == 0
                                           and value.dtype.kind in "iuf")):
        shape = f" of shape {value.shape}" if isinstance(value, np.ndarray) else ""
        fail(f"{what} should be a single number (a float), got a {type(value).__name__}"
             f"{shape}: {_short(value)}")
    v = float(np.asarray(value, dtype=float).reshape(()))
    if not np.isfinite(v):
        fail(f"{what} is {v}")
    return v


def angle_diff(a: Any, b: Any) -> np.ndarray:
    """``a - b`` wrapped into ``[-pi, pi)``."""
    return (np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def _diff(actual: np.ndarray, expected: np.ndarray, angular: Sequence[int] | None) -> np.ndarray:
    d = np.asarray(actual, dtype=float) - np.asarray(expected, dtype=float)
    if angular:
        d = d.copy()
        idx = list(angular)
        d[..., idx] = angle_diff(np.asarray(actual)[..., idx], np.asarray(expected)[..., idx])
    return d


def close(actual: Any, expected: Any, *, atol: float = 1e-8, rtol: float = 1e-6,
          angular: Sequence[int] | None = None) -> bool:
    """Whether ``actual`` matches ``expected`` (angles in ``angular`` compared modulo 2π)."""
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    if a.shape != e.shape:
        return False
    return bool(np.all(np.abs(_diff(a, e, angular)) <= atol + rtol * np.abs(e)))


def assert_close(actual: Any, expected: Any, what: str, *, atol: float = 1e-8,
                 rtol: float = 1e-6, angular: Sequence[int] | None = None,
                 labels: Sequence[str] | None = None, context: str = "",
                 hints: Sequence[tuple[str, Any]] = ()) -> None:
    """Fail unless ``actual`` matches ``expected`` within ``atol + rtol*|expected|``.

    Parameters
    ----------
    what : str
        Name of the output, e.g. ``"compound(x_ij, x_jk)"``.
    angular : sequence of int, optional
        Indices along the last axis that are angles (compared modulo 2π).
    labels : sequence of str, optional
        Names of the entries along the last axis (``["x", "y", "θ"]``).
    context : str
        The inputs of the failing case, appended to the message.
    hints : sequence of (str, array)
        Known wrong answers; if ``actual`` matches one, its text is added to the message.
    """
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    if a.shape != e.shape:
        fail(f"{what} has shape {a.shape}, expected {e.shape}{context}")
    if close(a, e, atol=atol, rtol=rtol, angular=angular):
        return
    err = np.abs(_diff(a, e, angular)) - (atol + rtol * np.abs(e))
    idx = np.unravel_index(int(np.argmax(err)), err.shape) if err.ndim else ()
    if a.ndim == 0:
        where = ""
    elif a.ndim == 1:
        where = f" entry {labels[idx[0]] if labels else idx[0]}"
    else:
        where = f" entry [{', '.join(str(int(i)) for i in idx)}]"
    if in_random_case():  # the answer of a random case is not shown
        msg = (f"{what}{where} is {fmt(a[idx], 6)}: wrong beyond the tolerance.\n"
               f"  got      {fmt(a)}{context}\n  (a random case: its right answer is not "
               "shown; the hand-built cases, which run first, show theirs)")
    else:
        msg = (f"{what}{where} is {fmt(a[idx], 6)}, expected {fmt(e[idx], 6)}.\n"
               f"  got      {fmt(a)}\n  expected {fmt(e)}{context}")
    hint = diagnose(a, hints, atol=atol, rtol=rtol, angular=angular)
    if hint:
        msg += f"\n  Hint: {hint}"
    raise GradingFailure(msg)


def value_gate(actual: Any, expected: Any, what: str, *, atol: float = 1e-8,
               rtol: float = 1e-5, angular: Sequence[int] | None = None,
               context: str = "") -> None:
    """The value check that pairs a property check (symmetric PSD, an angle's range, an
    invariance, empty input): a constant answer, or a stub, can have the property, so the
    property's points go only to a value close to the right one (tolerances looser than
    the value checks'; the message does not show the expected value)."""
    a = np.asarray(actual, dtype=float)
    e = np.asarray(expected, dtype=float)
    if a.shape == e.shape and close(a, e, atol=atol, rtol=rtol, angular=angular):
        return
    raise GradingFailure(
        f"{what} is not the right value, so this property is not credited (a property "
        "check scores only with the right value; see the value checks of this function "
        f"for what is wrong){context}")


def diagnose(actual: Any, hints: Sequence[tuple[str, Any]], *, atol: float = 1e-8,
             rtol: float = 1e-6, angular: Sequence[int] | None = None) -> str | None:
    """The text of the first hint whose wrong answer ``actual`` matches, else ``None``."""
    for text, wrong in hints:
        try:
            w = wrong() if callable(wrong) else wrong
        except Exception:
            continue
        if w is not None and close(actual, w, atol=atol, rtol=rtol, angular=angular):
            return text
    return None


def num_jacobian(f: Callable[[np.ndarray], np.ndarray], x: Any, eps: float = 1e-6,
                 angular_out: Sequence[int] | None = None) -> np.ndarray:
    """Central finite-difference Jacobian of ``f`` at ``x`` (angle outputs unwrapped)."""
    x = np.asarray(x, dtype=float)
    f0 = np.asarray(f(x), dtype=float)
    J = np.zeros((f0.size, x.size))
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = eps
        d = _diff(np.asarray(f(x + dx), float), np.asarray(f(x - dx), float), angular_out)
        J[:, k] = d.ravel() / (2 * eps)
    return J


def assert_covariance(C: np.ndarray, what: str, context: str = "", tol: float = 1e-9) -> None:
    """Fail unless ``C`` is symmetric and positive semi-definite (relative ``tol``)."""
    scale = max(float(np.abs(C).max(initial=0.0)), 1e-300)
    asym = float(np.abs(C - C.T).max(initial=0.0))
    if asym > tol * scale + 1e-15:
        i, j = np.unravel_index(int(np.argmax(np.abs(C - C.T))), C.shape)
        fail(f"{what} is not symmetric: entry [{i}, {j}] is {C[i, j]:.6g} but [{j}, {i}] is "
             f"{C[j, i]:.6g}{context}")
    ev = np.linalg.eigvalsh((C + C.T) / 2)
    if ev.min() < -tol * scale - 1e-15:
        fail(f"{what} is not positive semi-definite: its smallest eigenvalue is {ev.min():.3g}"
             f"{context}")


def random_pose(rng: np.random.Generator, scale: float = 5.0) -> np.ndarray:
    """A pose with x, y uniform in [-scale, scale] and θ uniform in [0, 2π)."""
    return np.array([*rng.uniform(-scale, scale, 2), rng.uniform(0.0, 2 * np.pi)])


def random_cov(rng: np.random.Generator, n: int, scale: float = 0.1) -> np.ndarray:
    """A random symmetric positive-definite ``(n, n)`` matrix with entries ~ ``scale²``."""
    A = rng.normal(0.0, scale, (n, n))
    return A @ A.T + (scale**2) * 0.1 * np.eye(n)
