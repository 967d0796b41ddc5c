"""Run a submission in a separate, isolated process and call its functions with plain data.

The trusted grader (this process) generates every input, computes every expected value and
scores; the submission runs in a worker (:mod:`navbook.grading.sandbox_worker`) that receives
inputs and returns values, one JSON request and one answer per call, each with an id the
trusted side checks. Three isolations, chosen by :func:`detect_isolation`:

``"bwrap"``
    Linux with bubblewrap: a read-only root holding only the system's ``/usr`` (and its
    ``/lib`` links), the interpreter at ``/opt/navbook-python`` and, of all site-packages,
    numpy and scipy alone at ``/opt/navbook-site`` (navbook, the tests and every other
    package are not there at all); its own small ``/tmp`` and ``/dev/shm`` (sized tmpfs);
    the submission's folder alone, read-only, at ``/submission``; every namespace unshared
    (no network, its own PID and IPC namespaces), ``--cap-drop ALL``, ``--disable-userns``,
    ``--die-with-parent``; uid 65534 inside; the seccomp filter below. When the grader runs
    as root, bwrap itself is started as an unused unprivileged uid (so that
    ``RLIMIT_NPROC`` applies), after this process has bound the interpreter and numpy on
    neutral mount points of its own mount namespace: a pyenv under ``/root`` or a checkout
    in a private (0700) folder still reaches the sandbox.
``"uid"``
    Where bwrap cannot run but the grader is root (e.g. Gradescope's container): a separate
    process whose uid/gid are set to an unused unprivileged id before exec, with the same
    rlimits and seccomp filter (no sockets at all, hence no network). Where root may create
    them, a network, an IPC and a mount namespace: the interpreter and numpy bound at
    neutral paths, navbook, its checkout, every site-packages and the batch's folder covered
    by empty tmpfs, a private sized ``/dev/shm``. Elsewhere file permissions (the bundle's
    ``setup.sh``) keep navbook's source and the results out of reach. The student's staged
    folder is owned by that uid alone (0700) while it runs; every process of the uid, its
    files in the shared temporary folders and its System V IPC objects are removed when the
    worker ends.
``"none"``
    A plain separate process with the same protocol and rlimits where available (macOS,
    Windows, Linux without bwrap as an ordinary user): fine for a student's self-check, not
    a defence against a dishonest submission.

Under bwrap and uid, each worker is also put in a memory cgroup (v2, else v1) where the
grader can create one, so that tmpfs files and shared memory count against its limit. A
sandbox that fails before the worker's own code runs (a ``/proc`` bubblewrap cannot mount)
is the grader's failure (:class:`SandboxFailure`), never the student's: the isolation probe
runs the worker's exact command, and a worker falls back from bwrap to uid.
Answers are refused before they are parsed when over :data:`MAX_ANSWER` bytes or
:data:`MAX_ELEMENTS` JSON values.

Original toolbox: none (the toolbox has no grader).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import select
import shutil
import signal
import site
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import navbook
from navbook.grading import sandbox_worker
from navbook.grading.sandbox_worker import decode, encode

__all__ = ["ISOLATIONS", "Limits", "WorkerFailure", "StudentError", "ImportFailed",
           "WorkerTimeout", "SandboxFailure", "Worker", "detect_isolation",
           "isolation_description", "hidden_from_workers", "parallel_map"]

ISOLATIONS = ("bwrap", "uid", "none")
WORKER_FILE = Path(sandbox_worker.__file__).resolve()
NAVBOOK_DIR = Path(navbook.__file__).resolve().parent
MAX_ANSWER = 16 * 2**20  # bytes of one answer line, refused before it is parsed
MAX_ELEMENTS = 200_000  # JSON values ("[", "{", ",") in one answer, counted before parsing
SHM_SIZE = 8 * 2**20  # bytes of the sandbox's /dev/shm (bwrap)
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
    memory: int = 2**30  # bytes of the worker's memory cgroup, where there is one (tmpfs
    #                      files, memfds and shared memory count, unlike RLIMIT_AS)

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


class SandboxFailure(WorkerFailure):
    """The sandbox itself failed before any of the student's code ran: the grader's fault
    (a container that refuses a mount, an interpreter the sandbox cannot run), never the
    student's. :meth:`Worker.start` falls back to the next isolation where there is one."""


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
_BROKEN: set[str] = set()  # isolations whose sandbox failed at run time in this process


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


# ------------------------------------------------------------------ seccomp (libseccomp)
# Denied in every sandboxed worker (bwrap: bwrap --seccomp; uid: loaded before exec):
# debugging other processes, mounts and new namespaces, kernel attack surface (bpf,
# io_uring, perf, keyrings, userfaultfd, modules), memory outside RLIMIT_AS (memfd,
# SysV and POSIX message queues / shared memory) and every socket (no network, no
# abstract unix sockets of the host's network namespace).
DENIED_SYSCALLS: dict[str, int] = {
    **{n: errno.EPERM for n in (
        "ptrace", "process_vm_readv", "process_vm_writev", "mount", "umount2", "pivot_root",
        "chroot", "unshare", "setns", "bpf", "perf_event_open", "keyctl", "add_key",
        "request_key", "userfaultfd", "kexec_load", "kexec_file_load", "init_module",
        "finit_module", "delete_module", "open_by_handle_at", "name_to_handle_at", "fsopen",
        "fsconfig", "fsmount", "fspick", "move_mount", "open_tree", "mount_setattr",
        "quotactl", "swapon", "swapoff", "reboot", "syslog", "acct", "iopl", "ioperm",
        "memfd_create", "memfd_secret", "shmget", "msgget", "semget", "mq_open",
        "io_uring_setup", "io_uring_enter", "io_uring_register", "personality")},
    "socket": errno.EACCES,
    "clone3": errno.ENOSYS,  # its flags are out of reach of a filter: libc falls back to clone
}
# clone() with any of these flags (a new namespace) is denied as well
CLONE_NEW_FLAGS = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000, 0x20000000,
                   0x40000000)  # NEWNS, NEWCGROUP, NEWUTS, NEWIPC, NEWUSER, NEWPID, NEWNET
