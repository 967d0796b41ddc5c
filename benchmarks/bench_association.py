"""Data association: JCBB's time on a step with many candidates, and the pairing
precision and recall of NNSF and JCBB against the simulator's labels.

Rows:

- one JCBB step (:func:`navbook.association.match_jcbb`) with 16 point observations of
  a cluttered patch of 40 map features (several candidates per observation), with the
  default node budget: the time (target < 2 s) and the nodes it visited;
- precision (correct pairings / pairings) and recall (correct pairings / observations
  of a world feature that the map already holds) of NNSF and JCBB over ``SEEDS``
  simulated beacons runs of ``STEPS`` steps (env ``NAVBOOK_BENCH_SEEDS``,
  ``NAVBOOK_BENCH_STEPS``; defaults 20 and 150). A pairing is correct when the map
  feature was created from an observation of the same world feature
  (:meth:`navbook.sim.KnownAssociation.world_feature`).

``python -m benchmarks.bench_association`` prints the same rows. Measured (20 seeds x
100 steps): precision 1.000 for both; recall 0.966 (NNSF) and 0.998 (JCBB). The JCBB step
took 0.40 s on a loaded machine (19 nodes; 16 pairings where NNSF makes 3).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import row
from navbook import sim
from navbook.association import DEFAULT_MAX_NODES, jcbb, match_jcbb
from navbook.features import PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import match_nnsf, predict_measurements, run_slam


def _cluttered_step(rng: np.random.Generator):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0.0], np.diag([0.02, 0.02, 0.002])))
    P = rng.uniform([1, -3], [7, 3], size=(40, 2))
    m.add_many([PointFeature(None, p, 0.01 * np.eye(2)) for p in P])
    pred = predict_measurements(m)
    obs = []
    for j in rng.permutation(40)[:16]:
        z = pred.feature(j).z + 0.05 * rng.standard_normal(2)
        obs.append(PointFeature(None, z, 0.0025 * np.eye(2)))
    return m, pred, obs


def pairing_scores(setup: Path, associate: str | None, manage: bool = False
                   ) -> tuple[int, int, int]:
    """``(correct, pairings, pairable)`` of one run (see the module docstring)."""
    labels = sim.KnownAssociation(setup)
    identity: dict[int, int | None] = {}
    counts = [0, 0, 0]

    def on_step(res, m) -> None:
        wf = [labels.world_feature(res.k, o) for o in res.observations]
        held = {v for fid, v in identity.items() if fid in m and v is not None}
        paired = set()
        for p in res.pairings:
            counts[1] += 1
            paired.add(p.observation)
            if wf[p.observation] is not None and identity.get(p.feature_id) == wf[p.observation]:
                counts[0] += 1
        counts[2] += sum(1 for i, w in enumerate(wf) if w is not None and w in held)
        for i, fid in zip(res.matching.new, res.new_ids, strict=True):
            identity[fid] = wf[i]

    run_slam(setup, associate=associate, manage=manage, on_step=on_step)
    return counts[0], counts[1], counts[2]


def precision_recall(seeds: int, steps: int, world: str = "beacons"
                     ) -> dict[str, tuple[float, float]]:
    out: dict[str, list[int]] = {"nnsf": [0, 0, 0], "jcbb": [0, 0, 0]}
    with tempfile.TemporaryDirectory() as d:
        for seed in range(seeds):
            run_ = sim.simulate(sim.shipped_world(world), steps=steps, seed=seed)
            setup = sim.write_experiment(run_, Path(d) / f"s{seed}", "simb")
            for name in out:
                c = pairing_scores(setup, None if name == "nnsf" else name)
                out[name] = [a + b for a, b in zip(out[name], c, strict=True)]
    return {k: (v[0] / max(v[1], 1), v[0] / max(v[2], 1)) for k, v in out.items()}


def run() -> list[dict]:
    rng = np.random.default_rng(11)
    m, pred, obs = _cluttered_step(rng)
    nn = match_nnsf(pred, obs, 0.999)
    t0 = time.perf_counter()
    match_jcbb(m, pred, obs, None, 0.999)
    t = time.perf_counter() - t0
    res = jcbb(m, pred, obs, nn.candidates, 0.999)
    out = [row("JCBB step, 16 observations x 40 features", t, "s", 2.0,
               f"{int(nn.candidates.sum())} candidate pairs; {res.nodes} nodes "
               f"(budget {DEFAULT_MAX_NODES}); {len(res.pairs)} paired; NNSF pairs "
               f"{len(nn.pairings)}")]
    seeds = int(os.environ.get("NAVBOOK_BENCH_SEEDS", "20"))
    steps = int(os.environ.get("NAVBOOK_BENCH_STEPS", "150"))
    pr = precision_recall(seeds, steps)
    for name, (p, r) in pr.items():
        out.append(row(f"{name} pairing precision (beacons, {seeds} seeds x {steps} steps)",
                       p, "", 0.99, higher_is_better=True, note="vs simulator labels"))
        out.append(row(f"{name} pairing recall (beacons, {seeds} seeds x {steps} steps)",
                       r, "", None, note="observations of a mapped world feature"))
    return out


if __name__ == "__main__":
    for r in run():
        print(r)
