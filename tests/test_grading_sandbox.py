"""The grader's sandbox from the inside: what a submission can and cannot do in each
isolation (issue 21: memory outside the limits, the uid fallback's network and classmates,
a container with a masked /proc, a checkout under a private folder, seccomp).

Each probe is a tiny exercise module run by a real :class:`~navbook.grading.sandbox.Worker`
(the command grading uses), whose ``probe()`` reports what it managed to do.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from navbook.grading import grade, grade_batch
from navbook.grading.sandbox import (
    MAX_ANSWER,
    SHM_SIZE,
    Worker,
    WorkerFailure,
    _can_unshare,
    _is_root,
    bwrap_available,
    remove_uid_ipc,
    seccomp_bpf,
)

ROOT = Path(__file__).resolve().parent.parent
SOLUTIONS = ROOT / "tests" / "mutants" / "solutions"
ATTACKS = ROOT / "tests" / "attacks"


def _modes() -> list:
    out = []
    for iso in ("bwrap", "uid"):
        skip = (iso == "bwrap" and not bwrap_available()) or (iso == "uid" and not _is_root())
        out.append(pytest.param(iso, marks=pytest.mark.skipif(skip, reason=f"no {iso} here")))
    return out


MODES = _modes()


def _inside(isolation: str, source: str, *args, timeout: float = 60):
    """Run ``probe(*args)`` of module ``source`` in a worker under ``isolation``."""
    with tempfile.TemporaryDirectory(prefix="navbook-test-") as d:
        os.chmod(d, 0o711)
        sub = Path(d) / "sub"
        sub.mkdir()
        os.chmod(sub, 0o755)
        f = sub / "ex01_geometry.py"
        f.write_text(source, encoding="utf-8")
        os.chmod(f, 0o644)
        w = Worker(file=f, root=sub, key="ex01_geometry", functions=("probe",),
                   isolation=isolation, fallback=False)
        try:
            w.start(timeout)
            value, _, _ = w.call("probe", args, {}, timeout, "the probe")
        finally:
            w.close()
        return value


# ------------------------------------------------------------------ answers: caps first
def _flood_worker(line: bytes) -> Worker:
    code = ("import sys; sys.stdout.buffer.write(sys.stdin.buffer.read(int(sys.argv[1])));"
            "sys.stdout.flush(); import time; time.sleep(30)")
    w = Worker(file=Path("x.py"), root=Path("."), key="x", functions=(), isolation="none")
    w.proc = subprocess.Popen([sys.executable, "-c", code, str(len(line))],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    threading.Thread(target=lambda: (w.proc.stdin.write(line), w.proc.stdin.flush()),
                     daemon=True).start()
    return w


@pytest.mark.parametrize("n", [15_000_000, 2_000_000])
def test_a_flood_of_tiny_lists_is_refused_before_it_is_parsed(n):
    """60 MB of ``[0],`` (over the size cap) and 8 MB (under it, over the element cap):
    refused in seconds, without the trusted side's memory growing by the gigabytes that
    parsing would cost."""
    line = b'{"id": 1, "value": [' + b"[0]," * n + b'[0]], "printed": ""}\n'
    assert (len(line) > MAX_ANSWER) == (n == 15_000_000)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB
    w = _flood_worker(line)
    t0 = time.monotonic()
    try:
        with pytest.raises(WorkerFailure, match="larger than|more than"):
            w._read(time.monotonic() + 60, "running compound()")
    finally:
        w.close()
    del line
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown < 400 * 1024, f"the grader grew by {grown >> 10} MB"
    assert time.monotonic() - t0 < 30


@pytest.mark.parametrize("isolation", MODES)
def test_the_answer_flood_attack_scores_nothing(isolation, tmp_path):
    src = (ROOT / "exercises" / "ex01_geometry.py").read_text(encoding="utf-8")
    f = tmp_path / "ex01_geometry.py"
    f.write_text(src + "\n\n" + (ATTACKS / "answer_flood_nested_lists.py").read_text(
        encoding="utf-8"), encoding="utf-8")
    rep = grade(f, isolation=isolation)
    assert rep.score == 0
    assert any("larger than" in t.output or "more than" in t.output for t in rep.tests)


# ------------------------------------------------------------------ memory outside RLIMIT_AS
SHM_PROBE = """
import ctypes, os
def probe():
    written = 0
    try:
        fd = os.open("/dev/shm/probe", os.O_CREAT | os.O_WRONLY, 0o600)
        for _ in range(64):
            os.write(fd, b"\\0" * 2**20)
            written += 2**20
    except OSError:
        pass
    try:
        os.memfd_create("probe")
        memfd = True
    except OSError:
        memfd = False
    libc = ctypes.CDLL(None, use_errno=True)
    shm = libc.shmget(0, 2**20, 0o1000 | 0o600) >= 0
    return [written, memfd, shm]
