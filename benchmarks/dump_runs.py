"""Dump every array of the four compatibility runs (compat and default mode) and compare.

Usage::

    python -m benchmarks.dump_runs dump DIR      # write DIR/<run>-<mode>.npz
    python -m benchmarks.dump_runs compare DIR   # rerun, compare with DIR: byte for byte
                                                 # in compat mode, <= 1e-12 in default mode

Per step: the map's ``x`` and ``C`` after the step, the robot after prediction and after
the update, every observation (``x``, ``C``, line endpoints), every measurement
prediction (``z``, ``C``, ``H_r``, ``H_m``, ``idx`` per feature class), the NNSF
distances, candidates, pairings, new and ambiguous observations, the innovation; and the
dead reckoning of each experiment (``navbook.robots.dead_reckoning``). What speed work
must keep bit for bit (issue 28). Not a benchmark row: ``python -m benchmarks`` skips it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

RUNS = {"sjursflat-beacons": 280, "sjursflat-lines": 280, "bakery1": 160, "bakery3": 72}


def collect(name: str, steps: int, compat: bool) -> dict[str, np.ndarray]:
    import navbook.slam as slam
    from navbook.robots import dead_reckoning

    out: dict[str, np.ndarray] = {}
    preds: list = []
    orig = slam.predict_measurements

    def spy(m, *a, **kw):
        p = orig(m, *a, **kw)
        preds.append(p)
        return p

    def on_step(res, m):
        k = res.k
        pre = f"s{k:04d}/"
        out[pre + "map_x"] = np.array(m.x)
        out[pre + "map_C"] = np.array(m.C)
        out[pre + "pred_x"], out[pre + "pred_C"] = map(np.array, res.predicted)
        out[pre + "upd_x"], out[pre + "upd_C"] = map(np.array, res.updated)
        out[pre + "time"] = np.array([res.time, res.n_readings])
        for i, f in enumerate(res.observations or []):
            out[pre + f"obs{i}_x"] = np.array(f.x)
            out[pre + f"obs{i}_C"] = np.array(f.C)
            ep = getattr(f, "endpoints", None)
            if ep is not None:
                out[pre + f"obs{i}_ep"] = np.array(ep)
        p = preds[-1] if preds else None
        if p is not None:
            out[pre + "pred_ids"] = np.array(p.ids, dtype=np.int64)
            for cls, g in p.groups.items():
                for a in ("idx", "z", "C", "H_r", "H_m"):
                    out[pre + f"p_{cls.__name__}_{a}"] = np.array(getattr(g, a))
        mt = res.matching
        if mt.distances is not None:
            out[pre + "dist"] = np.array(mt.distances)
            out[pre + "cand"] = np.array(mt.candidates)
        out[pre + "pairs"] = np.array([(q.observation, q.feature, q.feature_id)
                                       for q in mt.pairings], dtype=np.int64).reshape(-1, 3)
        out[pre + "pair_d"] = np.array([q.distance for q in mt.pairings], dtype=float)
        out[pre + "new"] = np.array(mt.new, dtype=np.int64)
        out[pre + "amb"] = np.array(mt.ambiguous, dtype=np.int64)
        out[pre + "new_ids"] = np.array(res.new_ids, dtype=np.int64)
        if res.innovation is not None:
            out[pre + "nu"] = np.array(res.innovation.nu)
            out[pre + "S"] = np.array(res.innovation.S)
        preds.clear()

    slam.predict_measurements = spy
    try:
        r = slam.run_slam(name, steps=steps, compat=compat, on_step=on_step)
    finally:
        slam.predict_measurements = orig
    out["final_x"] = np.array(r.map.x)
    out["final_C"] = np.array(r.map.C)
    from navbook.datasets import load

    exp = load(name)
    for step, robot, path in dead_reckoning(exp, steps=steps, compat=compat):
        out[f"dr{step.k:04d}_x"] = np.array(path.x)
        out[f"dr{step.k:04d}_C"] = np.array(path.C)
        out[f"dr{step.k:04d}_robot"] = np.array(robot.x)
    return out


def compare(a: dict, b: dict, exact: bool) -> list[str]:
    bad = []
    if set(a) != set(b):
        bad.append(f"keys differ: {sorted(set(a) ^ set(b))[:5]}")
    for k in sorted(set(a) & set(b)):
        x, y = a[k], b[k]
        if x.shape != y.shape or x.dtype != y.dtype:
            bad.append(f"{k}: shape/dtype {x.shape} {x.dtype} vs {y.shape} {y.dtype}")
        elif exact:
            if x.tobytes() != y.tobytes():
                bad.append(f"{k}: bytes differ (max {np.nanmax(np.abs(x - y)):.3g})")
        elif x.dtype.kind == "f":
            with np.errstate(invalid="ignore"):
                d = np.abs(x - y)
            d = d[~(np.isinf(x) & (x == y))] if d.size else d
            if d.size and not (np.nanmax(d) <= 1e-12 and (np.isnan(x) == np.isnan(y)).all()):
                bad.append(f"{k}: max diff {np.nanmax(d):.3g}")
        elif not np.array_equal(x, y):
            bad.append(f"{k}: differs")
    return bad


def main(argv: list[str]) -> int:
    what, folder = argv[0], Path(argv[1])
    folder.mkdir(parents=True, exist_ok=True)
    names = argv[2:] or list(RUNS)
    failed = False
    for name in names:
        for compat in (True, False):
            tag = f"{name}-{'compat' if compat else 'default'}"
            got = collect(name, RUNS[name], compat)
            f = folder / f"{tag}.npz"
            if what == "dump":
                np.savez(f, **{k.replace("/", "__"): v for k, v in got.items()})
                print(f"{tag}: {len(got)} arrays written")
            else:
                with np.load(f) as z:
                    ref = {k.replace("__", "/"): z[k] for k in z.files}
                bad = compare(ref, got, exact=compat)
                print(f"{tag}: {'OK' if not bad else 'DIFFERS'} ({len(got)} arrays)")
                for b in bad[:10]:
                    print("   ", b)
                failed |= bool(bad)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
