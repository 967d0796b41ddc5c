"""Fuzz test of the input side (issue 13, Checks): seeded random mutations of the real
setup and data files, each run through the command line's ``main()``.

Every case must end either normally (exit 0) or with a clean error: exit status 2, at
most 4 lines on stderr, each ``navbook: ...``, the last naming a file, no traceback, no
output file left behind, at most 10 s. The cases run in one child process (so that a
hang is cut by an alarm and a crash cannot take pytest down); its peak memory bounds
every case's (<= 1 GB). Mutations that are certain to make the input invalid (a garbage
token in a line a sensor reads, a NUL byte, a statement that is not an assignment, ...)
must be errors. Run by hand: ``python tests/test_fuzz.py DATA_DIR SEED N``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: Cases per run and the seed (a fixed seed: the same cases every run).
N_CASES = 300
SEED = 13
#: Per-case bounds.
MAX_SECONDS = 10.0
MAX_BYTES = 1 << 30

# the real files, truncated so that a case takes milliseconds: (setup, {data file: lines})
SETUPS = {
    "sjursflat/sjursflatlinesetup.m": {"sjursflat.enc": 1500, "sjursflat.scn": 20},
    "sjursflat/sjursflatbeaconsetup.m": {"sjursflat.enc": 1500, "sjursflat.scn": 20,
                                         "sjursflat.bcn": 20},
    "bakery/bakery1setup.m": {"bakery1.cnt": 400, "bakery1.scn": 12},
}

NUMBERS = ["1e300", "-1", "0", "NaN", "Inf", "1e-320", "\u00b2", "\u0663", "'x'",
           "[1 2 3]", "(1:1e6)'*(1:1e6)", "ones(1000)*ones(1000)*ones(1000)", "1e999", "-0",
           "eye(3)", "1/0", "", "6", "1.5", "zeros(1e9)", "1:1e7", "[1;1e300;0]"]
STRINGS = ["", "../../../../etc/passwd", "/proc/self/environ", "/dev/zero", "x" * 5000,
           "1,2,3:9999999,4:2:end,5:2:end", "end", "1,2,3:1e15", "1,\u0662", "E S",
           "extractnothing", "nosuchfile.txt", ".", "1,2,3,4:0.5:end"]
#: Lines that make any setup file invalid wherever they are inserted ...
GARBAGE_LINES = ["system('ls')", "params.a = ;", "%{", "params..x = 1;", "x = 1;",
                 "params.sensor9.datafile = 'a';", "import os", "params.sensor2 = 3;",
                 "params.a = (1:1e6)'*(1:1e6);", "params.b = ones(1000)*ones(1000);",
                 "params.c = \u00b2;"]
#: ... and lines that do unless a later line assigns the field again.
BAD_VALUES = ["params.robot.formtype = 6;", "params.alpha = 1e999;",
              "params.robot.C = 1e300*eye(3);", "params.sensor1.kl = 1e300;",
              "params.sensor2.stdrho = 1e300;", "params.robot.b = 1e-320;",
              "params.robot.x = [1e300;1e300;0];", "params.robot.rl = 1e300;"]
TOKENS = ["-4x", "1e999", "nan", "1e300", "\uff11", "0x10", "1_0", "inf", "--1", "1e",
          "\x00"]


def _numbers_in(text: str) -> list[tuple[int, int]]:
    import re

    return [m.span() for m in re.finditer(r"(?<![\w.])\d+(\.\d+)?(e-?\d+)?(?![\w.])", text)]


def _mutate_setup(rng, text: str) -> tuple[str, str, bool]:
    """A mutated setup text, the mutation's name, and whether it is certainly invalid."""
    import re

    lines = text.split("\n")
    code = [i for i, ln in enumerate(lines) if ln.strip().startswith("params.")]
    kind = rng.choice(["number", "string", "delete", "garbage", "bad_value", "truncate",
                       "bytes", "duplicate", "bom"])
    if kind == "number":
        spans = [s for i in code for s in [(i, sp) for sp in _numbers_in(lines[i])]]
        i, (a, b) = spans[rng.integers(len(spans))]
        lines[i] = lines[i][:a] + rng.choice(NUMBERS) + lines[i][b:]
        return "\n".join(lines), kind, False
    if kind == "string":
        spans = [(i, m.span()) for i in code for m in re.finditer(r"'[^']*'", lines[i])]
        i, (a, b) = spans[rng.integers(len(spans))]
        lines[i] = lines[i][:a] + "'" + rng.choice(STRINGS) + "'" + lines[i][b:]
        return "\n".join(lines), kind, False
    if kind == "delete":
        del lines[code[rng.integers(len(code))]]
        return "\n".join(lines), kind, False
    if kind == "garbage":
        g = GARBAGE_LINES[rng.integers(len(GARBAGE_LINES))]
        lines.insert(int(rng.integers(len(lines) + 1)), g)
        return "\n".join(lines), kind, True  # every garbage line is an error
    if kind == "bad_value":  # appended: no later line overrides it
        lines.append(BAD_VALUES[rng.integers(len(BAD_VALUES))])
        return "\n".join(lines), kind, True
    if kind == "truncate":
        return text[: int(rng.integers(len(text)))], kind, False
    if kind == "bytes":
        b = bytearray(text.encode("utf-8"))
        for _ in range(int(rng.integers(1, 6))):
            b[int(rng.integers(len(b)))] = int(rng.integers(256))
        return b.decode("latin-1"), kind, False
    if kind == "duplicate":
        i = code[rng.integers(len(code))]
        lines.insert(i, lines[i])
        return "\n".join(lines), kind, False
    return "\ufeff" + text, kind, False


