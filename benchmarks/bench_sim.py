"""Simulation and localization (navbook.sim, navbook.localization).

Rows:

- simulating 1000 steps of the corridor world (10 000 encoder readings, 1000 scans of
  181 rays against 8 walls) and writing them as an experiment;
- issue 28, target 3: simulated steps a second on each built-in world (8 000 steps, the
  simulator's own memo cleared; best of two; target >= 2 000). Before (commit b0541c7):
  8 000 steps took 8-9 s on a quiet machine, about 900 steps/s (beacons) and 1 600
  (corridor) in CPU time under load; each seed's output is byte-identical to it
  (``python -m benchmarks.dump_sim compare DIR``);
- one localization step (measurement prediction of every map feature, NNSF matching of
  10 point observations, the pose update) against maps of 10 … 1000 point features,
  and the growth exponent ``b`` of ``time ∝ m^b`` fitted over 100, 300, 1000 features. The
  prediction is ``O(m)`` and the matching ``O(observations × m)``, so ``b`` should be
  about 1 (target: < 1.5; below 1 at small ``m`` where fixed costs dominate).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import row, timeit
from navbook import sim
from navbook.features import PointFeature
from navbook.localization import localization_map, predict_against_map, update_pose
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import innovation, match_nnsf


def _map(m_feat: int, rng: np.random.Generator) -> StochasticMap:
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0.1], 1e-4 * np.eye(3)))
    X = rng.uniform(-30, 30, size=(m_feat, 2))
    X[:10] = rng.uniform(-3, 3, size=(10, 2))          # the ten the robot observes
    feats = [PointFeature(None, X[k], 1e-4 * np.eye(2)) for k in range(m_feat)]
    m.add_many(feats)
    return m


def _observations(m: StochasticMap, robot: DiffDriveRobot,
                  rng: np.random.Generator) -> list[PointFeature]:
    out = []
    for e in list(m)[:10]:
        z, _, _ = PointFeature.predict(e.x, robot.x)
        out.append(PointFeature(None, z + rng.normal(0, 0.01, 2), 1e-4 * np.eye(2)))
    return out


def _step_time(m_feat: int, rng: np.random.Generator) -> float:
    fixed = _map(m_feat, rng)
    robot = DiffDriveRobot("r", [0.05, -0.02, 0.12], np.diag([1e-3, 1e-3, 1e-4]))
    lm = localization_map(fixed, robot)
    obs = _observations(fixed, robot, rng)

    def step() -> None:
        pred = predict_against_map(lm, robot)
        matching = match_nnsf(pred, obs, 0.999)
        inn = innovation(lm, pred, obs, matching)
        update_pose(lm, inn, obs, pred)

    step()
    return timeit(step, repeat=30)


def run() -> list[dict]:
    rng = np.random.default_rng(7)
    out = []
    world = sim.shipped_world("corridor")
    t0 = time.perf_counter()
    run_ = sim.simulate(world, steps=1000, seed=1)
    t_sim = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        sim.write_experiment(run_, Path(d) / "exp")
        t_write = time.perf_counter() - t0
    out.append(row("simulate 1000 steps (corridor)", t_sim, "s", 5.0,
                   f"{len(run_.enc)} encoder readings, {run_.n_steps} scans"))
    out.append(row("write the 1000-step experiment", t_write, "s", 5.0,
                   "setup, .enc, .scn, truth, labels, world"))
    for name in sim.SHIPPED_WORLDS:
        w = sim.shipped_world(name)
        best, cpu = float("inf"), 0.0
        for _ in range(2):
            getattr(sim, "_memo", {}).clear()       # simulate, not recall
            t0, c0 = time.perf_counter(), time.process_time()
            sim.simulate(w, steps=8000, seed=1)
            t = time.perf_counter() - t0
            if t < best:
                best, cpu = t, time.process_time() - c0
        out.append(row(f"simulated steps a second ({name}, 8000 steps)", 8000 / best,
                       "steps/s", 2000.0, f"CPU: {8000 / cpu:.0f} steps/s",
                       higher_is_better=True))
    times = {}
    for m_feat in (10, 100, 300, 1000):
        times[m_feat] = _step_time(m_feat, rng)
        out.append(row(f"localization step, {m_feat} map features", times[m_feat] * 1e3,
                       "ms", 20.0, "10 point observations"))
    ms = np.array([100, 300, 1000])
    b = float(np.polyfit(np.log(ms), np.log([times[int(k)] for k in ms]), 1)[0])
    out.append(row("localization step growth exponent (100..1000)", b, "", 1.5,
                   "time ~ m^b; O(obs x m) matching gives b <= 1"))
    return out
