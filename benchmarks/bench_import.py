"""Import time: what ``import navbook`` (and so every ``navbook`` command) costs.

Each measurement runs in a fresh interpreter (``python -c``): the time from before
``import numpy`` to after it, and from there to after ``import navbook`` (or
``navbook.cli``, what the ``navbook`` command imports). Best of five runs, wall time.
Target (issue 14): ``import navbook`` at most 0.15 s more than ``import numpy`` — nothing
heavy (scipy, matplotlib) is imported until a function needs it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from benchmarks import row

_CHILD = """
import json, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
import importlib
importlib.import_module(sys.argv[1])
t2 = time.perf_counter()
heavy = sorted(m for m in ("scipy", "scipy.stats", "scipy.linalg", "matplotlib", "ipywidgets",
                           "tqdm") if m in sys.modules)
print(json.dumps({"numpy": t1 - t0, "over": t2 - t1, "heavy": heavy}))
"""


def import_cost(module: str, repeat: int = 5) -> dict:
    """Best-of-``repeat`` cost of importing ``module`` after numpy, in a fresh interpreter."""
    best: dict | None = None
    for _ in range(repeat):
        out = subprocess.run([sys.executable, "-c", _CHILD, module], check=True,
                             capture_output=True, text=True, env=dict(os.environ))
        got = json.loads(out.stdout.strip().splitlines()[-1])
        if best is None or got["over"] < best["over"]:
            best = got
    assert best is not None
    return best


def run() -> list[dict]:
    rows = []
    for module, target in (("navbook", 0.15), ("navbook.cli", None)):
        got = import_cost(module)
        heavy = ", ".join(got["heavy"]) or "none"
        rows.append(row(f"import {module} (over import numpy)", got["over"], "s", target,
                        note=f"numpy itself {got['numpy']:.3f} s; heavy modules loaded: "
                        f"{heavy}; best of 5, fresh interpreter"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for r in run():
        print(r)