_SECCOMP: dict[str, Any] = {}


def _libseccomp() -> Any:
    """``(lib, ctx)``: libseccomp (ctypes) and the filter, built once; ``None`` if absent."""
    if "ctx" in _SECCOMP:
        return _SECCOMP["ctx"]
    _SECCOMP["ctx"] = None
    if not sys.platform.startswith("linux"):
        return None
    import ctypes
    import ctypes.util

    try:
        lib = ctypes.CDLL(ctypes.util.find_library("seccomp") or "libseccomp.so.2",
                          use_errno=True)
    except OSError:
        return None

    class ArgCmp(ctypes.Structure):
        _fields_ = [("arg", ctypes.c_uint), ("op", ctypes.c_int),
                    ("datum_a", ctypes.c_uint64), ("datum_b", ctypes.c_uint64)]

    lib.seccomp_init.restype = ctypes.c_void_p
    lib.seccomp_init.argtypes = [ctypes.c_uint32]
    lib.seccomp_syscall_resolve_name.restype = ctypes.c_int
    lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    lib.seccomp_rule_add_array.restype = ctypes.c_int
    lib.seccomp_rule_add_array.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int,
                                           ctypes.c_uint, ctypes.POINTER(ArgCmp)]
    lib.seccomp_export_bpf.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    allow, masked_eq = 0x7FFF0000, 7  # SCMP_ACT_ALLOW, SCMP_CMP_MASKED_EQ
    ctx = lib.seccomp_init(allow)
    if not ctx:
        return None
    for name, err in DENIED_SYSCALLS.items():
        nr = lib.seccomp_syscall_resolve_name(name.encode())
        if nr >= 0:  # unknown on this architecture: nothing to deny
            rc = lib.seccomp_rule_add_array(ctx, 0x00050000 | err, nr, 0, None)
            if rc < 0:
                return None
    nr = lib.seccomp_syscall_resolve_name(b"clone")
    for flag in CLONE_NEW_FLAGS:
        cmp = ArgCmp(0, masked_eq, flag, flag)
        if lib.seccomp_rule_add_array(ctx, 0x00050000 | errno.EPERM, nr, 1,
                                      ctypes.byref(cmp)) < 0:
            return None
    _SECCOMP["ctx"] = (lib, ctx)
    return _SECCOMP["ctx"]


def seccomp_bpf() -> bytes | None:
    """The filter as a BPF program (what ``bwrap --seccomp FD`` reads), or ``None``."""
    if "bpf" not in _SECCOMP:
        _SECCOMP["bpf"] = None
        got = _libseccomp()
        if got is not None:
            lib, ctx = got
            r, w = os.pipe()
            try:
                ok = lib.seccomp_export_bpf(ctx, w) == 0
                os.close(w)
                w = -1
                data = b""
                while ok:
                    chunk = os.read(r, 65536)
                    if not chunk:
                        break
                    data += chunk
                _SECCOMP["bpf"] = data if ok and data else None
            finally:
                os.close(r)
                if w >= 0:
                    os.close(w)
    return _SECCOMP["bpf"]


# ------------------------------------------------------------------ namespaces (uid fallback)
CLONE_NEWNS, CLONE_NEWIPC, CLONE_NEWNET = 0x00020000, 0x08000000, 0x40000000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC = 1, 2, 4, 8
MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = 32, 4096, 16384, 1 << 18


def _libc() -> Any:
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.mount.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                           ctypes.c_ulong, ctypes.c_char_p]
    libc.unshare.argtypes = [ctypes.c_int]
    return libc


def _can_unshare(flag: int) -> bool:
    """Whether this (root) process may create the namespace ``flag`` (tried in a fork)."""
    key = f"unshare:{flag}"
    if key not in _PROBES:
        ok = False
        if _is_root() and sys.platform.startswith("linux"):
            with contextlib.suppress(Exception):
                libc = _libc()
                pid = os.fork()
                if pid == 0:  # pragma: no cover - the child
                    code = 1
                    try:
                        if libc.unshare(flag) == 0:
                            code = 0
                            if flag == CLONE_NEWNS and libc.mount(
                                    None, b"/", None, MS_REC | MS_PRIVATE, None) != 0:
                                code = 1
                    finally:
                        os._exit(code)
                ok = os.waitpid(pid, 0)[1] == 0
        _PROBES[key] = ok
    return _PROBES[key]


_HIDDEN_EXTRA: list[str] = []


