"""Speed and memory benchmarks: ``python -m benchmarks`` (or ``make benchmarks``).

Each module ``benchmarks/bench_<topic>.py`` defines ``run() -> list[dict]``; every dict
is one table row with the keys ``benchmark`` (name), ``value`` (number), ``unit``,
``target`` (number or ``None``), ``ok`` (bool or ``None``) and optionally ``note``.
Helper :func:`timeit` measures the best of a few repetitions.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def timeit(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall-clock time of ``repeat`` calls of ``fn``, in seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def row(benchmark: str, value: float, unit: str, target: float | None = None,
        note: str = "", higher_is_better: bool = False) -> dict:
    """A table row; ``ok`` is ``value <= target`` (or ``>=`` with ``higher_is_better``)."""
    ok = None
    if target is not None:
        ok = value >= target if higher_is_better else value <= target
    return {"benchmark": benchmark, "value": value, "unit": unit, "target": target,
            "ok": ok, "note": note}
