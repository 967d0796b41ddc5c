"""Graph SLAM at scale (issue 25, item 6): a 20 000-step simulated run in a large world,
and EKF-SLAM's per-step cost against graph SLAM's per-solve cost over the map size.

The world (:func:`grid_world`, built by :func:`navbook.sim.world_from_dict` from a JSON
object) is a 37.5 m × 37.5 m field of 256 point beacons on a jittered 2.5 m grid, driven
in a lawnmower loop (five 35.5 m rows, about 1 100 steps a lap); no walls, so the laser
sees nothing and every feature is a beacon. The robot is the simulator's default.

Rows:

- the 20 000-step run (18 laps, 256 beacons): the front end (:func:`navbook.graphslam.
  record_labels`, the simulator's known association; extraction included), the batch
  Levenberg–Marquardt solve from dead reckoning (target <= 120 s), its peak memory above
  the graph's (a fresh interpreter's ``ru_maxrss``; target <= 1500 MB) and the size of the
  problem (unknowns, factors, non-zeros of ``JᵀJ``); the final position error against the
  truth, and the dead reckoning's;
- for 36, 81, 144 and 256 beacons on the same lawnmower (600 steps each, known association):
  EKF-SLAM's mean time per step over the last 100 steps (``O(n²)`` in the map) and one
  graph SLAM batch solve of the same run, with the fitted exponents against the number
  of features.

``NAVBOOK_BENCH_GRAPH_STEPS`` replaces 20 000 (a quick look);
``NAVBOOK_BENCH_GRAPH_PARTS=long`` or ``=scaling`` runs one part. The sensors reach 4 m.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import row

STEPS = int(os.environ.get("NAVBOOK_BENCH_GRAPH_STEPS", "20000"))
PARTS = os.environ.get("NAVBOOK_BENCH_GRAPH_PARTS", "long,scaling").split(",")
#: The sensors reach 4 m (the simulator's default is 8 m): about four beacons a step, as in
#: the CAS experiments, instead of thirty.
RANGE = 4.0
SIZES = (6, 9, 12, 16)
SIZE_STEPS = int(os.environ.get("NAVBOOK_BENCH_GRAPH_SIZE_STEPS", "600"))


def grid_world(n_side: int = 16, spacing: float = 2.5, seed: int = 0):
    """The benchmark's world: ``n_side²`` beacons on a jittered grid, a lawnmower path."""
    import navbook.sim as sim

    rng = np.random.default_rng(seed)
    side = (n_side - 1) * spacing
    g = np.arange(n_side) * spacing
    B = np.array([(x, y) for x in g for y in g]) + rng.uniform(-0.4, 0.4, (n_side ** 2, 2))
    rows = np.arange(1.25, side, 7.5)
    path: list[list[float]] = []
    for i, y in enumerate(rows):
        xs = (1.0, side - 1.0) if i % 2 == 0 else (side - 1.0, 1.0)
        path += [[float(xs[0]), float(y)], [float(xs[1]), float(y)]]
    path.append(path[0])
    d = {"name": f"grid{n_side}", "walls": [], "beacons": B.tolist(), "path": path}
    return sim.world_from_dict(json.loads(json.dumps(d)), source="grid_world")


def _experiment(folder: Path, n_side: int, steps: int, seed: int = 1) -> Path:
    import navbook.sim as sim

    cfg = sim.SimConfig(rs=RANGE)
    return sim.write_experiment(sim.simulate(grid_world(n_side), steps=steps, seed=seed,
                                             config=cfg), folder / f"grid{n_side}-{steps}")


_CHILD = """
import pickle, resource, sys, time, json
import numpy as np
from navbook import graphslam as gs
rec = pickle.load(open(sys.argv[1], "rb"))
x0 = gs.initial_values(rec, "odometry")
r, J = gs.linearize(rec.graph, x0)
nnz = int((J.T @ J).nnz)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t, c = time.perf_counter(), time.process_time()
x, info = gs.optimize(rec.graph, x0, method="lm")
dt, cpu = time.perf_counter() - t, time.process_time() - c
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
P = x[:3 * rec.graph.n_poses].reshape(-1, 3)
np.save(sys.argv[2], P)
print(json.dumps({"seconds": dt, "cpu": cpu, "mb": (after - before) / 1024,
                  "base_mb": before / 1024, "nnz": nnz, "iterations": info.iterations,
                  "converged": info.converged}))
"""


