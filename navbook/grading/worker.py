"""Run the checks of one exercise on one student file, in a separate process.

Started by :mod:`navbook.grading.runner` as ``python -m navbook.grading.worker``; not
meant to be used directly. It imports the student module from its file path, runs the
checks with a per-check alarm (``SIGALRM``), and appends one JSON line per check to the
result file, flushed at once, so that the parent knows how far it got if the process
has to be killed (a loop that swallows the alarm, a crash in C code, ``os._exit``).

JSON lines: ``{"imported": true}`` once the module is imported, then
``{"i": k, "passed": bool, "output": str, "time": s}`` per check; or
``{"import_error": str}`` when the module cannot be imported.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import io
import json
import os
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from navbook.grading import tools
from navbook.grading.core import Exercise, GradingFailure, get_exercise

GRACE = 2.0  # seconds past a check's own timeout before its process is killed


class CheckTimeout(BaseException):
    """Raised by the alarm; a ``BaseException`` so that ``except Exception`` misses it."""


def _alarm(signum: int, frame: Any) -> None:
    raise CheckTimeout


class _Guard:
    """Replace forbidden navbook callables by wrappers that note calls from student code."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.active = False
        self.used: set[str] = set()
        for q in names:
            with contextlib.suppress(Exception):
                self._install(q)

    def hook(self, on: bool) -> None:
        self.active = on

    def _wrap(self, q: str, f: Any) -> Any:
        guard = self

        def wrapper(*a: Any, **k: Any) -> Any:
            if guard.active:
                guard.used.add(q)
            return f(*a, **k)

        wrapper.__name__ = getattr(f, "__name__", "wrapper")
        wrapper.__doc__ = getattr(f, "__doc__", None)
        return wrapper

    def _install(self, q: str) -> None:
        parts = q.split(".")
        mod = None
        k = len(parts)
        while k > 0:
            try:
                mod = importlib.import_module(".".join(parts[:k]))
                break
            except ImportError:
                k -= 1
        if mod is None or k == len(parts):
            return
        owner: Any = mod
        for p in parts[k:-1]:
            owner = getattr(owner, p)
        name = parts[-1]
        if isinstance(owner, type):
            raw = owner.__dict__.get(name)
            if isinstance(raw, classmethod):
                setattr(owner, name, classmethod(self._wrap(q, raw.__func__)))
            elif isinstance(raw, staticmethod):
                setattr(owner, name, staticmethod(self._wrap(q, raw.__func__)))
            elif callable(raw):
                setattr(owner, name, self._wrap(q, raw))
            return
        orig = getattr(owner, name)
        wrapped = self._wrap(q, orig)
        setattr(owner, name, wrapped)
        top = sys.modules.get("navbook")
        if top is not None and top is not owner and getattr(top, name, None) is orig:
            setattr(top, name, wrapped)


def _student_frame(tb: Any, path: str) -> str:
    """``line N: code`` of the deepest traceback frame in the student's file."""
    best = ""
    for fs in traceback.extract_tb(tb):
        if os.path.abspath(fs.filename) == path:
            best = f" (your file, line {fs.lineno}: {(fs.line or '').strip()})"
    return best


def _import_student(path: str, timeout: float) -> Any:
    sys.dont_write_bytecode = True
    folder = os.path.dirname(path)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    name = "student_" + Path(path).stem.replace("-", "_").replace(" ", "_")
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        spec.loader.exec_module(mod)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    return mod


