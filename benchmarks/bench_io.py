"""Data import speed and memory.

Speed: reading every step of the experiments (target: sjursflat < 0.5 s).
Memory (issue 13.8): peak memory of reading a large data file, in a child process, above
the child's baseline (Python, numpy, navbook.io imported), as a multiple of the file's
size (target <= 3x), and the time it takes (target: not slower than before). The files
are generated here: a 46 MB encoder file (1.12 million lines like sjursflat.enc's) read
as the master sensor, and a 46 MB scan file (lines of 361 points like sjursflat.scn's);
every step is read and its Reading objects built, as ``navbook import --json`` does.
Before the change (the parser of commit a6d5805, which kept every line and token as a
Python object), measured on this machine in the same session: encoder file 14.9x its
size (680 MB above the baseline) in 13.8 s, scan file 16.8x (775 MB) in 4.4 s -- the
issue's 27x counts the whole RSS. The machine is shared, so times vary by 2x between
runs; the rows give the best time (and the highest peak) of two runs.

Issue 22.8: a 44 MB scan file of one-digit tokens (the most numbers a file of its size
can hold, 4 bytes of float64 per byte of file), ``navbook import --steps 1``: peak
memory above the baseline against the numbers kept (8 bytes each) plus one file size
(target <= 1). Before (commit b0541c7, which held the whole file and concatenated the
chunks' numbers): 360 MB above the baseline, 176 MB of numbers, ratio 1.66.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

from benchmarks import row, timeit

#: Measured at commit a6d5805 (before issue 13.8) on this benchmark's files, best of two
#: runs: (peak memory above the baseline / file size, seconds to read every step).
BEFORE = {"enc": (14.9, 13.8), "scn": (16.8, 4.4)}

_CHILD = r"""
import json, os, resource, sys, time
import numpy as np
from navbook.io import Experiment, iter_steps

def rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0

kind, path = sys.argv[1], sys.argv[2]
if kind == "enc":
    fields = {"sensor1": {"datafile": path, "label": "E", "indexstr": "1,2,4,3",
                          "isrelative": 1}, "mastersensid": 1}
else:
    fields = {"sensor1": {"datafile": path, "label": "S",
                          "indexstr": "1,2,3,4:2:end,5:2:end"}, "mastersensid": 1}
exp = Experiment.from_dict(fields)
base = rss()
t0 = time.perf_counter()
n = 0
for step in iter_steps(exp):
    step.sensors[1]  # build the Reading objects, as `navbook import --json` does
    n += 1
t = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"steps": n, "seconds": t, "peak": peak, "base": base}))
"""


_DIGITS_CHILD = r"""
import json, sys
from navbook.io import Experiment, iter_steps

def status(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) * 1024
    return 0

exp = Experiment.from_dict({"sensor1": {"datafile": sys.argv[1], "label": "S",
                            "indexstr": "1,2,3,4:2:end,5:2:end"}, "mastersensid": 1})
base = status("VmRSS:")
it = iter_steps(exp, steps=1)
for step in it:
    step.sensors[1]
d = it.data[1]
kept = sum(a.nbytes for a in (d.values, d.times, d.phys, d.ntok, d.offsets) if a is not None)
print(json.dumps({"peak": status("VmHWM:"), "base": base, "kept": kept}))
"""


def digits_rows() -> list[dict]:
    """Issue 22.8: peak memory of the first step of a 44 MB file of one-digit tokens."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "digits.scn"
        body = " ".join(str(i % 10) for i in range(722))
        with open(path, "w") as f:
            k = 0
            while f.tell() < 44_000_000:
                f.write(f"S {1000 + k} 361 {body}\n")
                k += 1
        size = path.stat().st_size
        try:
            out = subprocess.run([sys.executable, "-c", _DIGITS_CHILD, str(path)], check=True,
                                 capture_output=True, text=True, timeout=600)
            got = json.loads(out.stdout.strip().splitlines()[-1])
        except Exception as e:  # report, do not fail the table
            return [row("io: 44 MB file of one-digit tokens, --steps 1", float("nan"), "",
                        1.0, note=f"{type(e).__name__}: {str(e)[:60]}")]
    over = got["peak"] - got["base"]
    return [row(f"io: {size / 1e6:.0f} MB file of one-digit tokens, first step: peak above "
                "baseline / (numbers kept + file size)", over / (got["kept"] + size), "",
                1.0, note=f"{over / 1e6:.0f} MB above baseline, {got['kept'] / 1e6:.0f} MB of "
                "numbers; before: 360 MB (1.66)")]


