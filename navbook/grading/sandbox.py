"""Run a submission in a separate, isolated process and call its functions with plain data.

The trusted grader (this process) generates every input, computes every expected value and
scores; the submission runs in a worker (:mod:`navbook.grading.sandbox_worker`) that receives
inputs and returns values, one JSON request and one answer per call, each with an id the
trusted side checks. Three isolations, chosen by :func:`detect_isolation`:

``"bwrap"``
    Linux with bubblewrap: a read-only root holding only the system's ``/usr`` (and its
    ``/lib`` links), the Python installation and its site-packages, with navbook's package
    directory hidden; its own small ``/tmp`` (tmpfs); the submission's folder alone,
    read-only, at ``/submission``; no network and every other namespace unshared
    (``--unshare-all``); its own PID namespace; ``--die-with-parent``; uid 65534 inside. When
    the grader runs as root, bwrap itself is started as an unused unprivileged uid, so
    that the process limit (``RLIMIT_NPROC``) applies.
``"uid"``
    Where bwrap cannot create namespaces but the grader is root (e.g. Gradescope's
    container): a separate process whose uid/gid are set to an unused unprivileged id before
    exec, with the same rlimits; file permissions (the bundle's ``setup.sh``) keep navbook's
    source, the tests and the results out of its reach. Every process of that uid is
    killed when the worker ends.
``"none"``
    A plain separate process with the same protocol and rlimits where available (macOS,
    Windows, Linux without bwrap as an ordinary user): fine for a student's self-check, not
    a defence against a dishonest submission.

Original toolbox: none (the toolbox has no grader).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import shutil
import signal
import site
import subprocess
import sys
import sysconfig
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import navbook
from navbook.grading import sandbox_worker
from navbook.grading.sandbox_worker import decode, encode

__all__ = ["ISOLATIONS", "Limits", "WorkerFailure", "StudentError", "ImportFailed",
           "WorkerTimeout", "Worker", "detect_isolation", "isolation_description"]

ISOLATIONS = ("bwrap", "uid", "none")
WORKER_FILE = Path(sandbox_worker.__file__).resolve()
NAVBOOK_DIR = Path(navbook.__file__).resolve().parent
MAX_ANSWER = 64 * 2**20  # bytes of one answer line
INNER_UID = 65534


@dataclass(frozen=True)
class Limits:
    """Resource limits of one worker (applied before exec and again inside)."""

    address_space: int = 3 * 2**30  # bytes (numpy, scipy and openblas fit)
    cpu_seconds: int = 120
    processes: int = 48  # threads count too (openblas)
    file_size: int = 16 * 2**20  # bytes
    tmpfs_size: int = 64 * 2**20  # bytes of the sandbox's /tmp (bwrap only)
    open_files: int = 256

    def rlimits(self, count_processes: bool) -> dict[str, int]:
        out = {"RLIMIT_AS": self.address_space, "RLIMIT_CPU": self.cpu_seconds,
               "RLIMIT_FSIZE": self.file_size, "RLIMIT_CORE": 0,
               "RLIMIT_NOFILE": self.open_files}
        if count_processes:
            out["RLIMIT_NPROC"] = self.processes
        return out


class WorkerFailure(BaseException):
    """The worker hung, died or broke the protocol; the running check scores 0.

    A ``BaseException`` so that no ``except Exception`` in a check can swallow it.
    """


class WorkerTimeout(WorkerFailure):
    """The worker did not answer before its deadline (it has been killed)."""


class StudentError(Exception):
    """The student's function raised; ``info`` is the worker's description of it."""

    def __init__(self, fn: str, info: dict[str, Any]) -> None:
        self.fn = fn
        self.info = info
        super().__init__(describe_error(fn, info))


class ImportFailed(Exception):
    """The student's module did not import."""


