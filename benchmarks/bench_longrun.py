"""Long EKF-SLAM runs hold their map with feature management (``manage=True``).

For the simulated beacons world and the corridor (lines) world, one run of ``STEPS``
steps (env ``NAVBOOK_LONG_STEPS``, default 2000; ``python -m benchmarks.bench_longrun
--steps 20000`` for the long check) with ``manage=True``:

- pairings per step in the last ``w`` steps over those in the first ``w``
  (``w = min(1000, STEPS // 4)``; target >= 0.8);
- duplicates: map features beyond one per world feature
  (:func:`navbook.sim.world_features_of`; target 0);
- the final pose error in standard deviations, ``max |e_i| / σ_i`` over x, y, θ
  (target < 3);
- seconds per step (no target: the machine decides).

Measured with ``--steps 20000`` (seed 1, NNSF, ``manage=True``): beacons 5.75 -> 5.74
pairings per step (ratio 0.998), 12 map features for 12 world features, final pose error
0.84 σ (0.004 m); corridor 1.74 -> 1.72 (0.991), 8 for 8, 0.49 σ (0.002 m).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import row
from navbook import sim
from navbook.geometry import diffangleunwrap
from navbook.map import StochasticMap
from navbook.slam import run_slam


def long_run(world: str, steps: int, seed: int = 1, manage: bool = True,
             associate: str | None = None) -> dict[str, float]:
    """One run's figures (see the module docstring)."""
    with tempfile.TemporaryDirectory() as d:
        run_ = sim.simulate(sim.shipped_world(world), steps=steps, seed=seed)
        setup = sim.write_experiment(run_, Path(d) / "e", f"sim{world}")
        t0 = time.perf_counter()
        res = run_slam(setup, manage=manage, associate=associate)
        secs = time.perf_counter() - t0
        truth = sim.read_truth(setup.parent / "truth.csv")
        world_map = StochasticMap.load(setup.parent / "world.json")
    w = min(1000, max(steps // 4, 1))
    n = np.array([s.n_matched for s in res.history], dtype=float)
    owner = sim.world_features_of(res.map, world_map)
    vals = [v for v in owner.values() if v is not None]
    x, C = res.map.x[0:3], res.map.C[0:3, 0:3]
    e = np.array([x[0] - truth[-1, 2], x[1] - truth[-1, 3],
                  float(diffangleunwrap(x[2], truth[-1, 4]))])
    return {"ratio": float(n[-w:].mean() / max(n[:w].mean(), 1e-12)),
            "first": float(n[:w].mean()), "last": float(n[-w:].mean()), "window": w,
            "features": len(res.map), "world": len(world_map),
            "duplicates": len(vals) - len(set(vals)),
            "sigmas": float(np.max(np.abs(e) / np.sqrt(np.diag(C)))),
            "position_error": float(np.hypot(e[0], e[1])),
            "seconds_per_step": secs / max(res.n_steps, 1), "steps": res.n_steps}


def run(steps: int | None = None, worlds: tuple[str, ...] = ("beacons", "corridor")
        ) -> list[dict]:
    steps = steps or int(os.environ.get("NAVBOOK_LONG_STEPS", "2000"))
    out = []
    for world in worlds:
        r = long_run(world, steps)
        tag = f"{world}, {steps} steps, manage"
        out.append(row(f"pairings/step last/first {r['window']} ({tag})", r["ratio"], "",
                       0.8, f"{r['first']:.2f} -> {r['last']:.2f}", higher_is_better=True))
        out.append(row(f"duplicate map features ({tag})", r["duplicates"], "", 0,
                       f"{r['features']} map features, {r['world']} world features"))
        out.append(row(f"final pose error in sigmas ({tag})", r["sigmas"], "sigma", 3.0,
                       f"position error {r['position_error']:.3f} m"))
        out.append(row(f"time per step ({tag})", r["seconds_per_step"] * 1e3, "ms", None))
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--world", action="append", choices=("beacons", "corridor"))
    a = ap.parse_args()
    for r in run(a.steps, tuple(a.world or ("beacons", "corridor"))):
        print(r)
