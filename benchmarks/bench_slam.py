"""EKF-SLAM (navbook.slam): the four compatibility runs and the per-step cost growth.

Rows:

- the four compat runs (sjursflat beacons and lines, bakery1, bakery3) end to end,
  file reading included, in a fresh interpreter: wall time (target <= 2 s in total;
  the original needs about 600 s for the same runs under Octave here) and peak memory
  (target <= 300 MB);
- issue 28: each of the four runs against the original under GNU Octave, in compat and
  default mode, as a ratio (target >= 500x). ``octave-cli`` is not installed here, so the
  original's times are the recorded ones: ``NAVBOOK_REFERENCE/<run>_elapsed.txt`` (the
  runs that produced the reference outputs) and, for bakery3, the side-by-side 82.5 s of
  issue 28 (the file says 54.5 s). Each run's time is the best of three in one fresh
  interpreter (file reading included, imports not); the CPU time is in the note;
- one full SLAM step (robot displacement, measurement prediction, NNSF, stacked update)
  on synthetic maps of 100 ... 1000 point landmarks with 20 observations; the fitted
  exponent of time ~ n^k (target <= 2.2: nothing O(n^3)) and the 1000-landmark time
  (target <= 50 ms);
- a long run (issue 13): 10 000 steps of a synthetic beacon experiment written by
  :func:`write_long_run` (three laps of a 20 m circle through 200 beacons), run by
  ``run_slam`` in a fresh interpreter: peak memory (target <= 300 MB), no NaN, and the
  covariance symmetric PSD at every 100th step (``check_map_covariance(fast=True)``
  raises otherwise), the final smallest eigenvalue.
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

#: The original toolbox under GNU Octave 7.3 on this machine, seconds per run (see the
#: module docstring); used when ``NAVBOOK_REFERENCE`` has no ``<run>_elapsed.txt``.
ORIGINAL_SECONDS = {"sjursflat-beacons": 222.5, "sjursflat-lines": 273.8, "bakery1": 116.5,
                    "bakery3": 82.5}
#: Measured side by side with the original (issue 28), preferred over the file.
SIDE_BY_SIDE = {"bakery3": 82.5}

_RATIO_CHILD = """
import json, sys, time
from navbook.slam import run_slam
import navbook.extraction, navbook.io, scipy.stats  # imports are not the runs' cost
runs = json.loads(sys.argv[1])
out = {}
for compat in (True, False):
    for name, n in runs.items():
        best, cpu = float("inf"), 0.0
        for _ in range(3):
            t, c = time.perf_counter(), time.process_time()
            run_slam(name, steps=n, compat=compat)
            w = time.perf_counter() - t
            if w < best:
                best, cpu = w, time.process_time() - c
        out[f"{name}|{int(compat)}"] = [best, cpu]
print(json.dumps(out))
"""


def original_seconds() -> dict[str, tuple[float, str]]:
    """The original's time per run and where it comes from."""
    ref = os.environ.get("NAVBOOK_REFERENCE")
    out = {}
    for name, default in ORIGINAL_SECONDS.items():
        if name in SIDE_BY_SIDE:
            out[name] = (SIDE_BY_SIDE[name], "side by side, issue 28")
            continue
        try:
            with open(os.path.join(ref or "", f"{name}_elapsed.txt")) as f:
                out[name] = (float(f.read().split()[0]), "reference _elapsed.txt")
        except (OSError, ValueError, IndexError):
            out[name] = (default, "recorded")
    return out


def ratio_rows() -> list[dict]:
    """Issue 28, target 1: navbook against the original, each run, both modes."""
    import shutil

    orig = original_seconds()
    how = ("octave-cli found but not run here (the original's code is not in the "
           "repository): recorded times" if shutil.which("octave-cli")
           else "octave-cli not installed: recorded times")
    out = subprocess.run([sys.executable, "-c", _RATIO_CHILD, json.dumps(RUNS)], check=True,
                         capture_output=True, text=True, env=dict(os.environ))
    got = json.loads(out.stdout.strip().splitlines()[-1])
    rows = []
    for compat in (True, False):
        for name in RUNS:
            wall, cpu = got[f"{name}|{int(compat)}"]
            o, src = orig[name]
            rows.append(row(f"slam {name} ({'compat' if compat else 'default'}): original / "
                            "navbook", o / wall, "x", 500.0,
                            note=f"{wall:.3f} s (CPU {cpu:.3f} s, {o / cpu:.0f}x) vs "
                                 f"{o:.1f} s ({src}); {how}",
                            higher_is_better=True))
    return rows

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
    rows = ratio_rows()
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
    rows.extend(_long_rows(_long_run()))
    return rows


def _long_rows(got: dict) -> list[dict]:
    what = f"slam {got['steps']}-step synthetic run"
    return [
        row(f"{what}, wall time", got["seconds"], "s",
            note=f"one BLAS thread; {got['features']} map features "
                 f"({LONG_BEACONS} beacons), {got['pairings']} pairings"),
        row(f"{what}, peak memory", got["rss_mb"], "MB", 300.0,
            note="history kept as per-step summaries (keep='summary')"),
        row(f"{what}, checks with NaN/inf", got["nan"], "", 0,
            note=f"state and covariance at every {CHECK_EVERY}th step ({got['checks']})"),
        row(f"{what}, max |C - C^T| at the checks", got["asym"], "", 1e-12,
            note=f"covariance symmetric PSD at every {CHECK_EVERY}th step "
                 "(check_map_covariance, fast=True)"),
        row(f"{what}, final min eigenvalue / max |C|", got["min_eig_rel"], "", -1e-9,
            higher_is_better=True),
    ]


