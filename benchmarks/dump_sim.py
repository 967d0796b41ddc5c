"""Dump simulated runs of the built-in worlds and compare them byte for byte (issue 28).

Usage::

    python -m benchmarks.dump_sim dump DIR       # write DIR/<world>-<seed>.npz
    python -m benchmarks.dump_sim compare DIR    # simulate again, compare with DIR

Per world and seed: every array of :func:`navbook.sim.simulate` (encoders, truth, each
scan and beacon reading and their labels) and the SHA-256 of every file
:func:`navbook.sim.write_experiment` writes. What speed work on the simulator must keep
bit for bit. Not a benchmark row: ``python -m benchmarks`` skips it.
"""

from __future__ import annotations

import hashlib
import sys
import tempfile
from pathlib import Path

import numpy as np

WORLDS = ("beacons", "corridor")
SEEDS = (0, 1, 5, 13)
STEPS = 400


def collect(world_name: str, seed: int) -> dict[str, np.ndarray]:
    from navbook import sim

    run = sim.simulate(sim.shipped_world(world_name), steps=STEPS, seed=seed)
    out = {"enc": run.enc, "truth": run.truth}
    for name in ("scans", "scan_labels", "beacon_hits", "beacon_labels"):
        for k, a in enumerate(getattr(run, name)):
            out[f"{name}{k:04d}"] = np.asarray(a)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "run"
        sim.write_experiment(run, folder, "run")
        for p in sorted(folder.iterdir()):
            digest = hashlib.sha256(p.read_bytes()).digest()
            out["file_" + p.name] = np.frombuffer(digest, dtype=np.uint8)
    return out


def main(argv: list[str]) -> int:
    what, folder = argv[0], Path(argv[1])
    folder.mkdir(parents=True, exist_ok=True)
    failed = False
    for w in WORLDS:
        for seed in SEEDS:
            got = collect(w, seed)
            f = folder / f"{w}-{seed}.npz"
            if what == "dump":
                np.savez(f, **got)
                print(f"{w} seed {seed}: {len(got)} arrays written")
                continue
            with np.load(f) as z:
                ref = {k: z[k] for k in z.files}
            bad = sorted(set(ref) ^ set(got))
            bad += [k for k in sorted(set(ref) & set(got))
                    if ref[k].dtype != got[k].dtype or ref[k].shape != got[k].shape
                    or ref[k].tobytes() != got[k].tobytes()]
            print(f"{w} seed {seed}: {'OK' if not bad else 'DIFFERS'} ({len(got)} arrays)")
            for k in bad[:10]:
                print("   ", k)
            failed |= bool(bad)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