def describe_error(fn: str, info: dict[str, Any]) -> str:
    typ = str(info.get("type", "Exception"))[:60]
    msg = str(info.get("message", ""))[:1500]
    where = str(info.get("where", ""))[:200]
    if typ == "NavbookUnavailable":
        text = f"{fn}() {msg.split(': ', 1)[-1]}"
    elif typ == "NotPlainData":
        text = f"{fn}() returned {msg.split(': ', 1)[-1]}"
    else:
        text = f"{fn}() raised {msg}"
    return text + (f" ({where})" if where else "")


# ------------------------------------------------------------------ choosing the isolation
_PROBES: dict[str, bool] = {}


def _is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def sandbox_uid() -> int:
    """The unprivileged uid (and gid) the worker runs as when the grader is root.

    ``NAVBOOK_SANDBOX_UID`` overrides it; by default an id no account uses, distinct per
    grading process, so that killing "every process of this uid" hits only our workers.
    """
    env = os.environ.get("NAVBOOK_SANDBOX_UID")
    if env:
        return int(env)
    return 0x30000 + os.getpid() % 0x8000


def _preexec(uid: int | None, rlimits: dict[str, int]) -> Any:
    def run() -> None:
        import resource

        os.setsid()
        with contextlib.suppress(Exception):  # die with the grader (Linux)
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        for name, v in rlimits.items():
            res = getattr(resource, name, None)
            if res is not None:
                with contextlib.suppress(ValueError, OSError):
                    resource.setrlimit(res, (v, v))
        if uid is not None:
            os.setgroups([])
            os.setgid(uid)
            os.setuid(uid)
    return run


def _probe(cmd: list[str], uid: int | None, key: str) -> bool:
    if key not in _PROBES:
        try:
            r = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, timeout=60,
                               preexec_fn=_preexec(uid, {}) if os.name == "posix" else None)
            _PROBES[key] = r.returncode == 0
        except (OSError, subprocess.SubprocessError):
            _PROBES[key] = False
    return _PROBES[key]


def bwrap_available() -> bool:
    """Whether bubblewrap exists and can create its namespaces here."""
    exe = shutil.which("bwrap")
    if exe is None or not sys.platform.startswith("linux"):
        return False
    uid = sandbox_uid() if _is_root() else None
    return _probe([exe, "--ro-bind", "/", "/", "--unshare-all", "--die-with-parent",
                   "--uid", str(INNER_UID), "--gid", str(INNER_UID), "true"], uid, "bwrap")


def detect_isolation() -> str:
    """``"bwrap"``, ``"uid"`` or ``"none"``: the best isolation available here.

    ``NAVBOOK_GRADE_ISOLATION`` forces one (the tests use it to exercise each).
    """
    forced = os.environ.get("NAVBOOK_GRADE_ISOLATION")
    if forced:
        if forced not in ISOLATIONS:
            raise ValueError(f"NAVBOOK_GRADE_ISOLATION must be one of {', '.join(ISOLATIONS)}")
        return forced
    if bwrap_available():
        return "bwrap"
    if _is_root() and os.name == "posix":
        return "uid"
    return "none"


def isolation_description(isolation: str) -> str:
    return {
        "bwrap": "sandboxed with bubblewrap (no network, read-only system, only the "
                 "submission's folder visible, navbook hidden, unprivileged uid, rlimits)",
        "uid": "sandboxed as an unprivileged user with rlimits (bubblewrap unavailable: "
               "file permissions keep navbook's source and the results out of reach)",
        "none": "UNSANDBOXED: the submission ran as a plain separate process with your "
                "permissions (fine for checking your own work, not for grading others')",
    }[isolation]


# ------------------------------------------------------------------ the interpreter
def _site_dirs() -> list[str]:
    dirs: list[str] = []
    cands = [sysconfig.get_paths().get("purelib"), sysconfig.get_paths().get("platlib")]
    with contextlib.suppress(Exception):
        cands += site.getsitepackages()
    for d in cands:
        if d and os.path.isdir(d) and os.path.realpath(d) not in dirs:
            dirs.append(os.path.realpath(d))
    return dirs


