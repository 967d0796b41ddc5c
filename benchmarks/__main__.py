"""Run every ``benchmarks/bench_*.py`` and print one table.

Usage: ``python -m benchmarks [NAME ...]`` (``NAME`` selects modules, e.g. ``io`` for
``bench_io.py``). Exit status 1 when a row misses its target or a module fails.
"""

from __future__ import annotations

import importlib
import sys
import traceback
from pathlib import Path


def _fmt(v: object) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    here = Path(__file__).resolve().parent
    names = sorted(p.stem for p in here.glob("bench_*.py"))
    if argv:
        want = {a.removeprefix("bench_").removesuffix(".py") for a in argv}
        names = [n for n in names if n.removeprefix("bench_") in want]
    rows: list[dict] = []
    failed = False
    for name in names:
        try:
            mod = importlib.import_module(f"benchmarks.{name}")
            got = mod.run()
        except Exception as e:  # report and go on with the other modules
            traceback.print_exc()
            rows.append({"benchmark": f"{name}: FAILED ({type(e).__name__}: {e})",
                         "value": None, "unit": "", "target": None, "ok": False})
            failed = True
            continue
        for r in got:
            r = dict(r)
            r.setdefault("module", name)
            rows.append(r)
    head = ("benchmark", "value", "unit", "target", "ok", "note")
    table = [tuple(_fmt(r.get(k)) if k != "note" else str(r.get(k) or "") for k in head)
             for r in rows]
    widths = [max(len(x[i]) for x in (head, *table)) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    print(fmt.format(*head).rstrip())
    print(fmt.format(*("-" * w for w in widths)).rstrip())
    for t in table:
        print(fmt.format(*t).rstrip())
    if any(r.get("ok") is False for r in rows):
        failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
