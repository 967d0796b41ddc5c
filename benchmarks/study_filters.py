"""The measured comparison of EKF, UKF and Monte Carlo localization (issue 24).

Not a ``bench_*`` module (``make benchmarks`` does not run it: it takes minutes). Run
``python -m benchmarks.study_filters [--seeds 20] [--part sim,global,kidnap,real]``; it
prints one table per part:

- ``sim``: on ``--seeds`` simulated runs of a world (default the beacon room, 100 steps),
  per filter: position and heading RMSE against ``truth.csv``, ANEES (the NEES averaged
  over the runs, then over the steps) with its 95 % bounds, the fraction of steps whose
  run-averaged NEES lies inside the per-step 95 % bounds for that many runs, seconds per
  run;
- ``global``: global localization from a uniform prior (1000 particles) on the
  symmetric beacon room (8 beacons, 180° symmetric: half the runs should pick the mirror
  pose) and on the same room with a ninth beacon that breaks the symmetry: the success
  rate (position error < 0.1 m over the last 10 steps) and the steps to converge (the
  first step from which the error stays < 0.1 m);
- ``kidnap``: on the asymmetric room the belief is carried 2 m and 1 rad away at step
  30; augmented MCL's steps to recover (error < 0.1 m from then on), and the same for
  plain MCL (no injection);
- ``real``: on the real datasets the SLAM map of the run (``run_slam``) is the known map;
  each filter localizes against it and is compared with SLAM's own poses: mean and
  largest position difference, heading difference, and the median ratio of the filter's
  σ to SLAM's (x, y, θ). ``pf-augmented`` is MCL with injection (augmented MCL's random
  particles can win on a real run that sees two or three features at a time).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import navbook.mcl  # noqa: F401 - registers "pf"
import navbook.ukf  # noqa: F401 - registers "ukf"
from navbook import sim
from navbook.consistency import chi2_bounds, nees
from navbook.geometry import diffangleunwrap
from navbook.io import iter_steps, read_setup
from navbook.localization import localization_map, run_localization
from navbook.map import StochasticMap
from navbook.mcl import _factory
from navbook.robots import Compat, get_robot_class

FILTERS = (("ekf", None), ("ukf", None), ("pf", {"particles": 1000}))


def asymmetric_world() -> sim.World:
    w = sim.beacon_world()
    return sim.World(w.walls, np.vstack([w.beacons, [[2.0, 4.5]]]), w.path, w.start,
                     "beacons9")


def _errors(X, T):
    return np.hypot(*(X[:, :2] - T[:, :2]).T), np.abs(diffangleunwrap(X[:, 2], T[:, 2]))


def part_sim(seeds, folder: Path, world: str = "beacons", steps: int = 100,
             filters=FILTERS) -> None:
    runs = []
    for s in seeds:
        run = sim.simulate(sim.shipped_world(world), steps=steps, seed=1000 + s)
        setup = sim.write_experiment(run, folder / f"{world}{s}", f"sim{world}")
        runs.append((setup, sim.read_truth(setup.parent / "truth.csv")[:, 2:]))
    print(f"\n## {len(seeds)} simulated runs of '{world}', {steps} steps each\n")
    print("| filter | RMSE position [m] | RMSE heading [rad] | ANEES | 95 % bounds of ANEES "
          "| steps inside bounds | s per run |")
    print("|---|---|---|---|---|---|---|")
    for label, opts in filters:
        name = label.split("-")[0]
        E, P, H, secs = [], [], [], []
        for i, (setup, T) in enumerate(runs):
            t0 = time.perf_counter()
            res = run_localization(setup, setup.parent / "world.json", filter=name,
                                   options=opts, rng=np.random.default_rng(i))
            secs.append(time.perf_counter() - t0)
            X, C = res.poses(), res.covariances()
            E.append(nees(X, C, T))
            p, h = _errors(X, T)
            P.append(p)
            H.append(h)
        E = np.array(E)                        # (runs, steps)
        per_step = E.mean(axis=0)
        lo, hi = chi2_bounds(3, runs=len(seeds))
        mlo, mhi = chi2_bounds(3, runs=E.size)
        inside = np.mean((per_step >= lo) & (per_step <= hi))
        print(f"| {label} | {np.sqrt(np.mean(np.square(P))):.4f} | "
              f"{np.sqrt(np.mean(np.square(H))):.5f} | {E.mean():.3f} | {mlo:.3f}..{mhi:.3f} | "
              f"{100 * inside:.1f} % | {np.mean(secs):.2f} |")


def _pf_run(setup, options, rng, kidnap_at=None, shift=(2.0, -1.0, 1.0)):
    exp = read_setup(setup)
    lm = localization_map(StochasticMap.load(setup.parent / "world.json"),
                          get_robot_class(exp.robot.cls).from_settings(exp.robot))
    step = _factory(exp, lm, compat=Compat(), rng=rng, **options)
    out = []
    for s in iter_steps(exp):
        if s.k == kidnap_at:
            step.particles.X = step.particles.X + np.asarray(shift)
        out.append(step(lm, exp, s).updated[0])
    return np.array(out)


def _converged(err, tol=0.1, after=0):
    bad = np.flatnonzero(err[after:] >= tol)
    if len(bad) == 0:
        return after + 1                       # 1-based step from which it stays good
    return None if bad[-1] == len(err) - after - 1 else after + int(bad[-1]) + 2


def part_global(seeds, folder: Path, steps: int = 40) -> None:
    print(f"\n## Global localization, 1000 particles, {len(seeds)} seeds, {steps} steps\n")
    print("| world | success (error < 0.1 m at the end) | mirror pose | steps to converge "
          "(median, max) | s per run |")
    print("|---|---|---|---|---|")
    for world in (sim.beacon_world(), asymmetric_world()):
        ok, mirror, conv, secs = 0, 0, [], []
        for s in seeds:
            run = sim.simulate(world, steps=steps, seed=2000 + s)
            setup = sim.write_experiment(run, folder / f"g{world.name}{s}", "simg")
            T = sim.read_truth(setup.parent / "truth.csv")[:, 2:]
            t0 = time.perf_counter()
            X = _pf_run(setup, {"particles": 1000, "global_localization": True},
                        np.random.default_rng(s))
            secs.append(time.perf_counter() - t0)
            err, _ = _errors(X, T)
            if np.all(err[-10:] < 0.1):
                ok += 1
                c = _converged(err)
                conv.append(c if c is not None else steps)
            mirrored = T.copy()
            mirrored[:, :2] = np.array([8.0, 6.0]) - T[:, :2]
            if np.all(_errors(X, mirrored)[0][-10:] < 0.1):
                mirror += 1
        cs = f"{int(np.median(conv))}, {max(conv)}" if conv else "-"
        print(f"| {world.name} | {ok}/{len(seeds)} | {mirror}/{len(seeds)} | {cs} | "
              f"{np.mean(secs):.1f} |")


def part_kidnap(seeds, folder: Path, steps: int = 90, at: int = 30) -> None:
    print(f"\n## Kidnapped robot (moved 2.2 m and 1 rad at step {at}), asymmetric room, "
          f"{len(seeds)} seeds\n")
    print("| filter | recovered | steps to recover (median, max) |")
    print("|---|---|---|")
    for label, opts in (("augmented MCL", {"particles": 1000, "augmented": True}),
                        ("plain MCL", {"particles": 1000, "augmented": False})):
        rec = []
        for s in seeds:
            run = sim.simulate(asymmetric_world(), steps=steps, seed=3000 + s)
            setup = sim.write_experiment(run, folder / f"k{s}{label[0]}", "simk")
            T = sim.read_truth(setup.parent / "truth.csv")[:, 2:]
            X = _pf_run(setup, opts, np.random.default_rng(s), kidnap_at=at)
            err, _ = _errors(X, T)
            c = _converged(err, after=at)
            if c is not None:
                rec.append(c - at)
        cs = f"{int(np.median(rec))}, {max(rec)}" if rec else "-"
        print(f"| {label} | {len(rec)}/{len(seeds)} | {cs} |")


REAL_FILTERS = (*FILTERS, ("pf-augmented", {"particles": 1000, "augmented": True}))


def part_real(folder: Path, names=("sjursflat-beacons", "sjursflat-lines", "bakery1",
                                   "bakery3"), filters=REAL_FILTERS) -> None:
    from navbook.slam import run_slam

    print("\n## Real datasets: each filter against the SLAM map of the same run\n")
    print("| dataset | filter | mean / max position difference to SLAM [m] | max heading "
          "difference [rad] | median σ ratio filter/SLAM (x, y, θ) | pairings | s |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        try:
            slam = run_slam(name)
        except Exception as e:  # a dataset that is absent: say so and go on
            print(f"| {name} | - | not run: {type(e).__name__}: {str(e)[:60]} | | | | |")
            continue
        mp = folder / f"{name}.json"
        slam.map.save(mp)
        Xs = np.array([h.updated[0] for h in slam.history])
        Cs = np.array([h.updated[1] for h in slam.history])
        for fname, opts in filters:
            t0 = time.perf_counter()
            try:
                res = run_localization(name, mp, filter=fname.split("-")[0], options=opts,
                                       rng=np.random.default_rng(0))
            except Exception as e:
                print(f"| {name} | {fname} | failed: {type(e).__name__}: {str(e)[:60]} "
                      "| | | | |")
                continue
            X, C = res.poses(), res.covariances()
            n = min(len(X), len(Xs))
            dp, dh = _errors(X[:n], Xs[:n])
            r = np.sqrt(np.diagonal(C[:n], axis1=1, axis2=2)
                        / np.maximum(np.diagonal(Cs[:n], axis1=1, axis2=2), 1e-30))
            med = np.median(r, axis=0)
            print(f"| {name} | {fname} | {dp.mean():.4f} / {dp.max():.4f} | {dh.max():.4f} | "
                  f"{med[0]:.2f}, {med[1]:.2f}, {med[2]:.2f} | {res.n_pairings} | "
                  f"{time.perf_counter() - t0:.1f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--part", default="sim,global,kidnap,real")
    ap.add_argument("--world", default="beacons")
    ap.add_argument("--datasets", default="sjursflat-beacons,sjursflat-lines,bakery1,bakery3")
    ap.add_argument("--filters", default="ekf,ukf,pf,pf-augmented")
    args = ap.parse_args(argv)
    seeds = list(range(args.seeds))
    parts = set(args.part.split(","))
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        want = args.filters.split(",")
        if "sim" in parts:
            part_sim(seeds, folder, args.world,
                     filters=tuple(f for f in REAL_FILTERS if f[0] in want))
        if "global" in parts:
            part_global(seeds, folder)
        if "kidnap" in parts:
            part_kidnap(seeds[: max(1, len(seeds) // 2)], folder)
        if "real" in parts:
            part_real(folder, tuple(args.datasets.split(",")),
                      tuple(f for f in REAL_FILTERS if f[0] in want))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