def _long_run(folder: Path) -> list[dict]:
    import navbook.sim as sim
    from navbook import graphslam as gs

    setup = _experiment(folder, 16, STEPS)
    t = time.perf_counter()
    rec = gs.record_labels(setup)
    t_front = time.perf_counter() - t
    g = rec.graph
    pk = folder / "rec.pkl"
    with open(pk, "wb") as f:
        pickle.dump(rec, f)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(pk), str(folder / "P.npy")],
                         capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    res = json.loads(out.stdout.strip().splitlines()[-1])
    P = np.load(folder / "P.npy")
    truth = sim.read_truth(setup.parent / "truth.csv")
    err = float(np.hypot(*(P[-1, :2] - truth[-1, 2:4])))
    err_dr = float(np.hypot(*(rec.poses[-1, :2] - truth[-1, 2:4])))
    rmse = float(np.sqrt(np.mean(np.sum((P[1:, :2] - truth[:, 2:4]) ** 2, axis=1))))
    n = f"{STEPS} steps, {len(g.feature_ids)} features"
    return [
        row(f"graph SLAM front end ({n})", t_front, "s", None,
            "extraction + known association"),
        row(f"graph SLAM batch LM solve ({n})", res["seconds"], "s", 120.0,
            f"{res['iterations']} iterations, converged={res['converged']}, "
            f"{res['cpu']:.0f} s CPU"),
        row("graph SLAM solve: peak memory above the graph", res["mb"], "MB", 1500.0,
            f"graph held in {res['base_mb']:.0f} MB"),
        row("graph SLAM unknowns / factors", float(g.size), "",
            None, f"{g.n_factors} factors, nnz(JᵀJ) = {res['nnz']}"),
        row("graph SLAM trajectory RMSE vs truth", rmse, "m", None,
            f"final {err:.3f} m; dead reckoning's final {err_dr:.2f} m"),
    ]


def _scaling(folder: Path) -> list[dict]:
    from navbook import graphslam as gs
    from navbook.slam import run_slam

    feats, ekf, graph = [], [], []
    for n_side in SIZES:
        setup = _experiment(folder, n_side, SIZE_STEPS)
        times: list[float] = []
        last = [time.perf_counter()]

        def on_step(res, m, times=times, last=last):
            now = time.perf_counter()
            times.append(now - last[0])
            last[0] = now

        r = run_slam(setup, associate="labels", on_step=on_step)
        rec = gs.record_labels(setup)
        x0 = gs.initial_values(rec, "odometry")
        t = time.perf_counter()
        gs.optimize(rec.graph, x0, method="lm")
        graph.append(time.perf_counter() - t)
        ekf.append(float(np.mean(times[-100:])))
        feats.append(len(r.map))
    out = []
    for f, e, gt in zip(feats, ekf, graph, strict=True):
        out.append(row(f"EKF-SLAM step, {f} features", e * 1e3, "ms", None,
                       f"mean of the last 100 of {SIZE_STEPS} steps"))
        out.append(row(f"graph SLAM solve, {f} features", gt, "s", None,
                       f"{SIZE_STEPS} poses, batch LM"))
    lf = np.log(feats)
    out.append(row("EKF step time ~ n^k: k", float(np.polyfit(lf, np.log(ekf), 1)[0]), "",
                   None, "dense covariance: k -> 2 for large maps"))
    out.append(row("graph solve time ~ n^k: k", float(np.polyfit(lf, np.log(graph), 1)[0]),
                   "", None, "the same runs"))
    return out


def run() -> list[dict]:
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        rows = _long_run(folder) if "long" in PARTS else []
        return rows + (_scaling(folder) if "scaling" in PARTS else [])


if __name__ == "__main__":
    for r in run():
        print(r)