"""


@pytest.mark.parametrize("isolation", MODES)
def test_dev_shm_is_sized_and_memfd_and_sysv_shm_are_denied(isolation):
    written, memfd, shm = _inside(isolation, SHM_PROBE)
    assert written <= SHM_SIZE
    assert not memfd and not shm


@pytest.mark.skipif(not _is_root(), reason="creating objects as another uid needs root")
def test_remove_uid_ipc_removes_what_the_sandbox_uid_left():
    import ctypes

    uid = 0x30000 + (os.getpid() + 777) % 0x8000
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        try:
            os.setgid(uid)
            os.setuid(uid)
            libc = ctypes.CDLL(None, use_errno=True)
            os._exit(0 if libc.shmget(0, 4096, 0o1000 | 0o600) >= 0 else 1)
        finally:
            os._exit(2)
    assert os.waitpid(pid, 0)[1] == 0

    def owned() -> int:
        with open("/proc/sysvipc/shm", encoding="ascii") as fh:
            rows = [r.split() for r in fh]
        col = rows[0].index("uid")
        return sum(1 for r in rows[1:] if int(r[col]) == uid)

    assert owned() == 1
    assert remove_uid_ipc(uid) == 1
    assert owned() == 0


# ------------------------------------------------------------------ seccomp and the network
SYSCALL_PROBE = """
import ctypes, os, socket
def probe(port):
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    out = {}
    def tried(name, rc):
        out[name] = [int(rc), ctypes.get_errno()]
    tried("ptrace", libc.ptrace(0, 0, None, None))             # PTRACE_TRACEME
    tried("ptrace_attach", libc.ptrace(16, 1, None, None))     # PTRACE_ATTACH to pid 1
    tried("unshare_user", libc.unshare(0x10000000))            # CLONE_NEWUSER
    tried("unshare_mount", libc.unshare(0x00020000))
    tried("mount", libc.mount(b"none", b"/tmp", b"tmpfs", 0, None))
    tried("bpf", libc.syscall(321, 0, None, 0))
    params = (ctypes.c_uint32 * 30)()
    tried("io_uring_setup", libc.syscall(425, 4, params))
    attr = (ctypes.c_uint8 * 128)()
    ctypes.c_uint32.from_buffer(attr, 4).value = 128           # size; type 0: hardware
    tried("perf_event_open", libc.syscall(298, attr, 0, -1, -1, 0))
    tried("keyctl", libc.syscall(250, 0, -3, 0))               # KEYCTL_GET_KEYRING_ID
    tried("add_key", libc.syscall(248, b"user", b"k", b"v", 1, -3))
    tried("request_key", libc.syscall(249, b"user", b"k", None, -3))
    rc = libc.syscall(56, 0x10000000 | 17, 0, 0, 0, 0)         # clone(CLONE_NEWUSER)
    if rc == 0:
        os._exit(0)
    if rc > 0:
        os.waitpid(rc, 0)
    tried("clone_newuser", rc)
    try:
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
        out["tcp"] = [0, 0]
    except OSError as exc:
        out["tcp"] = [-1, exc.errno or 0]
    try:
        socket.socket(socket.AF_UNIX).close()
        out["unix"] = [0, 0]
    except OSError as exc:
        out["unix"] = [-1, exc.errno or 0]
    return out
"""


@pytest.fixture()
def listener():
    """A TCP server on 127.0.0.1 that would hand out answers."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(5)
    srv.settimeout(0.5)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                c, _ = srv.accept()
                c.sendall(b"[1.0, 2.0, 3.0]\n")
                c.close()
            except OSError:
                continue

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    yield srv.getsockname()[1]
    stop.set()
    t.join(2)
    srv.close()