@contextlib.contextmanager
def hidden_from_workers(*paths: str | os.PathLike[str]) -> Any:
    """Keep ``paths`` (a batch's folder of original submissions) out of every worker's reach
    while the block runs: bubblewrap never shows them; under the uid fallback they are
    covered in the worker's mount namespace, or, where the grader cannot create one, their
    permissions for other users are removed meanwhile (and restored)."""
    added = [os.path.realpath(p) for p in paths]
    _HIDDEN_EXTRA.extend(added)
    restore: list[tuple[str, int]] = []
    try:
        if _is_root() and not _can_unshare(CLONE_NEWNS):
            for p in added:
                with contextlib.suppress(OSError):
                    mode = os.stat(p).st_mode & 0o7777
                    if mode & 0o077:
                        import atexit

                        os.chmod(p, mode & ~0o077)
                        restore.append((p, mode))
                        atexit.register(_chmod_quietly, p, mode)  # if the block never ends
        yield
    finally:
        for p, mode in restore:
            with contextlib.suppress(OSError):
                os.chmod(p, mode)
        for p in added:
            with contextlib.suppress(ValueError):
                _HIDDEN_EXTRA.remove(p)


def _chmod_quietly(path: str, mode: int) -> None:
    with contextlib.suppress(OSError):
        os.chmod(path, mode)


@dataclass
class _Plan:
    """What the uid fallback's pre-exec step does as root before dropping to ``uid``."""

    uid: int | None
    rlimits: dict[str, int]
    unshare: int = 0
    binds: list[tuple[str, str]] = field(default_factory=list)  # (source, mount point)
    hide: list[str] = field(default_factory=list)  # covered by an empty read-only tmpfs
    scratch: list[tuple[str, str]] = field(default_factory=list)  # (path, tmpfs options)
    seccomp: bool = False
    cgroup: str | None = None  # cgroup.procs of the worker's memory cgroup


def _preexec(plan: _Plan) -> Any:
    lib_ctx = _libseccomp() if plan.seccomp else None
    if plan.seccomp and lib_ctx is None:
        raise SandboxFailure("libseccomp is not available")
    libc = _libc() if (plan.unshare or plan.binds or plan.hide) else None

    def run() -> None:
        import resource

        os.setsid()
        if plan.cgroup is not None:  # before anything is allocated: all of it counts
            with open(plan.cgroup, "w", encoding="ascii") as fh:
                fh.write(str(os.getpid()))
        with contextlib.suppress(Exception):  # die with the grader (Linux)
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        for name, v in plan.rlimits.items():
            res = getattr(resource, name, None)
            if res is not None:
                with contextlib.suppress(ValueError, OSError):
                    resource.setrlimit(res, (v, v))
        if libc is not None:
            for flag in (CLONE_NEWNET, CLONE_NEWIPC, CLONE_NEWNS):
                if plan.unshare & flag and libc.unshare(flag) != 0:
                    raise OSError("unshare failed")
            if plan.unshare & CLONE_NEWNS:
                if libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None) != 0:
                    raise OSError("cannot make the mounts private")
                for src, dst in plan.binds:
                    if libc.mount(src.encode(), dst.encode(), None, MS_BIND | MS_REC,
                                  None) != 0 or libc.mount(
                            None, dst.encode(), None,
                            MS_BIND | MS_REMOUNT | MS_RDONLY | MS_NOSUID | MS_NODEV, None) != 0:
                        raise OSError(f"cannot bind {src}")
                for h in plan.hide:
                    if not os.path.isdir(h):  # gone meanwhile: nothing left to cover
                        continue
                    if libc.mount(b"tmpfs", h.encode(), b"tmpfs",
                                  MS_RDONLY | MS_NOSUID | MS_NODEV | MS_NOEXEC,
                                  b"size=4k,mode=000") != 0:
                        raise OSError(f"cannot hide {h}")
                for h, opts in plan.scratch:
                    if libc.mount(b"tmpfs", h.encode(), b"tmpfs",
                                  MS_NOSUID | MS_NODEV | MS_NOEXEC, opts.encode()) != 0:
                        raise OSError(f"cannot mount {h}")
        if plan.uid is not None:
            os.setgroups([])
            os.setgid(plan.uid)
            os.setuid(plan.uid)
        if lib_ctx is not None:
            lib, ctx = lib_ctx
            if lib.seccomp_load(ctx) != 0:
                raise OSError("cannot load the seccomp filter")
    return run


# ------------------------------------------------------------------ memory cgroups
_CGROUP: dict[str, Any] = {}


def _cgroup_base() -> tuple[str, str] | None:
    """``(folder, "v2" | "v1")``: where this process may create memory cgroups, or ``None``.

    Tried once: a child of this process's own memory cgroup (v2, enabling the memory
    controller for children if needed; else v1's memory hierarchy) whose limit can be set.
    """
    if "base" in _CGROUP:
        return _CGROUP["base"]
    _CGROUP["base"] = None
    if not sys.platform.startswith("linux"):
        return None
    try:
        with open("/proc/self/cgroup", encoding="ascii") as fh:
            lines = [line.strip().split(":", 2) for line in fh]
    except OSError:
        return None
    cands = []
    for _, ctrl, path in (x for x in lines if len(x) == 3):
        if ctrl == "" and os.path.isfile("/sys/fs/cgroup/cgroup.controllers"):
            cands.append((f"/sys/fs/cgroup{path.rstrip('/')}", "v2"))
        elif "memory" in ctrl.split(","):
            cands.append((f"/sys/fs/cgroup/memory{path.rstrip('/')}", "v1"))
    for base, ver in sorted(cands, key=lambda c: c[1] != "v2"):
        probe = os.path.join(base, f"navbook-probe-{os.getpid()}")
        try:
            if ver == "v2":
                with contextlib.suppress(OSError), open(
                        os.path.join(base, "cgroup.subtree_control"), "w") as fh:
                    fh.write("+memory")
            os.mkdir(probe)
        except OSError:
            continue
        try:
            limit = "memory.max" if ver == "v2" else "memory.limit_in_bytes"
            with open(os.path.join(probe, limit), "w", encoding="ascii") as fh:
                fh.write(str(2**30))
            _CGROUP["base"] = (base, ver)
        except OSError:
            pass
        finally:
            with contextlib.suppress(OSError):
                os.rmdir(probe)
        if _CGROUP["base"]:
            break
    return _CGROUP["base"]


