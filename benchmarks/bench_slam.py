"""EKF-SLAM (navbook.slam): the four compatibility runs and the per-step cost growth.

Rows:

- the four compat runs (sjursflat beacons and lines, bakery1, bakery3) end to end,
  file reading included, in a fresh interpreter: wall time (target <= 2 s in total;
  the original needs about 600 s for the same runs under Octave here) and peak memory
  (target <= 300 MB);
- one full SLAM step (robot displacement, measurement prediction, NNSF, stacked update)
  on synthetic maps of 100 ... 1000 point landmarks with 20 observations; the fitted
  exponent of time ~ n^k (target <= 2.2: nothing O(n^3)) and the 1000-landmark time
  (target <= 50 ms).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from benchmarks import row
from navbook.features import PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import estimate, match_nnsf, predict_measurements, robot_displacement

RUNS = {"sjursflat-beacons": 280, "sjursflat-lines": 280, "bakery1": 160, "bakery3": 72}

_CHILD = """
import json, resource, sys, time
t0 = time.perf_counter()
from navbook.slam import run_slam
import navbook.extraction, navbook.io, scipy.stats  # imports are not the runs' cost
t1 = time.perf_counter()
runs = json.loads(sys.argv[1])
times, cpu = {}, {}
for name, n in runs.items():
    t, c = time.perf_counter(), time.process_time()
    run_slam(name, steps=n, compat=True)
    times[name] = time.perf_counter() - t
    cpu[name] = time.process_time() - c
# VmHWM is this process's own peak; ru_maxrss would keep the parent's peak across exec
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:")]
rss = (int(hwm[0].split()[1]) if hwm
       else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) / 1024
print(json.dumps({"import": t1 - t0, "times": times, "cpu": cpu, "rss_mb": rss}))
"""


def _compat_runs() -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(RUNS)], check=True,
                         capture_output=True, text=True, env=dict(os.environ))
    return json.loads(out.stdout.strip().splitlines()[-1])


def _synthetic(n_landmarks: int, n_obs: int, rng: np.random.Generator):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0.0, 0.0, 0.3], 1e-3 * np.eye(3)))
    X = rng.uniform(-30, 30, size=(n_landmarks, 2))
    m.add_many([PointFeature(None, X[k], 0.01 * np.eye(2)) for k in range(n_landmarks)])
    n = m.size
    L = rng.normal(scale=1e-2, size=(n, 4))          # a dense, correlated SPD covariance
    m.set_state(m.x, L @ L.T + 1e-3 * np.eye(n))
    pick = rng.choice(n_landmarks, size=n_obs, replace=False)
    obs = []
    for j in pick:
        z, _, _ = PointFeature.predict(X[j], m.x[:3])
        obs.append(PointFeature(None, z + rng.normal(scale=0.01, size=2), 1e-3 * np.eye(2)))
    return m, obs


def _step_time(n_landmarks: int, rng: np.random.Generator, repeat: int = 5) -> float:
    best = float("inf")
    for _ in range(repeat):
        m, obs = _synthetic(n_landmarks, 20, rng)
        r = m.robot.copy(x=[0.01, 0.0, 0.3], C=1.1e-3 * np.eye(3))
        F = np.eye(3)
        t0 = time.perf_counter()
        robot_displacement(m, r, F)
        pred = predict_measurements(m)
        res = match_nnsf(pred, obs, 0.999)
        estimate(m, pred, obs, res)
        best = min(best, time.perf_counter() - t0)
    return best


def run() -> list[dict]:
    rows = []
    got = _compat_runs()
    total = sum(got["times"].values())
    for name, t in got["times"].items():
        rows.append(row(f"slam compat run {name}", t, "s",
                        note=f"CPU {got['cpu'][name]:.3f} s"))
    rows.append(row("slam four compat runs, total", total, "s", 2.0,
                    f"CPU {sum(got['cpu'].values()):.2f} s; imports {got['import']:.2f} s "
                    "not included; Octave: ~600 s"))
    rows.append(row("slam four compat runs, peak memory", got["rss_mb"], "MB", 300.0))
    rng = np.random.default_rng(1)
    sizes = [100, 200, 400, 700, 1000]
    times = [_step_time(n, rng) for n in sizes]
    for n, t in zip(sizes, times, strict=True):
        rows.append(row(f"slam step, {n} landmarks, 20 observations", t * 1e3, "ms",
                        50.0 if n == 1000 else None))
    k = float(np.polyfit(np.log(sizes), np.log(times), 1)[0])
    rows.append(row("slam step cost growth exponent (time ~ n^k)", k, "", 2.2))
    return rows
