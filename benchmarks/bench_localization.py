"""Localization filters (navbook.ukf, navbook.mcl) on a beacon map.

Rows:

- one Monte Carlo localization step with 1000 particles on the simulated beacon room (8
  beacons, 4 walls as lines; sampled odometry over ten encoder increments, the likelihood
  of every observation against every map feature of its class from every particle, the
  annealed update, low-variance resampling when due), the observations extracted
  beforehand; target 5 ms. Median over the steps of a converged 60-step run, so the
  step's usual number of annealing stages is included;
- the same step's plain particle filter part alone (sample, weigh, resample once);
- one UKF localization step (for comparison), extraction excluded.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import row
from navbook import sim
from navbook.io import iter_steps, read_setup
from navbook.localization import localization_map, predict_against_map
from navbook.map import StochasticMap
from navbook.mcl import (
    MclSettings,
    initial_particles,
    log_likelihood,
    sample_motion,
    update_particles,
)
from navbook.robots import get_robot_class, odometry_readings
from navbook.slam import match_nnsf, observe
from navbook.stats import normalize_log_weights, systematic_resample
from navbook.ukf import measurement_model, ukf_predict, ukf_update


def _setup(folder: Path):
    run = sim.simulate(sim.shipped_world("beacons"), steps=60, seed=1)
    setup = sim.write_experiment(run, folder / "b", "simb")
    exp = read_setup(setup)
    fixed = StochasticMap.load(setup.parent / "world.json")
    robot = get_robot_class(exp.robot.cls).from_settings(exp.robot)
    steps = [(s, odometry_readings(s, 1), observe(exp, s)) for s in iter_steps(exp)]
    return exp, fixed, robot, steps


def run() -> list[dict]:
    with tempfile.TemporaryDirectory() as d:
        exp, fixed, robot, steps = _setup(Path(d))
    sensor = exp.sensors[1]
    lm = localization_map(fixed, robot)
    settings = MclSettings(particles=1000)
    rng = np.random.default_rng(0)
    ps = initial_particles(lm, robot, settings, rng)
    full, plain = [], []
    for _, readings, local in steps:
        def loglik(X, local=local):
            return log_likelihood(X, local, lm, settings.clutter)

        t0 = time.perf_counter()
        ps.X = sample_motion(ps.X, readings, lm.robot, sensor, rng)
        update_particles(ps, loglik, len(local), settings, rng)
        full.append(time.perf_counter() - t0)
        X = ps.X.copy()
        t0 = time.perf_counter()
        X = sample_motion(X, readings, lm.robot, sensor, rng)
        w, _ = normalize_log_weights(ps.logw + loglik(X))
        X = X[systematic_resample(w, rng)]
        plain.append(time.perf_counter() - t0)
    ukf = []
    r = robot
    for _, readings, local in steps:
        t0 = time.perf_counter()
        r = ukf_predict(r, readings, sensor)
        pred = predict_against_map(lm, r)
        match = match_nnsf(pred, local, exp.params.alpha)
        if match.pairings:
            r, _ = ukf_update(r, measurement_model(lm, pred, local, match.pairings),
                              match.pairings)
        ukf.append(time.perf_counter() - t0)
    ms = 1e3
    return [
        row("MCL step, 1000 particles, beacon map (median)", float(np.median(full[10:])) * ms,
            "ms", 5.0),
        row("MCL plain step (sample, weigh, resample), 1000 particles",
            float(np.median(plain[10:])) * ms, "ms", None),
        row("UKF localization step, beacon map", float(np.median(ukf[10:])) * ms, "ms", None),
    ]