def _make_cgroup(limit: int) -> str | None:
    """A fresh memory cgroup limited to ``limit`` bytes (no swap beyond it); its folder."""
    got = _cgroup_base()
    if got is None:
        return None
    base, ver = got
    _CGROUP["n"] = _CGROUP.get("n", 0) + 1
    d = os.path.join(base, f"navbook-{os.getpid()}-{_CGROUP['n']}")
    try:
        os.mkdir(d)
        if ver == "v2":
            files = [("memory.max", limit), ("memory.swap.max", 0)]
        else:
            files = [("memory.limit_in_bytes", limit), ("memory.memsw.limit_in_bytes", limit)]
        for i, (name, value) in enumerate(files):
            try:
                with open(os.path.join(d, name), "w", encoding="ascii") as fh:
                    fh.write(str(value))
            except OSError:
                if i == 0:  # the limit itself is required, the swap one is not everywhere
                    raise
    except OSError:
        with contextlib.suppress(OSError):
            os.rmdir(d)
        return None
    return d


def _remove_cgroup(d: str) -> None:
    """Kill whatever is left in cgroup ``d`` and remove it."""
    for _ in range(100):
        try:
            with open(os.path.join(d, "cgroup.procs"), encoding="ascii") as fh:
                pids = [int(x) for x in fh.read().split()]
        except (OSError, ValueError):
            pids = []
        for pid in pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        try:
            os.rmdir(d)
            return
        except FileNotFoundError:
            return
        except OSError:
            time.sleep(0.02)


def _probe(cmd: list[str], uid: int | None, key: str) -> bool:
    if key not in _PROBES:
        try:
            r = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, timeout=60,
                               preexec_fn=_preexec(_Plan(uid, {}))
                               if os.name == "posix" else None)
            _PROBES[key] = r.returncode == 0
        except (OSError, subprocess.SubprocessError):
            _PROBES[key] = False
    return _PROBES[key]


def probe_isolation(isolation: str) -> bool:
    """Whether a worker started exactly as grading starts it (the same command, mounts,
    filter and limits) imports a module and answers a call under ``isolation``."""
    key = f"worker:{isolation}"
    if key not in _PROBES:
        ok = False
        with contextlib.suppress(Exception, WorkerFailure), tempfile.TemporaryDirectory(
                prefix="navbook-probe-") as d:
            os.chmod(d, 0o711)
            root = Path(d) / "sub"
            root.mkdir(mode=0o755)
            os.chmod(root, 0o755)
            f = root / "ex00_probe.py"
            f.write_text("import numpy as np\n\ndef probe(a):\n    return np.asarray(a) + 1\n",
                         encoding="utf-8")
            os.chmod(f, 0o644)
            w = Worker(file=f, root=root, key="ex00_probe", functions=("probe",),
                       isolation=isolation, fallback=False)
            try:
                w.start(60)
                value, _, _ = w.call("probe", ([1.0, 2.0],), {}, 60, "the probe")
                ok = [float(v) for v in value] == [2.0, 3.0]
            finally:
                w.close()
        _PROBES[key] = ok
    return _PROBES[key]


def bwrap_available() -> bool:
    """Whether bubblewrap exists and runs a worker here (the worker's exact command)."""
    exe = shutil.which("bwrap")
    if exe is None or not sys.platform.startswith("linux") or "bwrap" in _BROKEN:
        return False
    uid = sandbox_uid() if _is_root() else None
    if not _probe([exe, "--ro-bind", "/", "/", "--unshare-all", "--die-with-parent",
                   "--uid", str(INNER_UID), "--gid", str(INNER_UID), "true"], uid, "bwrap"):
        return False
    return probe_isolation("bwrap")


def detect_isolation() -> str:
    """``"bwrap"``, ``"uid"`` or ``"none"``: the best isolation that works here.

    Each is tried with a real worker (see :func:`probe_isolation`): a container whose
    ``/proc`` bubblewrap cannot mount falls back to the uid fallback.
    ``NAVBOOK_GRADE_ISOLATION`` forces one (the tests use it to exercise each).
    """
    forced = os.environ.get("NAVBOOK_GRADE_ISOLATION")
    if forced:
        if forced not in ISOLATIONS:
            raise ValueError(f"NAVBOOK_GRADE_ISOLATION must be one of {', '.join(ISOLATIONS)}")
        return forced
    if bwrap_available():
        return "bwrap"
    if _is_root() and os.name == "posix" and "uid" not in _BROKEN and probe_isolation("uid"):
        return "uid"
    return "none"