def _mutate_data(rng, text: str, label: str) -> tuple[str, str, bool]:
    lines = text.split("\n")
    read = [i for i, ln in enumerate(lines) if ln.split()[:1] == [label]]
    kind = rng.choice(["token", "drop_token", "swap", "truncate", "nul", "unlabel",
                       "garbage", "duplicate"])
    i = read[rng.integers(len(read))]
    toks = lines[i].split()
    if kind == "token":
        j = int(rng.integers(1, len(toks)))
        toks[j] = TOKENS[rng.integers(len(TOKENS))]
        lines[i] = " ".join(toks)
        return "\n".join(lines), kind, True
    if kind == "drop_token":
        del toks[int(rng.integers(1, len(toks)))]
        lines[i] = " ".join(toks)
        return "\n".join(lines), kind, False
    if kind == "swap":
        k = read[rng.integers(len(read))]
        lines[i], lines[k] = lines[k], lines[i]
        return "\n".join(lines), kind, False
    if kind == "truncate":
        return text[: int(rng.integers(len(text)))], kind, False
    if kind == "nul":
        p = int(rng.integers(len(text)))
        return text[:p] + "\x00" + text[p:], kind, True
    if kind == "unlabel":
        lines[i] = " ".join(toks[1:])
        return "\n".join(lines), kind, True
    if kind == "garbage":
        lines.insert(i, f"{label} {rng.choice(TOKENS)} 1 2 3")
        return "\n".join(lines), kind, True
    lines.insert(i, lines[i])
    return "\n".join(lines), kind, False


def _prepare(data_dir: Path, work: Path) -> dict[str, dict]:
    """Truncated copies of the real files in ``work``; returns the setups' facts."""
    out = {}
    for rel, files in SETUPS.items():
        src = data_dir / rel
        for name, n in files.items():
            dst = work / name
            if not dst.exists():
                with open(src.parent / name, "rb") as f:
                    dst.write_bytes(b"".join(f.readline() for _ in range(n)))
        out[Path(rel).name] = {"text": src.read_text(), "files": list(files)}
    return out


def _labels(setup_text: str) -> dict[str, str]:
    """data file -> label, from a setup text."""
    import re

    files = dict(re.findall(r"params\.(sensor\d+)\.datafile\s*=\s*'([^']*)'", setup_text))
    labels = dict(re.findall(r"params\.(sensor\d+)\.label\s*=\s*'([^']*)'", setup_text))
    return {files[s]: labels.get(s, "") for s in files}