def run_checks(ex: Exercise, path: str, out: Any, seed: int, skip: set[int],
               allow_navbook: bool) -> None:
    """Run the checks of ``ex`` on the student file ``path``; write JSON lines to ``out``."""
    signal.signal(signal.SIGALRM, _alarm)
    guard = None
    if not allow_navbook and ex.forbidden:
        guard = _Guard(ex.forbidden)
        tools.STUDENT_CALL_HOOK.append(guard.hook)

    def emit(rec: dict[str, Any]) -> None:
        out.write(json.dumps(rec) + "\n")
        out.flush()

    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            mod = _import_student(path, timeout=10.0)
    except CheckTimeout:
        emit({"import_error": "importing your module took more than 10 s "
                              "(is there an infinite loop at module level?)"})
        return
    except BaseException as exc:  # noqa: B036 - the student's import may raise anything
        tb = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        emit({"import_error": f"importing your module failed: {tb}"
                              f"{_student_frame(exc.__traceback__, path)}"})
        return
    emit({"imported": True})

    for i, check in enumerate(ex.checks):
        if i in skip:
            continue
        fn = getattr(mod, check.function, None)
        t0 = time.perf_counter()
        passed = False
        buf = io.StringIO()
        if guard is not None:
            guard.used.clear()
        if fn is None or not callable(fn):
            msg = f"your module has no function {check.function}()"
        else:
            rng = np.random.default_rng(check.seed(seed))
            try:
                signal.setitimer(signal.ITIMER_REAL, check.timeout)
                try:
                    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
                        check.run(fn, rng)
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                passed, msg = True, ""
            except CheckTimeout:
                msg = (f"{check.function}() did not finish within {check.timeout:g} s "
                       "(an infinite loop, or a loop that never reaches its end condition?)")
            except NotImplementedError:
                msg = f"{check.function}() is not implemented yet (it raises NotImplementedError)"
            except GradingFailure as exc:
                msg = str(exc)
            except BaseException as exc:  # noqa: B036 - student code may raise anything
                tb = "".join(traceback.format_exception_only(type(exc), exc)).strip()
                msg = (f"{check.function}() raised {tb}"
                       f"{_student_frame(exc.__traceback__, os.path.abspath(path))}")
        if guard is not None and guard.used:
            passed = False
            msg = (f"{check.function}() called {', '.join(sorted(guard.used))}, which computes "
                   "what this exercise asks you to write; write it yourself")
        printed = buf.getvalue()
        if printed and not passed:
            msg += "\n  your code printed:\n" + printed[:1000]
        emit({"i": i, "passed": passed, "output": msg,
              "time": round(time.perf_counter() - t0, 4)})


def supervise(ex: Exercise, path: str, seed: int, skip: set[int], allow_navbook: bool,
              tmp: str) -> dict[int, tuple[bool, str]]:
    """Run the checks of ``ex`` on ``path`` in forked children; ``{index: (passed, msg)}``.

    A child that stops making progress (no new result line within the running check's
    timeout plus a grace period) is killed; its check scores 0 and a new child continues
    with the next check. A child that dies likewise costs only the check it was running.
    """
    results: dict[int, tuple[bool, str]] = {}
    todo = [i for i in range(len(ex.checks)) if i not in skip]
    attempt = 0
    while todo:
        attempt += 1
        out_path = os.path.join(tmp, f"r{attempt}.jsonl")
        err_path = os.path.join(tmp, f"e{attempt}.txt")
        open(out_path, "w").close()
        done = set(range(len(ex.checks))) - set(todo)
        pid = os.fork()
        if pid == 0:  # the child: only here does student code run
            code = 0
            try:
                fd = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                os.chdir(os.path.dirname(path))
                with open(out_path, "a", encoding="utf-8") as out:
                    run_checks(ex, path, out, seed, done, allow_navbook)
            except BaseException:  # noqa: B036 - never return into the server loop
                code = 1
            finally:
                os._exit(code)
        last, n_seen, killed, status = time.monotonic(), -1, False, 0
        while True:
            wpid, status = os.waitpid(pid, os.WNOHANG)
            if wpid:
                break
            time.sleep(0.01)
            recs = read_records(out_path)
            if len(recs) != n_seen:  # the import record, then one per check
                n_seen, last = len(recs), time.monotonic()
            seen = {r.get("i") for r in recs}
            pending = [i for i in todo if i not in seen]
            budget = (ex.checks[pending[0]].timeout + GRACE) if pending else 5.0
            if not recs:
                budget = 10.0 + GRACE  # importing the student's module (its own alarm: 10 s)
            if time.monotonic() - last > budget:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                killed = True
                break
        try:
            with open(err_path, encoding="utf-8", errors="replace") as fh:
                tail = fh.read().strip().splitlines()[-3:]
        except OSError:
            tail = []
        todo = settle(ex, read_records(out_path), todo, results, killed=killed,
                      exit_code=os.waitstatus_to_exitcode(status), stderr_tail=tail)
    return results