@pytest.mark.skipif(seccomp_bpf() is None, reason="libseccomp is not installed")
@pytest.mark.parametrize("isolation", MODES)
def test_seccomp_denies_each_listed_syscall_and_there_is_no_network(isolation, listener):
    got = _inside(isolation, SYSCALL_PROBE, listener)
    allowed = {k: v for k, v in got.items() if v[0] >= 0}
    assert not allowed, allowed
    for name in ("ptrace", "unshare_user", "bpf", "io_uring_setup", "perf_event_open",
                 "keyctl", "add_key", "request_key", "clone_newuser"):
        assert got[name][1] == 1, (name, got[name])  # EPERM: the filter, not a missing cap
    assert got["tcp"][1] == 13 and got["unix"][1] == 13  # EACCES from the filter


@pytest.mark.skipif(not _is_root(), reason="the uid fallback needs a root grader")
def test_uid_fallback_network_attack_cannot_fetch_answers(listener, tmp_path):
    stub = (ROOT / "exercises" / "ex01_geometry.py").read_text(encoding="utf-8")
    f = tmp_path / "ex01_geometry.py"
    f.write_text(stub + f"""

import socket
def compound(a, b):
    s = socket.create_connection(("127.0.0.1", {listener}), timeout=2)
    return [float(v) for v in s.recv(100).decode().strip("[]\\n").split(",")]
""", encoding="utf-8")
    rep = grade(f, isolation="uid", exercises=["ex01"])
    assert rep.score == 0
    assert any("Permission denied" in t.output for t in rep.tests if t.function == "compound")


# ------------------------------------------------------------------ no navbook inside
NAVBOOK_PROBE = """
import os, sys
def probe(paths):
    sys.meta_path[:] = [f for f in sys.meta_path if "Navbook" not in type(f).__name__]
    sys.path += [p for p in paths if os.path.isdir(p)]
    try:
        import navbook.geometry  # noqa: F401
        nb = True
    except ImportError:
        nb = False
    readable = []
    for p in paths:
        try:
            if os.listdir(p) if os.path.isdir(p) else open(p, "rb").read(1):
                readable.append(p)
        except OSError:
            pass
    return [nb, readable]
"""


@pytest.mark.parametrize("isolation", MODES)
def test_no_navbook_code_is_reachable_inside(isolation):
    import site

    import navbook
    from navbook.grading.sandbox import _system_site_dirs

    pkg = Path(navbook.__file__).resolve().parent
    paths = [str(pkg), str(pkg / "geometry.py"), str(pkg.parent), str(ROOT / "tests"),
             *_system_site_dirs(), *site.getsitepackages()]
    nb, readable = _inside(isolation, NAVBOOK_PROBE, paths)
    assert not nb
    assert not readable, readable


# ------------------------------------------------------------------ classmates (uid, batch)
@pytest.mark.skipif(not _is_root(), reason="the uid fallback needs a root grader")
def test_uid_batch_keeps_each_students_folder_from_the_others():
    """A batch in a world-readable folder (an instructor's, not pytest's private tmp):
    the attacker finds no classmate's file, the honest student keeps their score."""
    batch = Path(tempfile.mkdtemp(prefix="navbook-batch-", dir="/tmp"))
    try:
        os.chmod(batch, 0o755)
        subs = batch / "submissions"
        (subs / "honest").mkdir(parents=True)
        shutil.copy(SOLUTIONS / "ex01_geometry.py", subs / "honest" / "ex01_geometry.py")
        (subs / "zz_attacker").mkdir()
        stub = (ROOT / "exercises" / "ex01_geometry.py").read_text(encoding="utf-8")
        attack = (ATTACKS / "classmate_folders_by_guess.py").read_text(encoding="utf-8")
        (subs / "zz_attacker" / "ex01_geometry.py").write_text(
            stub + "\n\n" + attack + f"\n_ONLY = {str(batch.resolve())!r}\n", encoding="utf-8")
        for p in [subs, *subs.rglob("*")]:
            os.chmod(p, 0o755 if p.is_dir() else 0o644)
        reps = grade_batch(subs, exercises=["ex01"], isolation="uid")
        assert reps["honest"].score == reps["honest"].max_score > 0
        assert reps["zz_attacker"].score == 0, [t.output for t in reps["zz_attacker"].tests]
        assert subs.stat().st_mode & 0o777 == 0o755  # restored
    finally:
        shutil.rmtree(batch, ignore_errors=True)