def _python_candidates() -> list[str]:
    v = f"{sys.version_info.major}.{sys.version_info.minor}"
    out: list[str] = []
    for c in (sys.executable, getattr(sys, "_base_executable", None),
              shutil.which(f"python{v}"), f"/usr/bin/python{v}", f"/usr/local/bin/python{v}"):
        if c and os.path.exists(c):
            r = os.path.realpath(c)
            if r not in out:
                out.append(r)
    return out


def _worker_python(uid: int | None) -> str:
    """An interpreter of this Python version that ``uid`` can run, with our numpy.

    The grader's own interpreter may live where an unprivileged uid cannot read (a pyenv
    under ``/root``); any installation of the same major.minor version shares the
    site-packages' compiled modules.
    """
    if uid is None:
        return os.path.realpath(sys.executable)
    code = "import sys; sys.path += " + repr(_site_dirs()) + "; import numpy"
    for c in _python_candidates():
        if _probe([c, "-I", "-S", "-c", code], uid, f"python:{c}:{uid}"):
            return c
    raise RuntimeError("no Python interpreter that the sandbox user can run was found "
                       "(the grader's own lives where unprivileged users cannot read)")


def _prefix_of(python: str) -> str:
    p = Path(python)
    return str(p.parent.parent)  # .../bin/python3.11 -> ...