def settle(ex: Exercise, records: list[dict[str, Any]], todo: list[int],
           results: dict[int, tuple[bool, str]], *, killed: bool, exit_code: int | None,
           stderr_tail: list[str]) -> list[int]:
    """Fold one child's result records into ``results``; return the checks still to run.

    When the student's module did not import, every remaining check fails with that
    message. Otherwise the first check without a result is the one the child was running
    when it was killed (a timeout) or died (``exit()``, a crash): it scores 0 with a
    message saying which, and the next child goes on after it.
    """
    for r in records:
        if "import_error" in r:
            for i in todo:
                results[i] = (False, r["import_error"])
            return []
        if "i" in r:
            results[r["i"]] = (bool(r["passed"]), r["output"])
    todo = [i for i in todo if i not in results]
    if todo:
        ci = todo.pop(0)
        c = ex.checks[ci]
        if killed:
            why = (f"{c.function}() did not finish within {c.timeout:g} s and had to be "
                   "stopped (an infinite loop?)")
        else:
            why = (f"the grader's process ended while running {c.function}() (exit code "
                   f"{exit_code}; does your code call exit() or crash the interpreter?)"
                   + ("\n  " + "\n  ".join(stderr_tail) if stderr_tail else ""))
        results[ci] = (False, why)
    return todo


def read_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The complete JSON result lines a child has written to ``path`` so far."""
    recs: list[dict[str, Any]] = []
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError:
        return recs
    for line in text.splitlines():
        if line.endswith("}"):
            with contextlib.suppress(json.JSONDecodeError):
                recs.append(json.loads(line))
    return recs


def serve() -> int:
    """Serve grading jobs: one JSON object per line on stdin, one answer per line on stdout.

    Job: ``{"exercise", "file", "seed", "skip": [...], "allow_navbook"}``; answer:
    ``{"results": {index: [passed, message]}}`` or ``{"error": message}``. The server
    imports navbook and every exercise once and forks a child per job, so a job costs
    milliseconds of start-up instead of the interpreter's and scipy's import time.
    """
    import tempfile

    from navbook.grading.core import available_exercises

    available_exercises()  # import every exercise's oracle before forking
    proto = sys.stdout
    sys.stdout = sys.stderr
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            job = json.loads(line)
            ex = get_exercise(job["exercise"])
            with tempfile.TemporaryDirectory(prefix="navbook-grade-") as tmp:
                res = supervise(ex, os.path.abspath(job["file"]), int(job["seed"]),
                                set(job.get("skip", [])), bool(job.get("allow_navbook")), tmp)
            answer: dict[str, Any] = {"results": {str(k): list(v) for k, v in res.items()}}
        except Exception as exc:  # report to the parent; the server keeps serving
            answer = {"error": f"{type(exc).__name__}: {exc}"}
        proto.write(json.dumps(answer) + "\n")
        proto.flush()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m navbook.grading.worker")
    ap.add_argument("--serve", action="store_true", help="serve jobs on stdin (forks)")
    ap.add_argument("exercise", nargs="?")
    ap.add_argument("student_file", nargs="?")
    ap.add_argument("result_file", nargs="?")
    ap.add_argument("--seed", type=int, default=2004)
    ap.add_argument("--skip", default="")
    ap.add_argument("--allow-navbook", action="store_true")
    a = ap.parse_args(argv)
    if a.serve:
        return serve()
    ex = get_exercise(a.exercise)
    skip = {int(s) for s in a.skip.split(",") if s}
    path = os.path.abspath(a.student_file)
    with open(a.result_file, "a", encoding="utf-8") as out:
        run_checks(ex, path, out, a.seed, skip, a.allow_navbook)
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    os._exit(main())