def run_cases(data_dir: Path, work: Path, seed: int, n: int) -> list[dict]:
    """Run ``n`` mutated cases in this process; one result dict per case."""
    import contextlib
    import io
    import signal
    import time
    import traceback

    import numpy as np

    from navbook import cli

    setups = _prepare(data_dir, work)
    rng = np.random.default_rng(seed)
    results = []

    def alarm(signum, frame):
        raise TimeoutError("case took too long")

    signal.signal(signal.SIGALRM, alarm)
    for k in range(n):
        name = list(setups)[k % len(setups)]
        facts = setups[name]
        case = work / f"case{k}"
        case.mkdir()
        outdir = case / "out"
        outdir.mkdir()
        text = facts["text"]
        mutated = None
        if rng.random() < 0.5:
            text, kind, certain = _mutate_setup(rng, text)
            mutated = f"c{k}_{name}"
        else:
            files = facts["files"]
            target = files[rng.integers(len(files))]
            label = _labels(text)[target]
            data = (work / target).read_text(encoding="latin-1")
            new, kind, certain = _mutate_data(rng, data, label)
            mutated = f"c{k}_{target}"
            (case / mutated).write_bytes(new.encode("latin-1", "replace"))
            kind = "data:" + kind
            text = text.replace(f"'{target}'", f"'{case / mutated}'")
        for f in facts["files"]:  # the other data files, by absolute path
            text = text.replace(f"'{f}'", f"'{work / f}'")
        setup = case / (f"c{k}_{name}" if not kind.startswith("data:") else f"s{k}_{name}")
        setup.write_bytes(text.encode("utf-8", "surrogateescape") if isinstance(text, str)
                          else text)
        cmd = (["slam", str(setup), "--steps", "3", "--quiet", "--save-map",
                str(outdir / "m.json"), "--history", str(outdir / "h.csv")]
               if k % 3 == 0 else ["import", str(setup), "--json"])
        out, err = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        crash = ""
        signal.alarm(int(MAX_SECONDS) + 1)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = cli.main(cmd)
        except BaseException as e:  # noqa: BLE001 - a crash is what the fuzz looks for
            rc = None
            crash = "".join(traceback.format_exception_only(type(e), e))[-300:]
        finally:
            signal.alarm(0)
        seconds = time.perf_counter() - t0
        left = sorted(p.name for p in outdir.iterdir())
        results.append({
            "case": k, "setup": name, "kind": kind, "certain": certain, "rc": rc,
            "crash": crash, "err": err.getvalue()[:4000], "seconds": seconds,
            "left": left, "mutated": mutated, "cmd": cmd[0],
        })
        for p in outdir.iterdir():
            p.unlink()
    return results


def _problems(r: dict) -> list[str]:
    """What is wrong with one case's outcome (empty: fine)."""
    bad = []
    err = r["err"]
    lines = err.splitlines()
    if r["crash"]:
        bad.append(f"crashed: {r['crash']}")
    if r["seconds"] > MAX_SECONDS:
        bad.append(f"took {r['seconds']:.1f} s")
    if "Traceback" in err or "Warning:" in err:
        bad.append("traceback or raw warning on stderr")
    if r["rc"] == 0:
        if r["certain"]:
            bad.append("a certainly invalid input was accepted")
        return bad
    if r["rc"] != 2:
        bad.append(f"exit status {r['rc']}")
    if r["left"]:
        bad.append(f"left output files {r['left']}")
    if not 1 <= len(lines) <= 4 or not all(ln.startswith("navbook: ") for ln in lines):
        bad.append(f"stderr is not <= 4 navbook lines: {err[:300]!r}")
    elif not lines[-1].startswith("navbook: error: "):
        bad.append(f"no error line: {err[:300]!r}")
    else:
        last = lines[-1]
        if not any(w in last for w in ("setup file", "data file", "/", ".m", "--set")):
            bad.append(f"the error names no file: {last[:200]!r}")
        if len(last) > 600:
            bad.append(f"the error line has {len(last)} characters")
    return bad


@pytest.mark.data
def test_fuzzed_inputs_end_in_a_clean_error_or_a_run(data_dir, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, __file__, str(data_dir), str(SEED), str(N_CASES), str(tmp_path)],
        capture_output=True, text=True, timeout=600, env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    results, peak = got["results"], got["peak_bytes"]
    assert len(results) == N_CASES
    assert peak <= MAX_BYTES, f"peak memory {peak / 1e6:.0f} MB"
    failures = [(r["case"], r["kind"], p) for r in results for p in _problems(r)]
    assert not failures, "\n".join(f"case {c} ({k}): {p}" for c, k, p in failures[:20])
    n_err = sum(r["rc"] == 2 for r in results)
    assert n_err >= N_CASES // 3, f"only {n_err} of {N_CASES} mutations were errors"
    assert sum(r["rc"] == 0 for r in results) >= 10  # and valid ones still run