# ------------------------------------------------------------ a long synthetic run
LONG_STEPS = 10_000
LONG_BEACONS = 200
CHECK_EVERY = 100

_LONG_TOML = """
mastersensid = 2
alpha = 0.999
beaconthreshdist = 0.15
minnpoints = 1
Cb = [[4e-4, 0], [0, 4e-4]]

[sensor1]
name = "wheel encoders"
datafile = "long.enc"
label = "E"
isrelative = 1
indexstr = "1,2,3,4"
kl = 0.00001
kr = 0.00001

[sensor2]
name = "beacon scanner"
datafile = "long.bcn"
label = "B"
indexstr = "1,2,3,4:2:end,5:2:end"
extractionfnc = "extractbeacons"
xs = [0, 0, 0]

[robot]
name = "simulated"
class = "robotdd"
b = 0.4
rl = 0.05
rr = 0.05
x = [20, 0, 1.5707963267948966]
C = [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]
"""


def write_long_run(folder: str, steps: int = LONG_STEPS, n_beacons: int = LONG_BEACONS,
                   seed: int = 13, laps: float = 3.0) -> None:
    """Write ``long.toml``, ``long.enc`` and ``long.bcn`` into ``folder``: a robot that
    drives ``laps`` laps of a circle of radius 20 m through a ring of point beacons (at
    least 1 m apart), 4 encoder readings and one beacon scan (range 5 m, ±90°, σ = 2 cm)
    a step.
    """
    from pathlib import Path

    rng = np.random.default_rng(seed)
    radius, b, rw = 20.0, 0.4, 0.05
    beacons: list[np.ndarray] = []
    while len(beacons) < n_beacons:
        a, r = rng.uniform(0, 2 * np.pi), radius + rng.uniform(-3, 3)
        p = np.array([r * np.cos(a), r * np.sin(a)])
        if all(np.hypot(*(p - q)) > 1.0 for q in beacons):
            beacons.append(p)
    B = np.array(beacons)
    ticks = 4
    ds = laps * 2 * np.pi * radius / (steps * ticks)    # 3.8 cm a step for the defaults
    dth = ds / radius
    sl, sr = ds - dth * b / 2, ds + dth * b / 2
    pose = np.array([radius, 0.0, np.pi / 2])
    phi = np.zeros(2)
    t = 0.0
    folder_p = Path(folder)
    with open(folder_p / "long.enc", "w") as fe, open(folder_p / "long.bcn", "w") as fb:
        fe.write("E 0.000 0.000000 0.000000\n")
        for _ in range(steps):
            for _ in range(ticks):
                # the wheels roll sl, sr; the encoders count them with the noise the
                # setup's kl = kr = 1e-5 models (variance kl |s| per reading)
                phi[0] += (sl + np.sqrt(1e-5 * abs(sl)) * rng.standard_normal()) / rw
                phi[1] += (sr + np.sqrt(1e-5 * abs(sr)) * rng.standard_normal()) / rw
                d, dt = (sl + sr) / 2, (sr - sl) / b
                pose[0] += d * np.cos(pose[2] + dt / 2)
                pose[1] += d * np.sin(pose[2] + dt / 2)
                pose[2] += dt
                t += 0.05
                fe.write(f"E {t:.3f} {phi[0]:.6f} {phi[1]:.6f}\n")
            c, s = np.cos(pose[2]), np.sin(pose[2])
            rel = (B - pose[:2]) @ np.array([[c, -s], [s, c]])   # robot frame
            seen = rel[(np.hypot(*rel.T) < 5.0) & (rel[:, 0] > 0)]
            seen = seen[np.argsort(np.arctan2(seen[:, 1], seen[:, 0]))]
            seen = seen + 0.02 * rng.standard_normal(seen.shape)
            fb.write(f"B {t:.3f} {len(seen)}" + "".join(f" {x:.4f} {y:.4f}" for x, y in seen)
                     + "\n")
    (folder_p / "long.toml").write_text(_LONG_TOML)


_LONG_CHILD = """
import json, sys, time
import numpy as np
from navbook.io import read_setup
from navbook.slam import check_map_covariance, run_slam
folder, every = sys.argv[1], int(sys.argv[2])
exp = read_setup(folder + "/long.toml")
worst = {"asym": 0.0, "checks": 0, "nan": 0}
def on_step(res, m):
    if res.k % every == 0:
        C = m.C
        worst["nan"] += int(not (np.isfinite(C).all() and np.isfinite(m.x).all()))
        worst["asym"] = max(worst["asym"], float(np.abs(C - C.T).max()))
        check_map_covariance(m, res.k, fast=True)      # raises when not symmetric PSD
        worst["checks"] += 1
t0 = time.perf_counter()
res = run_slam(exp, on_step=on_step)
secs = time.perf_counter() - t0
C = res.map.C
lam = float(np.linalg.eigvalsh(C).min())
hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:")]
print(json.dumps({"seconds": secs, "steps": res.n_steps, "features": len(res.map),
                  "pairings": res.n_pairings, "rss_mb": int(hwm[0].split()[1]) / 1024,
                  "min_eig_rel": lam / float(np.abs(C).max()), **worst}))
"""


def _long_run(steps: int = LONG_STEPS, n_beacons: int = LONG_BEACONS) -> dict:
    import tempfile

    with tempfile.TemporaryDirectory(prefix="navbook-bench-") as folder:
        write_long_run(folder, steps, n_beacons)
        # one BLAS thread: on a shared machine, OpenBLAS's spinning threads make the
        # many small (p, n) products of this run several times slower, and noisy
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   MKL_NUM_THREADS="1")
        out = subprocess.run([sys.executable, "-c", _LONG_CHILD, folder, str(CHECK_EVERY)],
                             check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])
