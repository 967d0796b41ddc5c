"""Data import speed: reading every step of the experiments (target: sjursflat < 0.5 s)."""

from __future__ import annotations

import os
import warnings

from benchmarks import row, timeit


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

    try:
        datasets.data_root()
    except Exception as e:
        return [row("io: datasets not found", float("nan"), "s", None, note=str(e)[:80])]
    rows = []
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