def _child(argv: list[str]) -> int:
    import resource

    data_dir, seed, n, work = Path(argv[0]), int(argv[1]), int(argv[2]), Path(argv[3])
    if str(data_dir) == "--new":      # the second family: no datasets needed
        results = run_new_cases(work, seed, n)
    else:
        results = run_cases(data_dir, work, seed, n)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    sys.stdout.write(json.dumps({"results": results, "peak_bytes": peak}) + "\n")
    return 0


# ============================================================================ issue 22
# The newer inputs: map JSON (localize --map), world JSON (simulate --world), history and
# truth CSVs (consistency), simulate --set, argv combinations, and the public Python API
# with adversarial arrays. Built on a small simulated run, so no dataset is needed.

#: Cases of the default run (seconds) and of the opt-in long run
#: (``NAVBOOK_FUZZ_CASES=10000 pytest tests/test_fuzz.py -m fuzz_long``).
N_NEW_CASES = 60
NEW_SEED = 22
FAMILIES = ("map", "world", "csv", "set", "argv", "api")

JSON_VALUES = ["1" + "0" * 400, "1e400", "-1e400", "NaN", "Infinity", "-Infinity", '"abc"',
               "null", "true", "[]", "{}", "-1", "0", "1e15", '"' + "x" * 5000 + '"',
               "[" * 100 + "]" * 100, "1e-320", "[1, 2]", '{"a": 1}', "-0", "2", "7"]
CSV_TOKENS = ["1e308", "-1", "nan", "inf", "abc", "", "1e-320", "-0", "0x10", "1_0", "\x00",
              "x" * 5000, "1e400", "0", "1e15", "2.5", "-1e308", "\u0663"]
SET_VALUES = ["1e300", "-1", "0", "nan", "inf", "1e-320", "abc", "", "1e9", "4", "5", "0.5",
              "[1,2,3]", "(1,2)", "1e-7", "100000000", "3", "2", "x" * 3000, "1j", "0.999"]
LONG = "k" * 3000


def _new_inputs(work: Path) -> dict:
    """A 4-step simulated run and its SLAM map, history and world (the files mutated)."""
    import navbook
    from navbook import sim

    run = sim.simulate(sim.shipped_world("beacons"), 4, seed=5)
    setup = sim.write_experiment(run, work / "run")
    res = navbook.run_slam(setup)
    res.map.save(work / "map.json")
    res.write_history_csv(work / "h.csv")
    return {"setup": setup, "map": work / "map.json", "world": setup.parent / "world_input.json",
            "hist": work / "h.csv", "truth": setup.parent / "truth.csv",
            "fields": [f.name for f in __import__("dataclasses").fields(sim.SimConfig)]}


def _mutate_json(rng, text: str) -> tuple[str, str, bool]:
    import re

    kind = rng.choice(["number", "string", "delete", "deep", "truncate", "bytes", "nul",
                       "key", "empty", "value"])
    if kind in ("number", "string", "value"):
        pat = {"number": r"-?\d+(\.\d+)?([eE][-+]?\d+)?", "string": r'"[^"]*"',
               "value": r"(?<=: )[^,\]}\n]+"}[kind]
        spans = [m.span() for m in re.finditer(pat, text)]
        a, b = spans[rng.integers(len(spans))]
        return text[:a] + rng.choice(JSON_VALUES) + text[b:], kind, False
    if kind == "delete":
        d = json.loads(text)
        node = d
        for _ in range(3):                          # a random key at a random depth
            if isinstance(node, dict) and node:
                k = list(node)[rng.integers(len(node))]
                if rng.random() < 0.5 or not isinstance(node[k], (dict, list)) or not node[k]:
                    del node[k]
                    break
                node = node[k]
            elif isinstance(node, list) and node:
                j = int(rng.integers(len(node)))
                if rng.random() < 0.5 or not isinstance(node[j], (dict, list)) or not node[j]:
                    del node[j]
                    break
                node = node[j]
        return json.dumps(d), kind, False
    if kind == "deep":
        return "[" * 100000 + text + "]" * 100000, kind, True
    if kind == "truncate":
        return text[: int(rng.integers(1, len(text) - 2))], kind, True
    if kind == "bytes":
        b = bytearray(text.encode())
        for _ in range(int(rng.integers(1, 6))):
            b[int(rng.integers(len(b)))] = int(rng.integers(256))
        return b.decode("latin-1"), kind, False
    if kind == "nul":
        p = int(rng.integers(len(text)))
        return text[:p] + "\x00" + text[p:], kind, True
    if kind == "key":
        d = json.loads(text)
        d["k" * int(rng.choice([3, 200000]))] = 1
        return json.dumps(d), kind, False
    return "", kind, True