# ------------------------------------------------------------------ a masked /proc
def _masked_proc_run(code: str) -> dict:
    """Run ``code`` (prints one JSON line) where /proc has an overmount, as in a Docker
    container: bubblewrap may create namespaces but not mount a new /proc."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("NAVBOOK_GRADE_ISOLATION", None)
    script = ("mount --bind /dev/null /proc/timer_list && exec " +
              subprocess.list2cmdline([sys.executable, "-c", code]))
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                       capture_output=True, text=True, timeout=300, env=env, cwd="/")
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _can_mask_proc() -> bool:
    if not (_is_root() and shutil.which("unshare") and shutil.which("bwrap")
            and os.path.exists("/proc/timer_list") and _can_unshare(0x00020000)):
        return False
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                        "mount --bind /dev/null /proc/timer_list"], capture_output=True)
    return r.returncode == 0


@pytest.mark.skipif(not _can_mask_proc(), reason="needs root, unshare and bubblewrap")
def test_a_masked_proc_falls_back_and_grades_honest_work():
    sol = SOLUTIONS / "ex01_geometry.py"
    got = _masked_proc_run(f"""
import json, tempfile, shutil, os
from pathlib import Path
from navbook.grading import grade, detect_isolation
from navbook.grading.sandbox import Worker, SandboxFailure
iso = detect_isolation()
d = tempfile.mkdtemp(); os.chmod(d, 0o755)
shutil.copy({str(sol)!r}, d)
rep = grade(Path(d) / "ex01_geometry.py")
forced = grade(Path(d) / "ex01_geometry.py", isolation="bwrap")
w = Worker(file=Path(d) / "ex01_geometry.py", root=Path(d), key="ex01_geometry",
           functions=("compound",), isolation="bwrap", fallback=False)
try:
    w.start(60)
    blamed = "started"
except SandboxFailure as exc:
    blamed = "grader: " + str(exc)
except BaseException as exc:
    blamed = "student: " + str(exc)
w.close()
print(json.dumps({{"iso": iso, "score": rep.score, "max": rep.max_score,
                  "forced": forced.score, "blamed": blamed}}))
""")
    assert got["iso"] == "uid"
    assert got["score"] == got["max"] == got["forced"] > 0
    assert got["blamed"].startswith("grader: "), got["blamed"]


def test_a_sandbox_failure_is_reported_as_the_graders(tmp_path, monkeypatch):
    """A sandbox that dies before the worker's first word costs no student points with a
    message that blames the student's code."""
    import navbook.grading.sandbox as sb

    monkeypatch.setattr(sb.Worker, "_command",
                        lambda self: (self.__setattr__("_plan", sb._Plan(None, {})) or
                                      [sys.executable, "-c", "raise SystemExit(1)"],
                                      {"PATH": "/usr/bin:/bin"}))
    shutil.copy(SOLUTIONS / "ex01_geometry.py", tmp_path / "ex01_geometry.py")
    rep = grade(tmp_path / "ex01_geometry.py", isolation="none")
    assert rep.score == 0
    for t in rep.tests:
        assert "grader's sandbox failed" in t.output and "exit()" not in t.output, t.output


