"""EKF-SLAM, graph SLAM and FastSLAM 1.0 on the same simulated runs (issue 25, item 7).

``python -m benchmarks.study_slam_methods [SEEDS] [STEPS] [PARTICLES]`` simulates the
shipped ``beacons`` world once per seed, runs the three methods on each run with the
simulator's known association (so that only the estimators differ), and prints per
method: position and heading RMSE over all steps and runs, the mean ANEES (NEES averaged
over the runs, then over the steps; 3 expected), the fraction of steps whose ANEES lies
inside the two-sided 95 % bounds for N runs, and the fraction of single-run steps inside
the one-run bounds. Graph SLAM's rows are the *smoothed* poses with their marginals
(every step uses all the data), EKF's and FastSLAM's the filtered ones.

Not a ``bench_`` module: it measures accuracy, not speed, and takes minutes.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np


def compare_methods(world: str = "beacons", seeds: range | list[int] = range(20),
                    steps: int = 100, particles: int = 100) -> dict[str, dict[str, float]]:
    """Run the three methods on the same simulated runs; a dict of numbers per method."""
    import navbook.sim as sim
    from navbook import fastslam as fs
    from navbook import graphslam as gs
    from navbook.consistency import chi2_bounds, nees, pose_errors

    w = sim.shipped_world(world)
    per: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {"ekf": [], "graph": [],
                                                           "fastslam": []}
    with tempfile.TemporaryDirectory(prefix="navbook-methods-") as tmp:
        for s in seeds:
            run = sim.simulate(w, steps=steps, seed=int(s))
            setup = sim.write_experiment(run, Path(tmp) / f"seed{s}")
            truth = run.truth[:, 2:5]
            g = gs.run_graph_slam(setup, associate="labels")
            H_ekf = np.array([st.row() for st in g.ekf.history])
            f = fs.run_fastslam(setup, associate="labels", particles=particles,
                                rng=np.random.default_rng(1000 + int(s)))
            for name, H in (("ekf", H_ekf), ("graph", g.history_array()),
                            ("fastslam", f.history_array())):
                C = H[:, [7, 8, 9, 8, 10, 11, 9, 11, 12]].reshape(-1, 3, 3)
                per[name].append((pose_errors(H[:, 4:7], truth), nees(H[:, 4:7], C, truth)))
    n = len(per["ekf"])
    b1, bn = chi2_bounds(3), chi2_bounds(3, runs=n)
    out = {}
    for name, runs in per.items():
        E = np.array([e for e, _ in runs])                     # (runs, steps, 3)
        N = np.array([v for _, v in runs])                     # (runs, steps)
        anees = N.mean(axis=0)
        out[name] = {
            "rmse_xy": float(np.sqrt(np.mean(E[..., 0] ** 2 + E[..., 1] ** 2))),
            "rmse_theta": float(np.sqrt(np.mean(E[..., 2] ** 2))),
            "anees": float(anees.mean()),
            "median_nees": float(np.median(N)),
            "inside_N": float(np.mean((anees >= bn[0]) & (anees <= bn[1]))),
            "inside_1": float(np.mean((N >= b1[0]) & (N <= b1[1]))),
        }
    out["_bounds"] = {"runs": float(n), "steps": float(steps), "lo": bn[0], "hi": bn[1]}
    return out


def format_results(res: dict[str, dict[str, float]]) -> str:
    b = res["_bounds"]
    lines = [f"{int(b['runs'])} runs x {int(b['steps'])} steps; ANEES 95 % bounds for "
             f"{int(b['runs'])} runs: {b['lo']:.2f}..{b['hi']:.2f}",
             f"{'method':<9} {'RMSE xy [m]':>12} {'RMSE th [rad]':>14} {'ANEES':>8} "
             f"{'ANEES in':>9} {'NEES in (1 run)':>16} {'median NEES':>12}"]
    for name in ("ekf", "graph", "fastslam"):
        r = res[name]
        lines.append(f"{name:<9} {r['rmse_xy']:>12.4f} {r['rmse_theta']:>14.5f} "
                     f"{r['anees']:>8.2f} {100 * r['inside_N']:>8.0f}% "
                     f"{100 * r['inside_1']:>15.0f}% {r['median_nees']:>12.2f}")
    return "\n".join(lines)


if __name__ == "__main__":
    a = sys.argv[1:]
    n_seeds = int(a[0]) if a else 20
    n_steps = int(a[1]) if len(a) > 1 else 100
    n_part = int(a[2]) if len(a) > 2 else 100
    print(format_results(compare_methods(seeds=range(n_seeds), steps=n_steps,
                                         particles=n_part)))