def _mutate_csv(rng, text: str) -> tuple[str, str, bool]:
    lines = text.split("\n")
    body = [i for i in range(1, len(lines)) if lines[i].strip()]
    kind = rng.choice(["cell", "drop", "add", "swap", "duplicate", "header", "truncate",
                       "nul", "bytes", "empty"])
    i = body[rng.integers(len(body))]
    cells = lines[i].split(",")
    if kind == "cell":
        cells[int(rng.integers(len(cells)))] = rng.choice(CSV_TOKENS)
        lines[i] = ",".join(cells)
        return "\n".join(lines), kind, False
    if kind == "drop":
        del cells[int(rng.integers(len(cells)))]
        lines[i] = ",".join(cells)
        return "\n".join(lines), kind, True
    if kind == "add":
        lines[i] = lines[i] + ",1"
        return "\n".join(lines), kind, True
    if kind == "swap":
        j = body[rng.integers(len(body))]
        lines[i], lines[j] = lines[j], lines[i]
        return "\n".join(lines), kind, False
    if kind == "duplicate":
        lines.insert(i, lines[i])
        return "\n".join(lines), kind, True
    if kind == "header":
        lines[0] = lines[0].replace(",", ";", 1)
        return "\n".join(lines), kind, True
    if kind == "truncate":
        return text[: int(rng.integers(len(text)))], kind, False
    if kind == "nul":
        p = int(rng.integers(len(text)))
        return text[:p] + "\x00" + text[p:], kind, True
    if kind == "bytes":
        b = bytearray(text.encode())
        for _ in range(int(rng.integers(1, 6))):
            b[int(rng.integers(len(b)))] = int(rng.integers(256))
        return b.decode("latin-1"), kind, False
    return "", kind, True


def _argv_case(rng, inp: dict, case: Path) -> list[str]:
    """A random command line of navbook's commands (never a network fetch, never a long
    run): words and flags drawn from a pool, paths into the small run."""
    cmds = ["slam", "localize", "import", "rawdata", "consistency", "simulate", "datasets",
            LONG, ""]
    pool = [str(inp["setup"]), str(inp["map"]), str(inp["hist"]), str(inp["truth"]),
            "--steps", "2", "0", "-1", "1e9", "abc", "--start", "3", "--quiet", "--compat",
            "--filterpy", "--json", "--save-map", str(case / "m.json"), "--history",
            str(case / "h.csv"), "--set", "alpha=0.5", "--set", f"{LONG}=1", "--map",
            "--world", "beacons", str(case / "w.json"), "--seed", "--root", "/nonexistent",
            f"/{LONG}", LONG, "--", "-", "\x00", "--allow-new", "--infinite", "--verify",
            "--no-progress", str(case / "out")]
    argv = [rng.choice(cmds)]
    argv += [rng.choice(pool) for _ in range(int(rng.integers(0, 7)))]
    if argv[0] in ("slam", "localize", "import", "rawdata") and "--steps" not in argv:
        argv += ["--steps", "2"]
    if argv[0] == "simulate":
        argv = [a for a in argv if a != "--steps"] + ["--steps", "2"]
    return [str(a) for a in argv if a != "\x00" or rng.random() < 0.1]