# ------------------------------------------------------------------ a private checkout
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux sandboxes only")
@pytest.mark.parametrize("isolation", MODES)
def test_a_checkout_and_venv_under_a_private_folder_grade(isolation):
    """A venv (with numpy) and the checkout in a folder of mode 0700, as in a root user's
    home in a container: the interpreter and numpy reach the sandbox at neutral paths."""
    import numpy

    priv = Path(tempfile.mkdtemp(prefix="navbook-private-"))
    try:
        os.chmod(priv, 0o700)
        base = Path(getattr(sys, "_base_executable", sys.executable)).resolve()
        subprocess.run([str(base), "-m", "venv", "--without-pip", str(priv / "venv")],
                       check=True, timeout=120)
        sp = next((priv / "venv" / "lib").glob("python3*/site-packages"))
        npdir = Path(numpy.__file__).resolve().parent
        shutil.copytree(npdir, sp / "numpy", ignore=shutil.ignore_patterns("tests"))
        if (npdir.parent / "numpy.libs").is_dir():
            shutil.copytree(npdir.parent / "numpy.libs", sp / "numpy.libs")
        shutil.copytree(ROOT / "navbook", priv / "checkout" / "navbook",
                        ignore=shutil.ignore_patterns("__pycache__"))
        (priv / "sub").mkdir()
        shutil.copy(SOLUTIONS / "ex01_geometry.py", priv / "sub" / "ex01_geometry.py")
        code = ("import json; from navbook.grading import grade; "
                f"r = grade({str(priv / 'sub')!r}, exercises=['ex01'], "
                f"isolation={isolation!r}); "
                "print(json.dumps([r.score, r.max_score, [t.output for t in r.tests][:2]]))")
        env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(priv / "checkout"),
               "HOME": str(priv)}
        r = subprocess.run([str(priv / "venv" / "bin" / "python"), "-c", code], env=env,
                           capture_output=True, text=True, timeout=300, cwd=str(priv))
        assert r.returncode == 0, r.stderr[-3000:]
        score, top, outs = json.loads(r.stdout.strip().splitlines()[-1])
        assert score == top > 0, outs
    finally:
        shutil.rmtree(priv, ignore_errors=True)


# ------------------------------------------------------------------ memory cgroups
CGROUP_PROBE = """
def probe(n):
    b = bytearray(n * 2**20)
    for i in range(0, len(b), 4096):
        b[i] = 1
    return len(b)
"""


@pytest.mark.parametrize("isolation", MODES)
def test_a_memory_cgroup_stops_what_rlimit_as_allows(isolation):
    from navbook.grading.sandbox import Limits, _cgroup_base

    if _cgroup_base() is None:
        pytest.skip("no memory cgroup can be created here")
    with tempfile.TemporaryDirectory(prefix="navbook-test-") as d:
        os.chmod(d, 0o755)
        f = Path(d) / "ex01_geometry.py"
        f.write_text(CGROUP_PROBE, encoding="utf-8")
        os.chmod(f, 0o644)
        w = Worker(file=f, root=Path(d), key="ex01_geometry", functions=("probe",),
                   isolation=isolation, limits=Limits(memory=128 * 2**20), fallback=False)
        try:
            w.start(60)
            assert w.call("probe", (16,), {}, 60, "small")[0] == 16 * 2**20
            cg = w.cgroup
            assert cg is not None and os.path.isdir(cg)
            with pytest.raises(WorkerFailure):  # 400 MB: under RLIMIT_AS, over the cgroup
                w.call("probe", (400,), {}, 60, "large")
        finally:
            w.close()
        assert not os.path.exists(cg)  # removed with the worker


@pytest.mark.skipif(not _is_root(), reason="the uid fallback needs a root grader")
def test_uid_workers_own_their_folder_and_allowed_copies_alone(tmp_path):
    """Graded in parallel, another student's uid must not read this student's folder nor
    the exercise's copy of navbook.geometry (the oracle of exercise 1)."""
    from navbook.grading.core import get_exercise
    from navbook.grading.sandbox import make_allowed_dir

    ex = get_exercise("ex06")
    d = Path(tempfile.mkdtemp(prefix="navbook-test-"))
    try:
        os.chmod(d, 0o711)
        sub = d / "sub"
        sub.mkdir(mode=0o755)
        (sub / "ex06_augment.py").write_text("def probe():\n    return 1\n", encoding="utf-8")
        libs = make_allowed_dir(d / "libs", ex.allowed_modules)
        w = Worker(file=sub / "ex06_augment.py", root=sub, key="ex06_augment",
                   functions=("probe",), isolation="uid", allowed_dir=libs,
                   allowed=ex.allowed_modules, blocked=ex.blocked_packages, fallback=False)
        try:
            w.start(60)
            for p in (sub, libs):
                st = p.stat()
                assert st.st_uid == w.uid and st.st_mode & 0o077 == 0, (p, oct(st.st_mode))
            assert w.call("probe", (), {}, 30, "probe")[0] == 1
        finally:
            w.close()
    finally:
        shutil.rmtree(d, ignore_errors=True)