def _make_files(folder: Path) -> dict[str, Path]:
    """A 46 MB encoder file and a scan file of about the same size."""
    import numpy as np

    rng = np.random.default_rng(1)
    enc = folder / "big.enc"
    n = 1_120_000
    t = 231005 + 5 * np.arange(n)
    wl = np.cumsum(rng.normal(0.02, 0.01, n))
    wr = np.cumsum(rng.normal(0.02, 0.01, n))
    with open(enc, "w") as f:
        for i in range(0, n, 100_000):
            sl = slice(i, i + 100_000)
            f.write("".join(f"E {a}   {b:.7f}   {c:.7f}\n"
                            for a, b, c in zip(t[sl].tolist(), wl[sl].tolist(),
                                               wr[sl].tolist(), strict=True)))
    scn = folder / "big.scn"
    pts = rng.normal(0, 4, (64, 722))
    rows = [" ".join(f"{v:8.4f}" for v in p) for p in pts]
    with open(scn, "w") as f:
        k = 0
        while f.tell() < 46_000_000:
            f.write(f"S {231447 + 200 * k} 361 {rows[k % 64]}\n")
            k += 1
    return {"enc": enc, "scn": scn}


def _measure(kind: str, path: Path, env: dict | None = None) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, kind, str(path)], check=True,
                         capture_output=True, text=True, timeout=600, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def memory_rows() -> list[dict]:
    """Peak memory (above the child's baseline) and time of reading a 46 MB file."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = _make_files(Path(tmp))
        for kind, path in files.items():
            size = path.stat().st_size
            try:  # best time and highest peak of two runs (the machine is shared)
                runs = [_measure(kind, path) for _ in range(2)]
                got = dict(runs[0], seconds=min(r["seconds"] for r in runs),
                           peak=max(r["peak"] for r in runs))
            except Exception as e:  # report, do not fail the table
                rows.append(row(f"io: read a {size / 1e6:.0f} MB .{kind} file", float("nan"),
                                "x size", 3.0, note=f"{type(e).__name__}: {str(e)[:60]}"))
                continue
            ratio = (got["peak"] - got["base"]) / size
            before_ratio, before_s = BEFORE[kind]
            rows.append(row(
                f"io: peak memory reading a {size / 1e6:.0f} MB .{kind} file (all steps, "
                "Readings built)", ratio, "x size", 3.0,
                note=f"{(got['peak'] - got['base']) / 1e6:.0f} MB above the {got['base'] / 1e6:.0f}"
                f" MB baseline; before: {before_ratio}x"))
            rows.append(row(
                f"io: time reading the {size / 1e6:.0f} MB .{kind} file", got["seconds"], "s",
                before_s, note=f"{got['steps']} steps; before: {before_s} s (target: not slower)"))
    return rows


def _read_all(name: str) -> int:
    from navbook import datasets
    from navbook.io import iter_steps

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exp = datasets.load(name, verify=False)
    n = 0
    for step in iter_steps(exp):
        for sid in exp.sensors:
            step.sensors[sid]  # build every Reading object
        n += 1
    return n


def run() -> list[dict]:
    from navbook import datasets

    rows = []
    if os.environ.get("NAVBOOK_BENCH_NO_MEMORY") != "1":
        rows.extend(digits_rows())
        rows.extend(memory_rows())
    try:
        datasets.data_root()
    except Exception as e:
        return rows + [row("io: datasets not found", float("nan"), "s", None,
                           note=str(e)[:80])]
    for name, target in (("sjursflat-beacons", 0.5), ("sjursflat-lines", 0.5),
                         ("bakery1", None), ("bakery3", None)):
        try:
            n = _read_all(name)
        except Exception as e:  # a missing dataset is reported, not fatal
            rows.append(row(f"io: read all steps of {name}", float("nan"), "s", target,
                            note=f"{type(e).__name__}: {str(e)[:60]}"))
            continue
        t = timeit(lambda name=name: _read_all(name), repeat=3)
        rows.append(row(f"io: read all steps of {name} (setup + parse + Readings)", t, "s",
                        target, note=f"{n} steps, best of 3, {os.cpu_count()} cores"))
    # the fast path the SLAM loop can use for encoders: no Reading objects at all
    def fast() -> None:
        from navbook.io import iter_steps

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            exp = datasets.load("sjursflat-lines", verify=False)
        for step in iter_steps(exp):
            step.array(1)

    try:
        t = timeit(fast, repeat=3)
        rows.append(row("io: sjursflat-lines steps, encoders via step.array (no Readings)", t,
                        "s", 0.5, note="best of 3"))
    except Exception as e:  # pragma: no cover - data missing
        rows.append(row("io: step.array fast path", float("nan"), "s", 0.5, note=str(e)[:60]))
    return rows