# ------------------------------------------------------------------ the worker
@dataclass
class Worker:
    """One worker process for one student file (start it with :meth:`start`)."""

    file: Path
    root: Path
    key: str
    functions: tuple[str, ...]
    isolation: str
    allow_navbook: bool = False
    limits: Limits = field(default_factory=Limits)
    proc: subprocess.Popen[bytes] | None = None
    uid: int | None = None
    next_id: int = 0
    _buf: bytearray = field(default_factory=bytearray)
    missing: list[str] = field(default_factory=list)
    exit_code: int | None = None
    blocked: tuple[str, ...] = ("navbook",)
    allowed_dir: Path | None = None  # holds navbook/ with copies of the allowed modules
    allowed: tuple[str, ...] = ()

    # -- building the command
    def _config(self, inner_file: str, front: list[str]) -> dict[str, Any]:
        return {"file": inner_file, "key": self.key, "functions": list(self.functions),
                "path": _site_dirs(), "front_path": front,
                "allow_navbook": self.allow_navbook, "blocked": list(self.blocked),
                "allowed": ["navbook", *self.allowed] if self.allowed_dir else [],
                "rlimits": self.limits.rlimits(self.uid is not None)}

    def _command(self) -> list[str]:
        rel = self.file.relative_to(self.root)
        nb_parent = str(NAVBOOK_DIR.parent)
        if self.isolation != "bwrap":
            python = _worker_python(self.uid)
            front = [str(self.root)] + ([nb_parent] if self.allow_navbook else []) + \
                ([str(self.allowed_dir)] if self.allowed_dir and not self.allow_navbook else [])
            cfg = self._config(str(self.file), front)
            return [python, "-I", "-S", "-B", str(WORKER_FILE), json.dumps(cfg)]
        python = _worker_python(self.uid)
        inner_sub = "/submission"
        front = [inner_sub] + (["/opt/navbook-lib"] if self.allow_navbook else []) + \
            (["/opt/navbook-allowed"] if self.allowed_dir and not self.allow_navbook else [])
        cfg = self._config(f"{inner_sub}/{rel.as_posix()}", front)
        cmd = [shutil.which("bwrap") or "bwrap", "--unshare-all", "--die-with-parent",
               "--new-session", "--uid", str(INNER_UID), "--gid", str(INNER_UID),
               "--cap-drop", "ALL", "--clearenv",
               "--setenv", "PATH", "/usr/bin:/bin", "--setenv", "HOME", "/tmp",
               "--setenv", "LANG", "C.UTF-8", "--setenv", "OPENBLAS_NUM_THREADS", "1",
               "--setenv", "OMP_NUM_THREADS", "1", "--setenv", "MKL_NUM_THREADS", "1",
               "--setenv", "MPLBACKEND", "Agg"]
        # the sandbox's own /tmp first: what is bound below it afterwards (a venv or a
        # checkout under /tmp) stays visible on top of the tmpfs instead of hidden by it
        cmd += ["--size", str(self.limits.tmpfs_size), "--tmpfs", "/tmp"]
        binds: list[str] = []
        for d in ("/usr", "/etc/alternatives", "/etc/ld.so.cache"):
            if os.path.exists(d):
                cmd += ["--ro-bind", d, d]
                binds.append(d)
        for d in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
            if os.path.islink(d):
                cmd += ["--symlink", os.readlink(d), d]
            elif os.path.isdir(d):
                cmd += ["--ro-bind", d, d]
                binds.append(d)
        extra = [_prefix_of(python), *_site_dirs()]
        for d in extra:
            if os.path.isdir(d) and not any(d == b or d.startswith(b + "/") for b in binds):
                cmd += ["--ro-bind", d, d]
                binds.append(d)
        # navbook's own directory (a regular install in site-packages) and the tests: hidden
        hidden = [str(NAVBOOK_DIR), str(NAVBOOK_DIR.parent / "tests"),
                  *_package_dirs([b for b in self.blocked if b != "navbook"])]
        for h in hidden:
            if any(h.startswith(b + "/") for b in binds) and os.path.isdir(h):
                cmd += ["--tmpfs", h]
        cmd += ["--proc", "/proc", "--dev", "/dev",
                "--ro-bind", str(self.root), inner_sub,
                "--ro-bind", str(WORKER_FILE), "/opt/navbook-grader/worker.py"]
        if self.allow_navbook:
            cmd += ["--ro-bind", str(NAVBOOK_DIR), "/opt/navbook-lib/navbook"]
        elif self.allowed_dir is not None:
            cmd += ["--ro-bind", str(self.allowed_dir), "/opt/navbook-allowed"]
        cmd += ["--remount-ro", "/", "--chdir", inner_sub,
                python, "-I", "-S", "-B", "/opt/navbook-grader/worker.py", json.dumps(cfg)]
        return cmd

    # -- lifecycle
    def start(self, timeout: float) -> None:
        """Start the worker and wait until the student's module is imported.

        Raises
        ------
        ImportFailed
            With the import error's description (a syntax error, an exception).
        WorkerFailure
            If the worker did not get ready within ``timeout`` s or died.
        """
        self.uid = sandbox_uid() if (_is_root() and self.isolation in ("bwrap", "uid")) else None
        rl = self.limits.rlimits(self.uid is not None)
        env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp", "LANG": "C.UTF-8",
               "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "MPLBACKEND": "Agg"}
        if os.name != "posix":
            env = {**os.environ, **env}
        cmd = self._command()
        cwd = "/" if self.isolation == "bwrap" else str(self.file.parent)
        kw: dict[str, Any] = {}
        if os.name == "posix":
            kw["preexec_fn"] = _preexec(self.uid, rl)
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, env=env, cwd=cwd,
                                     close_fds=True, **kw)
        msg = self._read(time.monotonic() + timeout, "importing your module")
        if "import_error" in msg:
            info = msg["import_error"] if isinstance(msg["import_error"], dict) else {}
            self.close()
            raise ImportFailed(_import_message(info))
        if msg.get("ready") is not True or not isinstance(msg.get("missing"), list):
            self.close()
            raise WorkerFailure("the worker sent a malformed greeting")
        self.missing = [str(m) for m in msg["missing"]]

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def _read(self, deadline: float, doing: str) -> dict[str, Any]:
        assert self.proc is not None and self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                self.close()
                raise WorkerTimeout(f"did not finish {doing} in time and was stopped "
                                    "(an infinite loop?)")
            ready, _, _ = select.select([fd], [], [], min(left, 1.0))
            if not ready:
                continue
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                self.close()
                raise WorkerFailure(f"the process running your code ended while {doing} "
                                    f"(exit code {self.exit_code}; does your code call exit() "
                                    "or crash the interpreter?)")
            self._buf += chunk
            if len(self._buf) > MAX_ANSWER:
                self.close()
                raise WorkerFailure(f"the answer while {doing} was larger than "
                                    f"{MAX_ANSWER >> 20} MB")
        line, _, rest = bytes(self._buf).partition(b"\n")
        self._buf = bytearray(rest)
        try:
            msg = json.loads(line.decode("utf-8"))
        except (ValueError, RecursionError):  # bad UTF-8, bad JSON, a huge int
            msg = None
        if not isinstance(msg, dict):
            self.close()
            raise WorkerFailure(f"a malformed answer while {doing}")
        return msg

    def call(self, fn: str, args: tuple[Any, ...], kwargs: dict[str, Any],
             timeout: float, case: str) -> tuple[Any, str, float]:
        """Call the student's ``fn``; ``(value, printed, seconds waited)``.

        Raises :class:`StudentError` (the function raised), ``NotImplementedError`` (a
        stub) or :class:`WorkerFailure` (timeout, death, bad answer; the worker is gone).
        """
        if not self.alive():
            raise WorkerFailure(f"the process running your code is gone ({case})")
        assert self.proc is not None and self.proc.stdin is not None
        self.next_id += 1
        rid = self.next_id
        req = json.dumps({"id": rid, "fn": fn, "args": encode(tuple(args))["__tuple__"],
                          "kwargs": encode(dict(kwargs))}, allow_nan=False)
        t0 = time.monotonic()
        try:
            self.proc.stdin.write(req.encode("utf-8") + b"\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            self.close()
            raise WorkerFailure(f"the process running your code ended before {fn}() was "
                                f"called ({case}; exit code {self.exit_code})") from None
        msg = self._read(t0 + timeout, f"running {fn}() ({case})")
        waited = time.monotonic() - t0
        if msg.get("id") != rid:
            self.close()
            raise WorkerFailure(f"an answer out of order while running {fn}() ({case})")
        if self._buf or _pending(self.proc):
            self.close()
            raise WorkerFailure(f"extra output on the answer channel while running {fn}() "
                                f"({case})")
        printed = msg.get("printed", "")
        printed = printed[:1000] if isinstance(printed, str) else ""
        if "error" in msg:
            info = msg["error"] if isinstance(msg["error"], dict) else {}
            if info.get("type") == "NotImplementedError":
                raise NotImplementedError(fn)
            raise StudentError(fn, info)
        if "value" not in msg:
            self.close()
            raise WorkerFailure(f"a malformed answer while running {fn}() ({case})")
        try:
            value = decode(msg["value"])
        except (ValueError, TypeError, RecursionError) as exc:
            self.close()
            raise WorkerFailure(f"{fn}() returned data that is not plain ({case}): "
                                f"{str(exc)[:80]}") from None
        return value, printed, waited

    def close(self) -> None:
        """Kill the worker and everything it started; wait until they are gone."""
        p = self.proc
        if p is not None:
            with contextlib.suppress(OSError):
                os.killpg(p.pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                p.kill()
            with contextlib.suppress(Exception):
                p.wait(timeout=10)
            self.exit_code = _exit_code(p.returncode)
            for s in (p.stdin, p.stdout):
                with contextlib.suppress(Exception):
                    if s is not None:
                        s.close()
        if self.uid is not None:
            kill_uid(self.uid)
            if self.isolation == "uid":  # no private /tmp: remove what the uid left there
                remove_uid_files(self.uid)
        self.proc = None


def _package_dirs(names: list[str]) -> list[str]:
    """The directories of the installed packages ``names`` (to hide them)."""
    import importlib.util

    out = []
    for n in names:
        with contextlib.suppress(Exception):
            spec = importlib.util.find_spec(n)
            for d in (spec.submodule_search_locations or []) if spec else []:
                out.append(os.path.realpath(d))
    return out


def make_allowed_dir(dest: Path, modules: tuple[str, ...]) -> Path | None:
    """``dest/navbook/`` holding copies of the allowed self-contained navbook modules."""
    if not modules:
        return None
    pkg = dest / "navbook"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text('"""navbook, as far as a graded submission may use it."""\n',
                                     encoding="utf-8")
    for m in modules:
        name = m.split(".", 1)[1]
        shutil.copyfile(NAVBOOK_DIR / f"{name.replace('.', '/')}.py", pkg / f"{name}.py")
    for p in [dest, pkg, *pkg.iterdir()]:
        os.chmod(p, 0o755 if p.is_dir() else 0o644)
    return dest


def _exit_code(rc: int | None) -> int | None:
    return rc


def _pending(proc: subprocess.Popen[bytes]) -> bool:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout.fileno()], [], [], 0)
    return bool(ready)