def isolation_description(isolation: str) -> str:
    return {
        "bwrap": "sandboxed with bubblewrap (no network, read-only system, only the "
                 "submission's folder visible, navbook hidden, unprivileged uid, seccomp, "
                 "rlimits)",
        "uid": "sandboxed as an unprivileged user with seccomp and rlimits (bubblewrap "
               "unavailable: no sockets; navbook, the other submissions and the results "
               "hidden by a mount namespace where root may create one, by file permissions "
               "otherwise)",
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


def _system_site_dirs() -> list[str]:
    """Every site-packages/dist-packages of this Python version's usual installations (to
    hide them: a submission gets numpy alone)."""
    v = f"{sys.version_info.major}.{sys.version_info.minor}"
    out = list(_site_dirs())
    pre = _prefix_of(os.path.realpath(sys.executable))
    for d in (f"{pre}/lib/python{v}/site-packages", "/usr/lib/python3/dist-packages",
              f"/usr/lib/python{v}/dist-packages", f"/usr/lib/python{v}/site-packages",
              f"/usr/local/lib/python{v}/dist-packages",
              f"/usr/local/lib/python{v}/site-packages"):
        if os.path.isdir(d) and os.path.realpath(d) not in out:
            out.append(os.path.realpath(d))
    return out


# what a submission's worker may import from site-packages: numpy, and scipy, which the
# exercises' independent solutions use (the exercises' forbidden packages stay out)
RUNTIME_PACKAGES = ("numpy", "numpy.libs", "scipy", "scipy.libs")


def _runtime_entries(allow_navbook: bool,
                     blocked: tuple[str, ...] = ()) -> list[tuple[str, str]]:
    """``(real path, name)`` of the site-packages entries a worker gets: numpy and scipy
    (and their bundled libraries) only; with ``allow_navbook`` (navbook's own tests) every
    entry."""
    import importlib.util

    spec = importlib.util.find_spec("numpy")
    if spec is None or not spec.submodule_search_locations:
        raise SandboxFailure("numpy is not installed")
    site_dir = os.path.dirname(os.path.realpath(list(spec.submodule_search_locations)[0]))
    if allow_navbook:
        return [(d, f"all{i}") for i, d in enumerate(_site_dirs())]
    out = []
    for name in RUNTIME_PACKAGES:
        if name.split(".")[0] in blocked and name.split(".")[0] != "numpy":
            continue
        p = os.path.join(site_dir, name)
        if os.path.isdir(p):
            out.append((os.path.realpath(p), name))
    return out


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
    raise SandboxFailure("no Python interpreter that the sandbox user can run was found "
                         "(the grader's own lives where unprivileged users cannot read)")


def _prefix_of(python: str) -> str:
    p = Path(python)
    return str(p.parent.parent)  # .../bin/python3.11 -> ...


_RUNTIME: dict[str, Path] = {}


def _runtime_dir() -> Path:
    """A folder every user can traverse, made once per grading process: mount points for
    the interpreter and numpy (uid fallback with a mount namespace) and a copy of the
    worker script."""
    d = _RUNTIME.get("dir")
    if d is None or not d.is_dir():
        import atexit

        d = Path(tempfile.mkdtemp(prefix="navbook-runtime-"))
        os.chmod(d, 0o755)
        for sub in ("python", "site", "allowed"):
            (d / sub).mkdir(mode=0o755)
            os.chmod(d / sub, 0o755)
        shutil.copyfile(WORKER_FILE, d / "worker.py")
        os.chmod(d / "worker.py", 0o644)
        _RUNTIME["dir"] = d
        atexit.register(shutil.rmtree, d, True)
    return d


def _bwrap_supports(option: str) -> bool:
    key = f"bwrap-option:{option}"
    if key not in _PROBES:
        try:
            r = subprocess.run([shutil.which("bwrap") or "bwrap", "--help"],
                               capture_output=True, text=True, timeout=30)
            _PROBES[key] = option in r.stdout + r.stderr
        except (OSError, subprocess.SubprocessError):
            _PROBES[key] = False
    return _PROBES[key]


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
    fallback: bool = True  # on a sandbox failure, try the next isolation
    fell_back: str = ""  # why the isolation changed (empty: it did not)
    _fds: list[int] = field(default_factory=list)
    _plan: _Plan | None = None
    cgroup: str | None = None  # the worker's memory cgroup folder, while it runs

    # -- building the command
    def _config(self, inner_file: str, front: list[str], path: list[str]) -> dict[str, Any]:
        return {"file": inner_file, "key": self.key, "functions": list(self.functions),
                "path": path, "front_path": front,
                "allow_navbook": self.allow_navbook, "blocked": list(self.blocked),
                "allowed": ["navbook", *self.allowed] if self.allowed_dir else [],
                "rlimits": self.limits.rlimits(self.uid is not None)}

    def _src(self, path: str, name: str) -> str:
        """Where bubblewrap finds ``path``: itself, or (root grader with a mount namespace)
        a mount point in the runtime folder that this process binds it on before dropping
        privileges, so that a private folder (a pyenv under /root, a checkout in a 0700
        folder) still reaches the sandbox."""
        assert self._plan is not None
        if not self._plan.unshare & CLONE_NEWNS:
            return path
        mp = _runtime_dir() / "mnt" / name
        if not mp.exists():
            mp.parent.mkdir(mode=0o755, exist_ok=True)
            os.chmod(mp.parent, 0o755)
            if os.path.isdir(path):
                mp.mkdir(mode=0o755, exist_ok=True)  # parallel graders may race here
            else:
                mp.touch(mode=0o644)
            os.chmod(mp, 0o755 if mp.is_dir() else 0o644)
        self._plan.binds.append((path, str(mp)))
        return str(mp)

    def _command(self) -> tuple[list[str], dict[str, str]]:
        """The command and its environment; sets :attr:`_plan` and the fds to pass."""
        rl = self.limits.rlimits(self.uid is not None)
        env = {"PATH": "/usr/bin:/bin", "HOME": "/tmp", "LANG": "C.UTF-8",
               "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "MPLBACKEND": "Agg"}
        if self.isolation == "bwrap":
            self._plan = _Plan(self.uid, rl)
            if self.uid is not None and _can_unshare(CLONE_NEWNS):
                self._plan.unshare = CLONE_NEWNS
            return self._bwrap_command(), env
        if self.isolation == "uid":
            return self._uid_command(env, rl), env
        self._plan = _Plan(None, rl)
        front = [str(self.root)] + \
            ([str(NAVBOOK_DIR.parent)] if self.allow_navbook else []) + \
            ([str(self.allowed_dir)] if self.allowed_dir and not self.allow_navbook else [])
        cfg = self._config(str(self.file), front, _site_dirs())
        python = os.path.realpath(sys.executable)
        return [python, "-I", "-S", "-B", str(WORKER_FILE), json.dumps(cfg)], env

    def _uid_command(self, env: dict[str, str], rl: dict[str, int]) -> list[str]:
        """The uid fallback: root creates a network, an IPC and a mount namespace where it
        may, binds the interpreter and numpy at neutral paths, covers navbook, every
        site-packages and the hidden folders, then drops to the sandbox uid and loads the
        seccomp filter."""
        plan = _Plan(self.uid, rl,
                     seccomp=self.uid is not None and _libseccomp() is not None)
        rt = _runtime_dir()
        worker = str(rt / "worker.py")
        front = [str(self.root)] + \
            ([str(NAVBOOK_DIR.parent)] if self.allow_navbook else []) + \
            ([str(self.allowed_dir)] if self.allowed_dir and not self.allow_navbook else [])
        for flag in (CLONE_NEWNET, CLONE_NEWIPC):
            if self.uid is not None and _can_unshare(flag):
                plan.unshare |= flag
        if self.uid is not None and _can_unshare(CLONE_NEWNS):
            plan.unshare |= CLONE_NEWNS
            real = os.path.realpath(sys.executable)
            prefix = _prefix_of(real)
            inner_py = rt / "python"
            plan.binds.append((prefix, str(inner_py)))
            python = str(inner_py / os.path.relpath(real, prefix))
            env["LD_LIBRARY_PATH"] = str(inner_py / "lib")
            path = []
            for src, name in _runtime_entries(self.allow_navbook, self.blocked):
                mp = rt / "site" / name
                if not mp.exists():
                    mp.mkdir(mode=0o755, exist_ok=True)
                    os.chmod(mp, 0o755)
                plan.binds.append((src, str(mp)))
                if name.startswith("all"):
                    path.append(str(mp))
            if os.path.isdir("/dev/shm"):  # sized, private, gone with the worker
                plan.scratch.append(("/dev/shm", f"size={SHM_SIZE},mode=1777"))
            if not self.allow_navbook:
                path.append(str(rt / "site"))
                v = f"python{sys.version_info.major}.{sys.version_info.minor}"
                inner_site = inner_py / "lib" / v / "site-packages"
                hide = [*_system_site_dirs(), str(NAVBOOK_DIR), *_HIDDEN_EXTRA]
                repo = NAVBOOK_DIR.parent
                if (repo / "pyproject.toml").is_file() and len(repo.parts) > 2:
                    hide.append(str(repo))  # an editable install's checkout (tests, source)
                hide += _package_dirs([b for b in self.blocked if b != "navbook"])
                root = os.path.realpath(self.root)
                keep = [root, str(rt)] + ([os.path.realpath(self.allowed_dir)]
                                          if self.allowed_dir else [])
                for h in sorted(set(hide), key=len):
                    # never cover the submission, the runtime or the allowed copies; a
                    # folder inside one already covered is gone with it
                    if os.path.isdir(h) and not any(k == h or k.startswith(h + "/")
                                                    for k in keep) and not any(
                            h == c or h.startswith(c + "/") for c in plan.hide):
                        plan.hide.append(h)
                if os.path.isdir(os.path.join(prefix, "lib", v, "site-packages")):
                    plan.hide.append(str(inner_site))  # inside the bind: after it
        else:
            python = _worker_python(self.uid)
            path = _site_dirs()
        self._plan = plan
        cfg = self._config(str(self.file), front, path)
        return [python, "-I", "-S", "-B", worker, json.dumps(cfg)]

    def _bwrap_command(self) -> list[str]:
        rel = self.file.relative_to(self.root)
        inner_sub = "/submission"
        front = [inner_sub] + (["/opt/navbook-lib"] if self.allow_navbook else []) + \
            (["/opt/navbook-allowed"] if self.allowed_dir and not self.allow_navbook else [])
        v = f"python{sys.version_info.major}.{sys.version_info.minor}"
        real = os.path.realpath(sys.executable)
        prefix = _prefix_of(real)
        path: list[str] = []
        cmd = [shutil.which("bwrap") or "bwrap", "--unshare-all", "--die-with-parent",
               "--new-session", "--uid", str(INNER_UID), "--gid", str(INNER_UID),
               "--cap-drop", "ALL", "--disable-userns", "--clearenv",
               "--setenv", "PATH", "/usr/bin:/bin", "--setenv", "HOME", "/tmp",
               "--setenv", "LANG", "C.UTF-8", "--setenv", "OPENBLAS_NUM_THREADS", "1",
               "--setenv", "OMP_NUM_THREADS", "1", "--setenv", "MKL_NUM_THREADS", "1",
               "--setenv", "MPLBACKEND", "Agg"]
        if _bwrap_supports("--disable-userns"):  # bubblewrap >= 0.8
            cmd.insert(2, "--unshare-user")  # what --disable-userns needs
        else:
            cmd.remove("--disable-userns")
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
        # the interpreter at a neutral path (see _src: it may live in a private folder)
        if any(prefix == b or prefix.startswith(b + "/") for b in binds):
            python, inner_prefix = real, prefix
        else:
            inner_prefix = "/opt/navbook-python"
            cmd += ["--ro-bind", self._src(prefix, "python"), inner_prefix,
                    "--setenv", "LD_LIBRARY_PATH", f"{inner_prefix}/lib"]
            python = inner_prefix + "/" + os.path.relpath(real, prefix)
        # numpy alone of site-packages, at a neutral path; every installed site-packages
        # that the binds above expose is covered
        for src, name in _runtime_entries(self.allow_navbook, self.blocked):
            cmd += ["--ro-bind", self._src(src, f"site-{name}"), f"/opt/navbook-site/{name}"]
            if name.startswith("all"):
                path.append(f"/opt/navbook-site/{name}")
        if not self.allow_navbook:
            path.append("/opt/navbook-site")
        hidden = []
        for d in _system_site_dirs():
            inner = d if d != prefix and not d.startswith(prefix + "/") else \
                inner_prefix + d[len(prefix):]
            if any(inner.startswith(b + "/") for b in [*binds, inner_prefix]):
                hidden.append(inner)
        inner_site = f"{inner_prefix}/lib/{v}/site-packages"
        if os.path.isdir(os.path.join(prefix, "lib", v, "site-packages")):
            hidden.append(inner_site)
        covered: list[str] = []
        for h in sorted(set(hidden), key=len):
            if not any(h == c or h.startswith(c + "/") for c in covered):
                covered.append(h)
                cmd += ["--tmpfs", h]
        cmd += ["--proc", "/proc", "--dev", "/dev",
                "--size", str(SHM_SIZE), "--tmpfs", "/dev/shm",
                "--ro-bind", str(self.root), inner_sub,
                "--ro-bind", str(_runtime_dir() / "worker.py"), "/opt/navbook-grader/worker.py"]
        if self.allow_navbook:
            cmd += ["--ro-bind", self._src(str(NAVBOOK_DIR), "navbook"),
                    "/opt/navbook-lib/navbook"]
        elif self.allowed_dir is not None:
            cmd += ["--ro-bind", str(self.allowed_dir), "/opt/navbook-allowed"]
        bpf = seccomp_bpf()
        if bpf is not None:
            r, w = os.pipe()
            os.write(w, bpf)
            os.close(w)
            self._fds.append(r)
            cmd += ["--seccomp", str(r)]
        cfg = self._config(f"{inner_sub}/{rel.as_posix()}", front, path)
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
        SandboxFailure
            If the sandbox failed before the worker's own code ran (the grader's fault), in
            this isolation and in every one it could fall back to.
        WorkerFailure
            If the worker did not get ready within ``timeout`` s or died.
        """
        end = time.monotonic() + timeout
        while True:
            try:
                self._start(max(end - time.monotonic(), 1.0))
                return
            except SandboxFailure as exc:
                nxt = {"bwrap": "uid"}.get(self.isolation)
                _BROKEN.add(self.isolation)
                if not self.fallback or nxt is None or not _is_root():
                    raise
                self.fell_back = (f"the {self.isolation} sandbox failed ({exc}); fell back "
                                  f"to {nxt}")
                self.isolation = nxt

    def _start(self, timeout: float) -> None:
        self.uid = sandbox_uid() if (_is_root() and self.isolation in ("bwrap", "uid")) else None
        if self.uid is not None and self.isolation == "uid":
            # the student's staged folder and the exercise's allowed navbook copies: this
            # uid's alone while it runs (a parallel classmate's ex01 must not read ex06's
            # copy of navbook.geometry, its oracle)
            for d in (self.root, self.allowed_dir):
                if d is not None:
                    with contextlib.suppress(OSError):
                        os.chown(d, self.uid, self.uid)
                        os.chmod(d, 0o700)
        self._fds = []
        try:
            cmd, env = self._command()
            if os.name != "posix":
                env = {**os.environ, **env}
            cwd = "/" if self.isolation == "bwrap" else str(self.file.parent)
            kw: dict[str, Any] = {}
            if os.name == "posix":
                assert self._plan is not None
                if self.isolation in ("bwrap", "uid"):
                    self.cgroup = _make_cgroup(self.limits.memory)
                    if self.cgroup is not None:
                        self._plan.cgroup = os.path.join(self.cgroup, "cgroup.procs")
                kw["preexec_fn"] = _preexec(self._plan)
                kw["pass_fds"] = tuple(self._fds)
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.DEVNULL, env=env, cwd=cwd,
                                         close_fds=True, **kw)
        except SandboxFailure:
            raise
        except (OSError, subprocess.SubprocessError) as exc:
            self.close()
            raise SandboxFailure(f"it could not be started: {str(exc)[:200]}") from None
        finally:
            for fd in self._fds:
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._fds = []
        try:
            first = self._read(time.monotonic() + min(timeout, 30.0), "starting")
        except WorkerFailure as exc:
            self.close()
            why = "did not start in time" if isinstance(exc, WorkerTimeout) else \
                f"ended before the worker started (exit code {self.exit_code})"
            raise SandboxFailure(f"the {self.isolation} sandbox {why}") from None
        if first.get("started") is not True:
            self.close()
            raise SandboxFailure("the worker sent a malformed first message")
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
        # a cheap upper bound of the values the line would parse into (arrays travel as one
        # base64 string): 15 M "[0]" would cost gigabytes of Python lists
        if line.count(b"[") + line.count(b"{") + line.count(b",") > MAX_ELEMENTS:
            self.close()
            raise WorkerFailure(f"the answer while {doing} held more than {MAX_ELEMENTS} "
                                "values (return numpy arrays for bulk data)")
        try:
            msg = json.loads(line.decode("utf-8"))
        except (ValueError, RecursionError):  # bad UTF-8, bad JSON, a huge int
            msg = None
        if not isinstance(msg, dict):
            self.close()
            raise WorkerFailure(f"a malformed answer while {doing}")
        return msg

    def call(self, fn: str, args: tuple[Any, ...], kwargs: dict[str, Any],
             timeout: float, case: object) -> tuple[Any, str, float]:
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
        if self.cgroup is not None:
            _remove_cgroup(self.cgroup)
            self.cgroup = None
        if self.uid is not None:
            kill_uid(self.uid)
            if self.isolation == "uid":  # no private /tmp: remove what the uid left there
                remove_uid_files(self.uid)
                remove_uid_ipc(self.uid)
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


def remove_uid_ipc(uid: int) -> int:
    """Remove the System V shared memory segments, message queues and semaphore sets that
    ``uid`` owns or created (the uid fallback without an IPC namespace: they would outlive
    the worker); returns how many were removed."""
    if uid == 0 or uid == os.getuid() or not sys.platform.startswith("linux"):
        return 0
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    n = 0
    for kind, ctl in (("shm", libc.shmctl), ("msg", libc.msgctl), ("sem", libc.semctl)):
        try:
            with open(f"/proc/sysvipc/{kind}", encoding="ascii", errors="replace") as fh:
                rows = [line.split() for line in fh]
        except OSError:
            continue
        if not rows:
            continue
        head = rows[0]
        try:
            cols = [head.index("uid"), head.index("cuid")]
        except ValueError:
            continue
        for r in rows[1:]:
            with contextlib.suppress(IndexError, ValueError):
                if any(int(r[c]) == uid for c in cols):
                    args = (int(r[1]), 0, 0) if kind == "sem" else (int(r[1]), 0, None)
                    if ctl(*args) == 0:  # IPC_RMID
                        n += 1
    return n


# ------------------------------------------------------------------ parallel grading
def grading_jobs(n: int) -> int:
    """How many submissions to grade at once: ``NAVBOOK_GRADE_JOBS``, else the cores (one
    where a fixed ``NAVBOOK_SANDBOX_UID`` would make parallel graders share one uid)."""
    env = os.environ.get("NAVBOOK_GRADE_JOBS")
    if env:
        jobs = max(1, int(env))
    elif os.environ.get("NAVBOOK_SANDBOX_UID") or not hasattr(os, "fork"):
        jobs = 1
    else:
        jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
            (os.cpu_count() or 1)
    return max(1, min(jobs, n))


def parallel_map(fn: Any, items: list[Any], jobs: int | None = None) -> list[Any]:
    """``[fn(item) ...]``, computed in up to ``jobs`` forked grader processes.

    Each process has its own pid, hence its own sandbox uid (:func:`sandbox_uid`), and kills
    only its own workers. An exception raised by ``fn`` is returned in the item's place (the
    caller re-raises it: it costs that item only); a process that dies gives a
    ``RuntimeError``. With one job, or where ``fork`` is missing, runs here, in order.
    """
    import pickle

    jobs = grading_jobs(len(items)) if jobs is None else max(1, min(jobs, len(items)))
    if jobs <= 1 or not hasattr(os, "fork"):
        out = []
        for it in items:
            try:
                out.append(fn(it))
            except Exception as exc:  # noqa: BLE001 - returned to the caller
                out.append(exc)
        return out
    if _is_root():
        _runtime_dir()  # made once, before the forks share it
    results: list[Any] = [None] * len(items)
    running: dict[int, tuple[int, int, bytearray]] = {}  # pid -> (index, fd, data)
    todo = list(range(len(items)))
    while todo or running:
        while todo and len(running) < jobs:
            i = todo.pop(0)
            r, w = os.pipe()
            pid = os.fork()
            if pid == 0:  # pragma: no cover - the child grader
                code = 0
                try:
                    os.close(r)
                    with contextlib.suppress(Exception):
                        import ctypes

                        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # die with the parent
                    try:
                        res: Any = fn(items[i])
                    except Exception as exc:  # noqa: BLE001 - returned to the parent
                        res = exc
                    try:
                        data = pickle.dumps(res)
                    except Exception as exc:  # noqa: BLE001
                        data = pickle.dumps(RuntimeError(f"unpicklable result: {exc}"))
                    with os.fdopen(w, "wb") as fh:
                        fh.write(data)
                except BaseException:  # noqa: B036
                    code = 1
                finally:
                    os._exit(code)
            os.close(w)
            running[pid] = (i, r, bytearray())
        fds = {v[1]: pid for pid, v in running.items()}
        ready, _, _ = select.select(list(fds), [], [], 1.0)
        for fd in ready:
            pid = fds[fd]
            i, _, buf = running[pid]
            chunk = os.read(fd, 1 << 20)
            if chunk:
                buf += chunk
                continue
            os.close(fd)
            os.waitpid(pid, 0)
            del running[pid]
            try:
                results[i] = pickle.loads(bytes(buf)) if buf else RuntimeError(
                    "the grading process ended without a result")
            except Exception as exc:  # noqa: BLE001
                results[i] = RuntimeError(f"a grading process's result was unreadable: {exc}")
    return results