def _adversarial(rng):
    import numpy as np

    pool = [np.nan, np.inf, -np.inf, 1e308, -1e308, 1e-320, 0, -1, 1j, [1, 2], [[1, 2], [3]],
            "abc", None, [], np.zeros(0), np.zeros((2, 3)), np.full(3, np.nan),
            np.array([1, 2, 3], dtype=complex), np.ones((3, 3)) * 1e308, np.eye(3), -np.eye(3),
            np.zeros((3, 3)), [0.1, 0.2, 0.3], np.ones(2), np.eye(2), np.array([np.inf, 0, 0]),
            True, np.ones((500, 3)), object(), np.full((3, 3), np.nan), [1.0, 2.0], 0.5,
            np.array([[1e-300, 0], [0, 1e300]]), "x" * 3000, np.ones((2, 2, 2)), {"a": 1}]
    return pool[int(rng.integers(len(pool)))]


def _api_calls():
    """(name, function, arity) of the public functions the API fuzz calls."""
    from navbook import consistency, geometry, stats
    from navbook.features import ArLineFeature, PointFeature
    from navbook.map import StochasticMap
    from navbook.robots import DiffDriveRobot

    def add_point(x, C):
        m = StochasticMap()
        m.add(DiffDriveRobot())
        return m.add(PointFeature(None, x, C))

    return [
        ("compound", geometry.compound, 2), ("icompound", geometry.icompound, 1),
        ("j1comp", geometry.j1comp, 2), ("j2comp", geometry.j2comp, 1),
        ("jinv", geometry.jinv, 1), ("setangletorange", geometry.setangletorange, 1),
        ("wrap_angle", geometry.wrap_angle, 1),
        ("diffangleunwrap", geometry.diffangleunwrap, 2),
        ("fold_once", geometry.fold_once, 1), ("mahalanobis", stats.mahalanobis, 2),
        ("check_covariance", stats.check_covariance, 1), ("chi2inv", stats.chi2inv, 2),
        ("meanwm", stats.meanwm, 2), ("PointFeature", lambda a, b: PointFeature(None, a, b), 2),
        ("ArLineFeature", lambda a, b: ArLineFeature(None, a, b), 2),
        ("PointFeature.predict", PointFeature.predict, 2),
        ("PointFeature.integrate", PointFeature.integrate, 4),
        ("ArLineFeature.predict", ArLineFeature.predict, 2),
        ("ArLineFeature.integrate", ArLineFeature.integrate, 4),
        ("ArLineFeature.innovation", ArLineFeature.innovation, 2),
        ("DiffDriveRobot", lambda a, b: DiffDriveRobot(x=a, C=b), 2),
        ("DiffDriveRobot.b", lambda a: DiffDriveRobot(b=a), 1),
        ("StochasticMap.add", add_point, 2), ("nees", consistency.nees, 3),
        ("pose_errors", consistency.pose_errors, 2),
        ("check_arrays", consistency.check_arrays, 4),
        ("error_bands", consistency.error_bands, 4),
    ]


#: What a public function may raise for bad input (NavbookInputError and LinAlgError are
#: ValueErrors); anything else is a crash.
API_ERRORS = (ValueError, TypeError)