def _import_message(info: dict[str, Any]) -> str:
    typ = str(info.get("type", ""))
    msg = str(info.get("message", ""))[:1500]
    where = str(info.get("where", ""))[:200]
    text = f"importing your module failed: {msg}"
    if where:
        text += f" ({where})"
    if typ in ("ModuleNotFoundError", "ImportError") and "navbook" in msg:
        text += "\n  navbook is not available to your code while it is graded."
    return text


def uid_processes(uid: int) -> list[int]:
    """Pids of every live process whose real or effective uid is ``uid`` (Linux ``/proc``).

    Zombies are left out: they run nothing, cannot be killed, and where the container's
    init does not reap orphans they would otherwise keep :func:`kill_uid` waiting."""
    out = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return out
    for e in entries:
        if not e.isdigit():
            continue
        try:
            with open(f"/proc/{e}/status", encoding="ascii", errors="replace") as fh:
                for line in fh:
                    if line.startswith("State:") and line.split()[1:2] in (["Z"], ["X"]):
                        break
                    if line.startswith("Uid:"):
                        ids = line.split()[1:3]
                        if str(uid) in ids:
                            out.append(int(e))
                        break
        except OSError:
            continue
    return out


def kill_uid(uid: int, rounds: int = 50) -> None:
    """SIGKILL every process of ``uid`` until none is left (a fork loop is outrun)."""
    if uid == 0 or uid == os.getuid():
        return
    for _ in range(rounds):
        pids = uid_processes(uid)
        if not pids:
            return
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.01)


