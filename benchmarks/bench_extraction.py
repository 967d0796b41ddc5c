"""Extraction speed: time per scan over every scan of an experiment (target: median <= 5 ms).

Lines on every scan of bakery1 (cyclic, ~360 points) and sjursflat-lines (non-cyclic, 361
points), beacons on every beacon reading of sjursflat-beacons. The readings are imported
once; only the extractor call is timed, each scan ``repeat`` times (best kept), and the
table reports the median and the 90th percentile over scans.
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np

from benchmarks import row

CASES = (
    ("sjursflat-lines", 2, 5e-3),
    ("bakery1", 2, 5e-3),
    ("sjursflat-beacons", 3, None),
)


def _scans(name: str, sid: int):
    from navbook import datasets
    from navbook.io import iter_steps

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp = datasets.load(name, verify=False)
    return exp, [step.sensors.get(sid, []) for step in iter_steps(exp)]


def per_scan_times(name: str, sid: int, repeat: int = 3) -> tuple[np.ndarray, int]:
    """Best-of-``repeat`` extraction time of every scan (s) and the number of features."""
    from navbook.extraction import get_extractor

    exp, scans = _scans(name, sid)
    sensor = exp.sensors[sid]
    fn = get_extractor(sensor.extractionfnc)
    times = np.empty(len(scans))
    nfeat = 0
    for k, readings in enumerate(scans):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            feats = fn(readings, sensor, exp.params)
            best = min(best, time.perf_counter() - t0)
        times[k] = best
        nfeat += len(feats)
    return times, nfeat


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
            t, nfeat = per_scan_times(name, sid)
        except Exception as e:  # a missing dataset is reported, not fatal
            rows.append(row(f"extraction: {name} per scan", float("nan"), "ms", None,
                            note=f"{type(e).__name__}: {str(e)[:60]}"))
            continue
        tgt = None if target is None else target * 1e3
        rows.append(row(f"extraction: {name}, median per scan", float(np.median(t)) * 1e3,
                        "ms", tgt, note=f"{t.size} scans, {nfeat} features, best of 3 per "
                        f"scan, {os.cpu_count()} cores"))
        rows.append(row(f"extraction: {name}, 90th percentile per scan",
                        float(np.percentile(t, 90)) * 1e3, "ms", None,
                        note=f"max {t.max() * 1e3:.2f} ms, total {t.sum():.3f} s"))
    return rows


if __name__ == "__main__":  # pragma: no cover
    for r in run():
        print(r)