def run_new_cases(work: Path, seed: int, n: int) -> list[dict]:
    """``n`` cases of the issue-22 families, in this process; one result dict per case."""
    import contextlib
    import io
    import signal
    import time
    import traceback
    import warnings

    import numpy as np

    from navbook import cli

    inp = _new_inputs(work)
    texts = {k: Path(inp[k]).read_text() for k in ("map", "world", "hist", "truth")}
    calls = _api_calls()
    rng = np.random.default_rng(seed)
    results = []

    def alarm(signum, frame):
        raise TimeoutError("case took too long")

    signal.signal(signal.SIGALRM, alarm)
    for k in range(n):
        fam = FAMILIES[k % len(FAMILIES)]
        case = work / f"n{k}"
        case.mkdir()
        certain, kind, cmd = False, fam, None
        if fam == "map":
            text, kind, certain = _mutate_json(rng, texts["map"])
            (case / "m.json").write_text(text, encoding="utf-8", errors="surrogateescape")
            cmd = ["localize", str(inp["setup"]), "--map", str(case / "m.json"), "--steps", "2"]
        elif fam == "world":
            text, kind, certain = _mutate_json(rng, texts["world"])
            (case / "w.json").write_text(text, encoding="utf-8", errors="surrogateescape")
            cmd = ["simulate", str(case / "out"), "--world", str(case / "w.json"),
                   "--steps", "3"]
        elif fam == "csv":
            which = "hist" if rng.random() < 0.6 else "truth"
            text, kind, certain = _mutate_csv(rng, texts[which])
            (case / "x.csv").write_text(text, encoding="utf-8", errors="surrogateescape")
            h = case / "x.csv" if which == "hist" else inp["hist"]
            t = case / "x.csv" if which == "truth" else inp["truth"]
            cmd = ["consistency", str(h), str(t)]
            kind = f"{which}:{kind}"
        elif fam == "set":
            cmd = ["simulate", str(case / "out"), "--world", "beacons", "--steps", "3"]
            for _ in range(int(rng.integers(1, 4))):
                f = rng.choice(inp["fields"] + ["nosuch", LONG])
                cmd += ["--set", f"{f}={rng.choice(SET_VALUES)}"]
            kind = "set:" + ",".join(c.split("=")[0][:20] for c in cmd[7::2])
        elif fam == "argv":
            cmd = _argv_case(rng, inp, case)
            kind = "argv:" + (cmd[0][:12] if cmd else "")
        t0 = time.perf_counter()
        crash, rc, err = "", None, ""
        signal.alarm(int(MAX_SECONDS) + 1)
        try:
            if fam == "api":
                name, fn, arity = calls[int(rng.integers(len(calls)))]
                args = [_adversarial(rng) for _ in range(arity)]
                kind = f"api:{name}"
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        fn(*args)
                        rc = 0
                    except API_ERRORS as e:
                        rc = 2
                        err = f"navbook: error: {type(e).__name__}: {e}"[:600]
            else:
                out, errio = io.StringIO(), io.StringIO()
                with contextlib.redirect_stdout(out), contextlib.redirect_stderr(errio):
                    rc = cli.main(cmd)
                err = errio.getvalue()[:4000]
        except BaseException as e:  # noqa: BLE001 - a crash is what the fuzz looks for
            rc = None
            crash = "".join(traceback.format_exception_only(type(e), e))[-300:]
        finally:
            signal.alarm(0)
        seconds = time.perf_counter() - t0
        inputs = {"m.json", "w.json", "x.csv"}
        left = sorted(p.name for p in case.iterdir() if p.name not in inputs)
        results.append({"case": k, "setup": fam, "kind": kind, "certain": certain, "rc": rc,
                        "crash": crash, "err": err[:1200], "seconds": seconds, "left": left,
                        "mutated": None, "cmd": fam})
        with open(work / "progress.jsonl", "a") as log:   # partial results of a long run
            log.write(json.dumps(results[-1]) + "\n")
        import shutil

        shutil.rmtree(case, ignore_errors=True)
    return results


def _new_problems(r: dict) -> list[str]:
    """What is wrong with one case of the new families (empty: fine)."""
    bad = []
    err, fam = r["err"], r["setup"]
    lines = err.splitlines()
    if r["crash"]:
        return [f"crashed: {r['crash']}"]
    if r["seconds"] > MAX_SECONDS:
        bad.append(f"took {r['seconds']:.1f} s")
    if "Traceback" in err or "Warning:" in err:
        bad.append("traceback or raw warning on stderr")
    if r["rc"] == 0:
        if r["certain"]:
            bad.append("a certainly invalid input was accepted")
        return bad
    if r["rc"] != 2:
        bad.append(f"exit status {r['rc']}")
    if r["left"] and fam != "argv":
        bad.append(f"left output files {r['left']}")
    if not 1 <= len(lines) <= 4 or not all(ln.startswith("navbook: ") for ln in lines):
        bad.append(f"stderr is not <= 4 navbook lines: {err[:300]!r}")
        return bad
    last = lines[-1]
    if not last.startswith("navbook: error: "):
        bad.append(f"no error line: {err[:300]!r}")
    if fam != "api" and (max((len(w) for w in last.split()), default=0) > 120
                         or len(last) > 1000):   # numpy's own messages may quote input
        bad.append(f"the error echoes too much ({len(last)} characters)")
    names = {"map": ("map file",), "world": ("world file",),
             "csv": ("history file", "truth file"), "set": ("--set", "world")}.get(fam)
    if names and not any(w in last for w in names):
        bad.append(f"the error names no file or field: {last[:200]!r}")
    return bad


