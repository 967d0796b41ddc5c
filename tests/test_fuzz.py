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
    results = run_cases(data_dir, work, seed, n)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    sys.stdout.write(json.dumps({"results": results, "peak_bytes": peak}) + "\n")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 4:  # by hand: DATA_DIR SEED N, in a temporary folder
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            res = run_cases(Path(sys.argv[1]), Path(tmp), int(sys.argv[2]), int(sys.argv[3]))
        for r in res:
            print(r["case"], r["kind"], r["rc"], f"{r['seconds']:.2f}s",
                  r["err"].strip().splitlines()[-1:] or "", _problems(r))
        sys.exit(0)
    sys.exit(_child(sys.argv[1:]))
