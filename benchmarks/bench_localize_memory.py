"""Localization as light as SLAM on long runs, in time and peak memory (issue 28, target 2).

One 8 000-step simulated run of the built-in beacons world (``navbook.sim``), written as
an experiment; then, each in a fresh interpreter with one BLAS thread, on that same
experiment: ``run_slam`` and ``run_localization`` against the world's own map
(``world.json``, the map the simulator drew from). Rows: wall time and peak memory
(VmHWM) of each, and the ratios localize / SLAM (targets <= 1). Localization's history
is kept as per-step summaries when :func:`navbook.localization.run_localization` takes
``keep="summary"`` (passed when its signature has ``keep``, so this benchmark runs before
and after that change; the note says which).

Before (issue 28, quiet machine): localize 39 s and 232 MB, SLAM 38 s and 179 MB.
Set ``NAVBOOK_BENCH_LOC_STEPS`` for a shorter run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks import row

STEPS = int(os.environ.get("NAVBOOK_BENCH_LOC_STEPS", "8000"))

_CHILD = """
import inspect, json, sys, time
what, setup, world = sys.argv[1], sys.argv[2], sys.argv[3]
import navbook.sim  # registers the sim datasets and the labels association
t0 = time.perf_counter()
if what == "slam":
    from navbook.slam import run_slam
    res = run_slam(setup)
    n, keep = res.n_steps, "summary"
else:
    from navbook.localization import run_localization
    kw = {}
    if "keep" in inspect.signature(run_localization).parameters:
        kw["keep"] = "summary"
    res = run_localization(setup, world, **kw)
    n, keep = len(res.history), kw.get("keep", "full (no keep= yet)")
secs = time.perf_counter() - t0
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:")]
print(json.dumps({"seconds": secs, "rss_mb": int(hwm[0].split()[1]) / 1024, "steps": n,
                  "keep": keep}))
"""


def _child(what: str, setup: Path, world: Path) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _CHILD, what, str(setup), str(world)],
                         check=True, capture_output=True, text=True, env=env, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run() -> list[dict]:
    from navbook import sim

    with tempfile.TemporaryDirectory(prefix="navbook-bench-loc-") as tmp:
        run_ = sim.simulate(sim.shipped_world("beacons"), steps=STEPS, seed=1)
        setup = sim.write_experiment(run_, Path(tmp) / "run", "run")
        world = setup.parent / "world.json"
        slam = _child("slam", setup, world)
        loc = _child("localize", setup, world)
    what = f"{STEPS}-step simulated beacons run"
    return [
        row(f"slam, {what}, wall time", slam["seconds"], "s", note="one BLAS thread"),
        row(f"localize, {what}, wall time", loc["seconds"], "s",
            note=f"history keep={loc['keep']}; before: 39 s (SLAM 38 s)"),
        row(f"slam, {what}, peak memory", slam["rss_mb"], "MB"),
        row(f"localize, {what}, peak memory", loc["rss_mb"], "MB",
            note="before: 232 MB (SLAM 179 MB)"),
        row(f"localize / slam time, {what}", loc["seconds"] / slam["seconds"], "", 1.0),
        row(f"localize / slam peak memory, {what}", loc["rss_mb"] / slam["rss_mb"], "", 1.0),
    ]