def _run_new(tmp_path: Path, n: int, timeout: float, jobs: int = 1
             ) -> tuple[list[dict], int]:
    """``n`` cases in ``jobs`` child processes (seeds ``NEW_SEED + j``); the results and
    the largest peak memory of a child."""
    env = dict(os.environ, MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               NAVBOOK_DATA=str(tmp_path / "no-data"))   # 'datasets --verify' hashes no GB
    share = [n // jobs + (j < n % jobs) for j in range(jobs)]
    procs = []
    for j in range(jobs):
        (tmp_path / f"job{j}").mkdir()
        procs.append(subprocess.Popen(
            [sys.executable, __file__, "--new", str(NEW_SEED + j), str(share[j]),
             str(tmp_path / f"job{j}")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, env=env))
    results, peak = [], 0
    for p in procs:
        out, err = p.communicate(timeout=timeout)
        assert p.returncode == 0, err[-3000:]
        got = json.loads(out.strip().splitlines()[-1])
        results += got["results"]
        peak = max(peak, got["peak_bytes"])
    return results, peak


def _check_new(results: list[dict], peak: int, n: int) -> dict[str, int]:
    assert len(results) == n
    assert peak <= MAX_BYTES, f"peak memory {peak / 1e6:.0f} MB"
    failures = [(r["case"], r["kind"], p) for r in results for p in _new_problems(r)]
    assert not failures, "\n".join(f"case {c} ({k}): {p}" for c, k, p in failures[:20])
    counts = {"cases": n, "ok": sum(r["rc"] == 0 for r in results),
              "clean errors": sum(r["rc"] == 2 for r in results)}
    for fam in FAMILIES:
        counts[fam] = sum(r["setup"] == fam for r in results)
    return counts


def test_fuzzed_new_inputs_end_in_a_clean_error_or_a_run(tmp_path):
    results, peak = _run_new(tmp_path, N_NEW_CASES, 600)
    counts = _check_new(results, peak, N_NEW_CASES)
    assert counts["clean errors"] >= N_NEW_CASES // 4 and counts["ok"] >= 5


@pytest.mark.fuzz_long
def test_fuzz_long_run(tmp_path):
    """The opt-in long run: ``NAVBOOK_FUZZ_CASES=10000 pytest tests/test_fuzz.py -m
    fuzz_long -s`` (prints the counts; ``NAVBOOK_FUZZ_JOBS=N`` splits it over N child
    processes of different seeds; each child logs its cases to ``progress.jsonl``)."""
    n = int(os.environ.get("NAVBOOK_FUZZ_CASES", "0"))
    if n <= 0:
        pytest.skip("set NAVBOOK_FUZZ_CASES to run the long fuzz")
    jobs = int(os.environ.get("NAVBOOK_FUZZ_JOBS", "1"))
    results, peak = _run_new(tmp_path, n, 20 * n + 600, jobs)
    counts = _check_new(results, peak, n)
    slowest = max(r["seconds"] for r in results)
    print(f"\nfuzz (issue 22): {counts}; peak {peak / 1e6:.0f} MB; slowest case "
          f"{slowest:.2f} s")


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--new":  # by hand: --new SEED N
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            res = run_new_cases(Path(tmp), int(sys.argv[2]), int(sys.argv[3]))
        for r in res:
            print(r["case"], r["kind"], r["rc"], f"{r['seconds']:.2f}s",
                  (r["err"].strip().splitlines() or [""])[-1][:200], _new_problems(r))
        sys.exit(0)
    if len(sys.argv) == 4:  # by hand: DATA_DIR SEED N, in a temporary folder
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            res = run_cases(Path(sys.argv[1]), Path(tmp), int(sys.argv[2]), int(sys.argv[3]))
        for r in res:
            print(r["case"], r["kind"], r["rc"], f"{r['seconds']:.2f}s",
                  r["err"].strip().splitlines()[-1:] or "", _problems(r))
        sys.exit(0)
    sys.exit(_child(sys.argv[1:]))