SHARED_WRITABLE = ("/tmp", "/var/tmp", "/dev/shm")


def remove_uid_files(uid: int, roots: tuple[str, ...] = SHARED_WRITABLE) -> list[str]:
    """Delete what ``uid`` created in the world-writable folders (the uid fallback has no
    private ``/tmp``); returns the removed paths. Only entries owned by ``uid`` directly in
    ``roots`` or in world-writable folders one level below are considered; symbolic links
    are removed, never followed."""
    if uid == 0 or uid == os.getuid():
        return []
    removed: list[str] = []
    dirs = list(roots)
    for r in roots:
        with contextlib.suppress(OSError):
            for e in os.scandir(r):
                with contextlib.suppress(OSError):
                    st = e.stat(follow_symlinks=False)
                    if e.is_dir(follow_symlinks=False) and st.st_mode & 0o002 \
                            and st.st_uid != uid:
                        dirs.append(e.path)
    for d in dirs:
        with contextlib.suppress(OSError):
            for e in os.scandir(d):
                with contextlib.suppress(OSError):
                    if e.stat(follow_symlinks=False).st_uid != uid:
                        continue
                    if e.is_dir(follow_symlinks=False):
                        shutil.rmtree(e.path, ignore_errors=True)
                    else:
                        os.unlink(e.path)
                    removed.append(e.path)
    return removed
