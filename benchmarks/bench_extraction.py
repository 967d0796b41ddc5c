"""Extraction speed: time per scan over every scan of an experiment.

Lines on every scan of sjursflat-lines (non-cyclic, 361 points), bakery1 and bakery3
(cyclic, ~360 points), beacons on every beacon reading of sjursflat-beacons. The readings
are imported once; only the extractor call is timed, each scan ``repeat`` times (best
kept), and the table reports the median and the 90th percentile over scans.

Two clocks: CPU time of this process (``time.process_time``; the target applies to it,
since other jobs on a shared machine make wall time noisy) and wall time
(``time.perf_counter``). Targets: line extraction median <= 1.5 ms CPU per scan (the
budget that lets the four compatibility SLAM runs of ``bench_slam`` fit in 2 s; it was
5 ms before), beacons none.
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np

from benchmarks import row

CASES = (
    ("sjursflat-lines", 2, 1.5e-3),
    ("bakery1", 2, 1.5e-3),
    ("bakery3", 2, 1.5e-3),
    ("sjursflat-beacons", 3, None),
)


def _scans(name: str, sid: int):
    from navbook import datasets
    from navbook.io import iter_steps

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp = datasets.load(name, verify=False)
    return exp, [step.sensors.get(sid, []) for step in iter_steps(exp)]


def per_scan_times(name: str, sid: int, repeat: int = 3
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Best-of-``repeat`` CPU and wall extraction time of every scan (s), and the number
    of features."""
    from navbook.extraction import get_extractor

    exp, scans = _scans(name, sid)
    sensor = exp.sensors[sid]
    fn = get_extractor(sensor.extractionfnc)
    fn(scans[len(scans) // 2], sensor, exp.params)  # warm-up (caches, first calls)
    cpu = np.empty(len(scans))
    wall = np.empty(len(scans))
    nfeat = 0
    for k, readings in enumerate(scans):
        best_c = best_w = np.inf
        for _ in range(repeat):
            c0, t0 = time.process_time(), time.perf_counter()
            feats = fn(readings, sensor, exp.params)
            best_w = min(best_w, time.perf_counter() - t0)
            best_c = min(best_c, time.process_time() - c0)
        cpu[k], wall[k] = best_c, best_w
        nfeat += len(feats)
    return cpu, wall, nfeat


def run() -> list[dict]:
    from navbook import datasets

    try:
        datasets.data_root()
    except Exception as e:
        return [row("extraction: datasets not found", float("nan"), "ms", None,
                    note=str(e)[:80])]
    rows = []
    for name, sid, target in CASES:
        try:
            cpu, wall, nfeat = per_scan_times(name, sid)
        except Exception as e:  # a missing dataset is reported, not fatal
            rows.append(row(f"extraction: {name} per scan", float("nan"), "ms", None,
                            note=f"{type(e).__name__}: {str(e)[:60]}"))
            continue
        tgt = None if target is None else target * 1e3
        rows.append(row(f"extraction: {name}, median CPU per scan",
                        float(np.median(cpu)) * 1e3, "ms", tgt,
                        note=f"{cpu.size} scans, {nfeat} features, best of 3 per scan; "
                        f"wall {np.median(wall) * 1e3:.2f} ms, {os.cpu_count()} cores"))
        rows.append(row(f"extraction: {name}, 90th percentile CPU per scan",
                        float(np.percentile(cpu, 90)) * 1e3, "ms", None,
                        note=f"max {cpu.max() * 1e3:.2f} ms, total {cpu.sum():.3f} s"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for r in run():
        print(r)
