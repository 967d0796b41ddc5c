"""Grade a submission: find the exercise files, run their checks, report.

:func:`grade` is what ``navbook grade`` calls. This process is the trusted side: it copies
the submission (refusing symbolic links) into a private staging folder, generates every
input, computes every expected value and scores. The student's functions run in a
sandboxed worker (:mod:`navbook.grading.sandbox`) that receives inputs and returns plain
data, one request and one answer per call; a check sees the student's function only as a
:class:`RemoteFunction`. Each check's time is measured and enforced from here (the worker is
killed), each exercise has a hard wall-clock deadline, and a dead or hung worker costs only
the running check: a fresh worker continues. ``results.json`` and ``summary.csv`` are
written by this process only, after the worker is gone, atomically and without following
symbolic links. Functions whose source uses the navbook function they are asked to write
are scored 0 without being run (:mod:`navbook.grading.flagging`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import secrets
import shutil
import stat
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from navbook.grading import tools
from navbook.grading.core import (
    Exercise,
    GradingFailure,
    available_exercises,
    exercise_for_file,
    get_exercise,
)
from navbook.grading.flagging import (
    find_forbidden_uses,
    module_references,
    module_uses,
    navbook_fingerprints,
)
from navbook.grading.sandbox import (
    ImportFailed,
    Limits,
    SandboxFailure,
    StudentError,
    Worker,
    WorkerFailure,
    WorkerTimeout,
    detect_isolation,
    hidden_from_workers,
    isolation_description,
    make_allowed_dir,
    parallel_map,
)

__all__ = ["TestResult", "GradeReport", "SubmissionRefused", "SandboxUnavailable",
           "RemoteFunction", "grade", "grade_batch", "find_submission_files", "write_atomic",
           "clean_text"]

DEFAULT_SEED = 2004

# ANSI/VT escape sequences (CSI, OSC, two-character escapes), then every other control or
# invisible direction-changing character except tab and newline
_ESCAPES = re.compile(r"\x1b(?:\[[0-?]*[ -/]*[@-~]?|\][^\x07\x1b]*(?:\x07|\x1b\\)?|[ -~]?)"
                      r"|\x9b[0-?]*[ -/]*[@-~]?")
_CONTROLS = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u200b-\u200f\u2028-\u202e"
                       "\u2060-\u2069\ufeff\ufff9-\ufffb]")


def clean_text(text: Any, *, one_line: bool = False) -> str:
    """``text`` as valid UTF-8 without control characters: what a report may show.

    Everything that comes from a submission (exception messages, printed output, file
    names) passes through here before it reaches the score table, ``results.json`` or
    ``summary.csv``: a lone surrogate (``"\\ud800"``, or a file name that is not UTF-8)
    becomes ``"?"``, ANSI escape sequences and other control characters (carriage returns,
    backspaces, direction overrides) are removed, so that the terminal shows what
    ``results.json`` says. Tabs and newlines stay, unless ``one_line`` (newlines become
    spaces).
    """
    if not isinstance(text, str):
        try:
            text = str(text)
        except Exception:  # a str subclass whose __str__ raises
            text = "?"
    text = str.encode(text, "utf-8", "replace").decode("utf-8", "replace")
    text = _CONTROLS.sub("", _ESCAPES.sub("", text))
    if one_line:
        text = text.replace("\n", " ").replace("\t", " ")
    return text


@dataclass
class TestResult:
    """The outcome of one check (one row of the score table / ``results.json``)."""

    exercise: str
    function: str
    name: str
    score: float
    max_score: float
    output: str = ""

    def __post_init__(self) -> None:
        self.output = clean_text(self.output)
        self.name = clean_text(self.name, one_line=True)

    @property
    def passed(self) -> bool:
        return self.score >= self.max_score

    def to_json(self) -> dict[str, Any]:
        return {
            "name": f"{self.exercise}: {self.function}: {self.name}",
            "score": self.score,
            "max_score": self.max_score,
            "output": self.output or "passed",
            "visibility": "visible",
        }


@dataclass
class GradeReport:
    """All results of one submission."""

    path: Path
    tests: list[TestResult] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    execution_time: float = 0.0
    files: dict[str, str] = field(default_factory=dict)
    isolation: str = ""

    @property
    def score(self) -> float:
        return float(sum(t.score for t in self.tests))

    @property
    def max_score(self) -> float:
        return float(sum(t.max_score for t in self.tests))

    def by_function(self) -> dict[tuple[str, str], tuple[float, float]]:
        """``{(exercise, function): (score, max_score)}``."""
        out: dict[tuple[str, str], tuple[float, float]] = {}
        for t in self.tests:
            s, m = out.get((t.exercise, t.function), (0.0, 0.0))
            out[(t.exercise, t.function)] = (s + t.score, m + t.max_score)
        return out

    def to_json(self) -> dict[str, Any]:
        """Gradescope's ``results.json`` layout."""
        return {
            "score": round(self.score, 6),
            "max_score": round(self.max_score, 6),
            "execution_time": round(self.execution_time, 3),
            "output": "\n".join(clean_text(n) for n in self.notes),
            "tests": [t.to_json() for t in self.tests],
            "extra_data": {"isolation": self.isolation,
                           "files": {k: clean_text(f, one_line=True)
                                     for k, f in self.files.items()}},
        }

    def write_json(self, path: str | os.PathLike[str]) -> Path:
        """Write ``results.json`` atomically, never following a symbolic link."""
        text = json.dumps(self.to_json(), indent=2, ensure_ascii=False) + "\n"
        return write_atomic(Path(path), text.encode("utf-8", "replace"))

    def table(self, verbose: bool = True) -> str:
        """The score table, with the message of every failed check below it."""
        lines = [f"Grading {clean_text(self.path, one_line=True)}"]
        if self.isolation:
            lines.append(f"  isolation: {self.isolation}")
        lines += ["  note: " + clean_text(n).replace("\n", "\n        ") for n in self.notes]
        lines += [f"  {k}: graded {clean_text(f, one_line=True)}" for k, f in self.files.items()]
        rows = []
        for t in self.tests:
            mark = "ok  " if t.passed else "FAIL"
            rows.append((mark, t.exercise, t.function, t.name, f"{t.score:g}/{t.max_score:g}"))
        if rows:
            w = [max(len(r[k]) for r in rows) for k in range(5)]
            w[3] = min(w[3], 60)
            for r in rows:
                name = r[3] if len(r[3]) <= 60 else r[3][:57] + "..."
                lines.append(f"  {r[0]}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {name:<{w[3]}}  "
                             f"{r[4]:>{w[4]}}")
        lines.append(f"  total: {self.score:g} / {self.max_score:g}")
        if verbose:
            failed = [t for t in self.tests if not t.passed]
            if failed:
                lines.append("")
                lines.append("What went wrong:")
            for t in failed:
                lines.append(f"- {t.exercise} {t.function}: {t.name}")
                lines += ["    " + s for s in t.output.splitlines()]
        return "\n".join(lines)



class SubmissionRefused(ValueError):
    """A submission that is not graded (symbolic links, special files, too large)."""


class SandboxUnavailable(RuntimeError):
    """Batch or Gradescope grading was asked for where no sandbox is available."""


IGNORED_DIRS = ("__pycache__", ".ipynb_checkpoints", ".git")
MAX_FILES = 2000
MAX_BYTES = 50 * 2**20
IMPORT_TIMEOUT = 20.0  # s to start the worker and import the student's module
SUBMISSION_BUDGET = 120.0  # s of wall clock for one whole submission (every exercise)
GRACE = 2.0  # s of slack per check for the exercise's hard deadline


def find_submission_files(path: Path) -> dict[str, Path]:
    """``{exercise key: file}`` for the exercise modules under ``path`` (a folder or file).

    Of several candidates for one exercise the shallowest, then the first by name wins;
    :func:`submission_candidates` lists them all (the report warns about them).
    """
    return {k: v[0] for k, v in submission_candidates(path).items()}


def submission_candidates(path: Path) -> dict[str, list[Path]]:
    """``{exercise key: [candidate files, the graded one first]}`` under ``path``."""
    if path.is_file():
        key = exercise_for_file(path.stem)
        return {key: [path]} if key else {}
    found: dict[str, list[Path]] = {}
    files = sorted(path.rglob("ex*.py"), key=lambda p: (len(p.parts), str(p)))
    for f in files:
        if any(part in IGNORED_DIRS for part in f.relative_to(path).parts):
            continue
        key = exercise_for_file(f.stem)
        if key:
            found.setdefault(key, []).append(f)
    # an exact name (ex01_geometry.py) beats a leftover (ex01_attempt1.py) at the same depth
    for key, cands in found.items():
        depth = len(cands[0].parts)
        exact = [c for c in cands if c.stem == key and len(c.parts) == depth]
        if exact and exact[0] is not cands[0]:
            cands.remove(exact[0])
            cands.insert(0, exact[0])
    return found


def check_no_symlinks(path: Path) -> None:
    """Refuse ``path`` if it, or anything in it, is a symbolic link or a special file."""
    if path.is_symlink():
        raise SubmissionRefused(f"{path} is a symbolic link; submit the file itself")
    if not path.is_dir():
        if not path.is_file():
            raise SubmissionRefused(f"{path} is not a regular file")
        return
    count = 0
    for dirpath, dirnames, filenames in os.walk(path, followlinks=False):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = os.lstat(p)
            if stat.S_ISLNK(st.st_mode):
                raise SubmissionRefused(
                    f"the submission contains a symbolic link ({p.relative_to(path)}); "
                    "symbolic links are refused: submit regular files only")
            if not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
                raise SubmissionRefused(
                    f"the submission contains a special file ({p.relative_to(path)})")
            count += 1
            if count > 100 * MAX_FILES:
                raise SubmissionRefused("the submission holds too many files")


# What a submission may hold beyond its exercise files: plain .py helpers beside them.
# Everything else stays out of the sandbox; these kinds are named in a note, since they
# could carry code (navbook's, compiled, zipped) that the static check cannot read.
ARCHIVES = (".zip", ".egg", ".whl", ".pyz", ".tar", ".tgz", ".gz", ".bz2", ".xz", ".zst",
            ".7z", ".rar", ".jar")
COMPILED = (".pyc", ".pyo", ".so", ".pyd", ".dll", ".dylib", ".a", ".o")
PATH_FILES = (".pth", ".egg-link")


def _why_not_staged(rel: Path, is_dir: bool) -> str | None:
    """Why ``rel`` (a file or folder of the submission) is worth a note when left out."""
    name = rel.name.lower()
    if is_dir:
        if name.startswith(("navbook", "filterpy")):
            return "a copy of a package the grader hides"
        return None
    suffixes = "".join(rel.suffixes).lower()
    if name.startswith(("navbook", "filterpy")):
        return "named like a package the grader hides"
    if any(suffixes.endswith(x) for x in ARCHIVES):
        return "an archive"
    if any(name.endswith(x) for x in COMPILED):
        return "a compiled module"
    if any(name.endswith(x) for x in PATH_FILES):
        return "a path configuration file"
    if name.endswith(".py"):
        return "a module outside the exercise files' folders, or in a package"
    return None


def plan_stage(src: Path, exercise_files: list[Path],
               recursive: bool = True) -> tuple[list[Path], list[str]]:
    """Which files of submission folder ``src`` go into the sandbox, and notes on the rest.

    Staged: the exercise files, and the plain ``.py`` helpers at the top of ``src`` and in
    the folders that hold an exercise file (a module whose name is an identifier, not
    ``navbook…``). Not staged:
    everything else, in particular archives (``.zip``…), compiled modules (``.pyc``,
    ``.so``, ``.pyd``), ``.pth`` files, packages (folders with ``__init__.py``) and copies
    of navbook; those are named in the returned notes. Files are returned relative to
    ``src``, sorted. Not ``recursive`` (one file graded on its own): only the files
    directly in ``src`` are looked at, and symbolic links among them are skipped.
    """
    keep: set[Path] = {f.relative_to(src) for f in exercise_files}
    # the exercise files' folders, and the top, which is on the sandbox's sys.path
    folders = {r.parent for r in keep} | {Path(".")}
    left_out: list[tuple[str, str]] = []
    noted: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(src, followlinks=False):
        rel_dir = Path(dirpath).relative_to(src)
        if not recursive:
            dirnames[:] = []
            filenames = [f for f in filenames if not os.path.islink(os.path.join(dirpath, f))]
        for d in sorted(dirnames):
            if d in IGNORED_DIRS:
                continue
            r = rel_dir / d
            package = (Path(dirpath) / d / "__init__.py").exists()
            why = _why_not_staged(r, True) or ("a package (a folder with __init__.py)"
                                               if package and r not in folders else None)
            if why and not any(f == r or r in f.parents for f in folders) \
                    and not any(x in r.parents for x in noted):
                left_out.append((f"{r.as_posix()}/", why))
                noted.append(r)
        dirnames[:] = [d for d in dirnames if d not in IGNORED_DIRS]
        for name in sorted(filenames):
            r = rel_dir / name
            if r in keep:
                continue
            helper = (name.endswith(".py") and rel_dir in folders
                      and name[:-3].isidentifier()
                      and not name.lower().startswith(("navbook", "filterpy"))
                      and not (Path(dirpath) / "__init__.py").exists())
            if helper:
                keep.add(r)
                continue
            if any(p.name in IGNORED_DIRS for p in r.parents):
                continue
            why = _why_not_staged(r, False)
            if why and not any(d in r.parents for d in noted):
                left_out.append((r.as_posix(), why))
    notes = []
    if left_out:
        shown = ", ".join(f"{n} ({w})" for n, w in left_out[:8])
        more = f" and {len(left_out) - 8} more" if len(left_out) > 8 else ""
        notes.append("not given to your code (a submission is its exercise files and plain "
                     f".py helpers beside them): {shown}{more}")
    return sorted(keep), notes


def _stage(src: Path, dst: Path, exercise_files: list[Path],
           recursive: bool = True) -> list[str]:
    """Copy the staged files of folder ``src`` (:func:`plan_stage`) into ``dst`` (readable
    by the sandbox); returns the notes on what was left out."""
    files, notes = plan_stage(src, exercise_files, recursive)
    n = size = 0
    os.chmod(dst, 0o755)
    for rel in files:
        s = src / rel
        st = os.lstat(s)
        if not stat.S_ISREG(st.st_mode):
            raise SubmissionRefused(f"{rel} is not a regular file")
        n += 1
        size += st.st_size
        if n > MAX_FILES or size > MAX_BYTES:
            raise SubmissionRefused(f"the submission is larger than {MAX_FILES} files "
                                    f"or {MAX_BYTES >> 20} MB")
        target = dst / rel
        for parent in reversed(rel.parents[:-1]):
            (dst / parent).mkdir(mode=0o755, exist_ok=True)
            os.chmod(dst / parent, 0o755)
        fd = os.open(s, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "rb") as fin, open(target, "wb") as fout:
            shutil.copyfileobj(fin, fout)
        os.chmod(target, 0o644)
    return notes


def write_atomic(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (a temporary file renamed over it).

    The rename replaces whatever ``path`` is, a symbolic link included, without following
    it; a parent folder that is a symbolic link is refused.
    """
    path = Path(os.path.abspath(path))
    parent = path.parent
    parent.mkdir(parents=True, exist_ok=True)
    if parent.is_symlink():
        raise SubmissionRefused(f"{parent} is a symbolic link; results are not written there")
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_NOFOLLOW", 0)
    if os.name != "posix" or os.open not in os.supports_dir_fd:
        tmp = parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, path)
        return path
    dfd = os.open(parent, flags)
    try:
        tmp = f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644,
                     dir_fd=dfd)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path.name, src_dir_fd=dfd, dst_dir_fd=dfd)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp, dir_fd=dfd)
            raise
    finally:
        os.close(dfd)
    return path


def _brief(args: tuple[Any, ...]) -> str:
    parts = []
    for a in args:
        if isinstance(a, np.ndarray):
            with np.printoptions(precision=4, suppress=True, threshold=8, edgeitems=2):
                parts.append(np.array2string(a, separator=", ").replace("\n", ""))
        else:
            parts.append(repr(a))
    text = ", ".join(parts)
    return text if len(text) <= 160 else text[:157] + "..."


class _Case:
    """``case N of this check: fn(args)``, formatted when a message shows it (formatting the
    arguments of every call cost a third of the grader's time)."""

    def __init__(self, n: int, fn: str, args: tuple[Any, ...]) -> None:
        self.n, self.fn, self.args = n, fn, args

    def __str__(self) -> str:
        return f"case {self.n} of this check: {self.fn}({_brief(self.args)})"

    def __format__(self, spec: str) -> str:
        return format(str(self), spec)


class RemoteFunction:
    """What a check sees as the student's function: calls go to the sandboxed worker.

    The time the worker takes to answer is summed per check and bounded by the check's
    timeout; the exercise's hard deadline bounds every wait as well.
    """

    def __init__(self, worker: Worker, name: str, timeout: float, hard_end: float) -> None:
        self._worker = worker
        self.__name__ = name
        self._timeout = timeout
        self._hard_end = hard_end
        self.used = 0.0
        self.calls = 0
        self.printed = ""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.calls += 1
        case = _Case(self.calls, self.__name__, args)  # formatted only if a message needs it
        left = min(self._timeout - self.used, self._hard_end - time.monotonic())
        if left <= 0:
            self._worker.close()
            raise WorkerFailure(self._too_slow(case))
        t0 = time.monotonic()
        try:
            value, printed, _ = self._worker.call(self.__name__, args, kwargs, left, case)
        except WorkerTimeout:
            raise WorkerFailure(self._too_slow(case)) from None
        finally:
            self.used += time.monotonic() - t0
        if printed and len(self.printed) < 1000:
            self.printed += printed
        return value

    def _too_slow(self, case: object) -> str:
        return (f"{self.__name__}() did not finish within {self._timeout:g} s and had to be "
                f"stopped ({case}; an infinite loop, or a loop that never reaches its end "
                "condition?)")


def flag_submission(ex: Exercise, file: Path, root: Path) -> dict[str, list[str]]:
    """The static check over every staged file: ``{function: [what it uses]}``.

    Each ``.py`` file under ``root`` other than ``file`` is a helper module the exercise may
    import; what a helper carries or uses (:func:`~navbook.grading.flagging.module_uses`:
    forbidden navbook names, copies of forbidden functions, code built from data), and
    what the helpers it names carry, count for the exercise functions that import or name
    it.
    """
    fps = navbook_fingerprints(ex.forbidden)
    helpers: dict[str, tuple[set[str], set[str]]] = {}
    for f in sorted(root.rglob("*.py"))[:MAX_FILES]:
        if f == file or not f.is_file() or f.is_symlink():
            continue
        src = f.read_text(encoding="utf-8", errors="replace")
        h = module_uses(src, ex.forbidden, fingerprints=fps)
        refs = module_references(src)
        for name in {f.stem, ".".join(f.relative_to(root).with_suffix("").parts)}:
            old_h, old_r = helpers.get(name, (set(), set()))
            helpers[name] = (old_h | h, old_r | refs)
    carried = {m: set(h) for m, (h, _) in helpers.items()}
    changed = True
    while changed:  # a helper that imports a helper carries what that one carries
        changed = False
        for m, (_, refs) in helpers.items():
            for other in refs & carried.keys():
                if other != m and not carried[other] <= carried[m]:
                    carried[m] |= carried[other]
                    changed = True
    modules = {m: {f"{x} (in {m}.py)" if " (in " not in x else x for x in h}
               for m, h in carried.items() if h}
    source = file.read_text(encoding="utf-8", errors="replace")
    return find_forbidden_uses(source, ex.functions, ex.forbidden, modules=modules,
                               fingerprints=fps)


def flag_message(function: str, uses: list[str]) -> str:
    """The message of a flagged function (it scores 0 without being run)."""
    if all(u.startswith(("navbook", "filterpy")) for u in uses):
        return (f"flagged: {function}() uses {', '.join(uses)}, the navbook function this "
                "exercise asks you to write. Write it yourself (you may use numpy); this "
                "function scores 0.")
    return (f"flagged: {function}() uses {', '.join(uses)}. A submission may neither call "
            "nor carry navbook's implementation of what the exercise asks (a copy, or code "
            "unpacked at run time with exec, eval, compile, marshal or zipimport). Write "
            "it yourself (you may use numpy); this function scores 0.")


def exercise_budget(ex: Exercise) -> float:
    """The hard wall-clock deadline of one exercise, in seconds."""
    return IMPORT_TIMEOUT + sum(c.timeout + GRACE for c in ex.checks)


def grade_exercise(ex: Exercise, file: Path | None, *, root: Path | None = None,
                   seed: int = DEFAULT_SEED, allow_navbook: bool = False,
                   isolation: str | None = None, notes: list[str] | None = None,
                   functions: list[str] | None = None,
                   deadline: float | None = None) -> list[TestResult]:
    """Grade one exercise file (``None``: missing, every check scores 0).

    ``file`` must lie in ``root``, the folder the worker sees (by default its parent);
    :func:`grade` passes the staged copy of the submission. Notes for the report (an import
    error, once per exercise) are appended to ``notes``. With ``functions``, only the checks
    of those functions run. ``deadline`` (a :func:`time.monotonic` time) is the
    submission's: past it, the remaining checks score 0.
    """
    checks = [c for c in ex.checks if functions is None or c.function in functions]
    if file is None:
        return [TestResult(ex.key, c.function, c.name, 0.0, c.points,
                           f"{ex.key}.py was not found in the submission")
                for c in checks]
    file = Path(file).resolve()
    root = Path(root).resolve() if root is not None else file.parent
    submitted = file.read_bytes()  # random cases are drawn per submission
    isolation = isolation or detect_isolation()
    notes = notes if notes is not None else []
    flagged: dict[str, list[str]] = {}
    if not allow_navbook and ex.forbidden:
        flagged = flag_submission(ex, file, root)
    budget = IMPORT_TIMEOUT + sum(c.timeout + GRACE for c in checks)
    limits = Limits(cpu_seconds=int(budget) + 5)
    hard_end = time.monotonic() + budget
    out_of_total = deadline is not None and deadline < hard_end
    if deadline is not None:
        hard_end = min(hard_end, deadline)
    worker: Worker | None = None
    import_error: str | None = None
    results: list[TestResult] = []
    clash = [q for q in ex.forbidden for m in ex.allowed_modules if q.startswith(m + ".")]
    if clash:
        raise ValueError(f"{ex.key}: allowed modules hold forbidden names {clash}")
    libs = tempfile.TemporaryDirectory(prefix="navbook-allowed-")
    os.chmod(libs.name, 0o755)
    allowed_dir = make_allowed_dir(Path(libs.name), ex.allowed_modules)

    def result(c: Any, passed: bool, msg: str) -> None:
        results.append(TestResult(ex.key, c.function, c.name, c.points if passed else 0.0,
                                  c.points, msg))

    try:
        for c in checks:
            if c.function in flagged:
                result(c, False, flag_message(c.function, flagged[c.function]))
                continue
            if import_error is not None:
                result(c, False, f"not graded: {file.name} did not import ({import_error})"
                       if len(import_error) < 120 else
                       f"not graded: {file.name} did not import (see the note above)")
                continue
            if time.monotonic() >= hard_end:
                result(c, False, "not run: the submission's total time budget ran out"
                       if out_of_total else
                       f"not run: the exercise's time budget ({budget:g} s) ran out")
                continue
            if worker is None or not worker.alive():
                worker = Worker(file=file, root=root, key=ex.key, functions=ex.functions,
                                isolation=isolation, allow_navbook=allow_navbook, limits=limits,
                                blocked=ex.blocked_packages, allowed_dir=allowed_dir,
                                allowed=ex.allowed_modules)
                try:
                    worker.start(min(IMPORT_TIMEOUT, hard_end - time.monotonic()))
                except ImportFailed as exc:
                    import_error = str(exc)
                    notes.append(f"{ex.key}: {import_error}")
                    worker = None
                    result(c, False, import_error)
                    continue
                except SandboxFailure as exc:  # the grader's failure, not the student's
                    worker = None
                    result(c, False, f"not graded: the grader's sandbox failed ({exc}); this "
                           "is not your code's fault: please tell your instructor")
                    continue
                except WorkerFailure as exc:
                    worker = None
                    result(c, False, f"{file.name}: the worker {exc}")
                    continue
            if c.function in worker.missing:
                result(c, False, f"your module has no function {c.function}()")
                continue
            proxy = RemoteFunction(worker, c.function, c.timeout, hard_end)
            rng = c.rng(seed, submitted)
            passed, msg = False, ""
            try:
                with tools.random_phase(rng):
                    if c.wants_seed:
                        c.run(proxy, rng, seed=seed)  # type: ignore[call-arg]
                    else:
                        c.run(proxy, rng)
                passed = True
            except WorkerFailure as exc:
                worker.close()
                msg = str(exc)
                if not msg.startswith(c.function):
                    msg = f"{c.function}(): {msg}"
            except NotImplementedError:
                msg = f"{c.function}() is not implemented yet (it raises NotImplementedError)"
            except StudentError as exc:
                msg = str(exc)
            except GradingFailure as exc:
                msg = str(exc)
            except Exception as exc:  # a check that breaks on odd data: that check only
                msg = (f"the check could not use what {c.function}() returned "
                       f"({type(exc).__name__}: {str(exc)[:200]})")
            if proxy.printed and not passed:
                msg += "\n  your code printed:\n" + proxy.printed[:1000]
            result(c, passed, msg)
    finally:
        if worker is not None:
            worker.close()
        libs.cleanup()
    return results


def _refused(path: Path, why: str, keys: list[str]) -> GradeReport:
    rep = GradeReport(path=path)
    rep.notes.append(f"refused: {why}")
    for key in keys:
        ex = get_exercise(key)
        rep.tests += [TestResult(ex.key, c.function, c.name, 0.0, c.points,
                                 f"not graded: {why}") for c in ex.checks]
    return rep


_UNSANDBOXED_SAID = False


def grade(path: str | os.PathLike[str] = "exercises", *, exercises: list[str] | None = None,
          seed: int = DEFAULT_SEED, output: str | os.PathLike[str] | None = None,
          allow_navbook: bool = False, stream: TextIO | None = None,
          verbose: bool = True, isolation: str | None = None,
          functions: list[str] | None = None,
          budget: float | None = SUBMISSION_BUDGET) -> GradeReport:
    """Grade a student's exercises folder or a single exercise file.

    Each exercise has its own deadline (the sum of its checks' timeouts, plus the import),
    and the whole submission a wall-clock ``budget`` (120 s by default; an honest
    submission needs about 20): once it has run out, the exercises not graded yet score 0
    with a message, so that a slow submission cannot cost the sum of every exercise's
    deadline.

    Parameters
    ----------
    path : path-like
        A folder (every ``exNN_*.py`` in it, searched recursively, is graded; exercises
        without a file score 0) or one file (only its exercise is graded; the worker sees
        the file's folder).
    exercises : list of str, optional
        Grade only these exercises (keys like ``"ex01_geometry"`` or ``"ex01"``).
    seed : int
        Base seed of the random test cases (each check derives its own from it).
    output : path-like, optional
        Where to write the Gradescope-style ``results.json`` (atomically); not written if
        ``None``.
    allow_navbook : bool
        Make navbook importable for the submission and do not flag its use. Only for
        navbook's own tests, which grade a reference solution that wraps navbook.
    stream : file, optional
        Where to print the score table (not printed if ``None``).
    verbose : bool
        Include the message of every failed check in the printed table.
    isolation : {"bwrap", "uid", "none"}, optional
        How the submission is isolated (default: the best available, see
        :func:`navbook.grading.sandbox.detect_isolation`).
    functions : list of str, optional
        Run only the checks of these student functions.
    budget : float or None
        The submission's total wall-clock budget in seconds (default 120); ``None``: only
        the exercises' own deadlines.

    Returns
    -------
    GradeReport

    Raises
    ------
    SubmissionRefused
        If ``path`` is, or contains, a symbolic link or a special file.
    """
    global _UNSANDBOXED_SAID
    t0 = time.perf_counter()
    deadline = None if budget is None else time.monotonic() + float(budget)
    p = Path(path)
    if not p.exists() and not p.is_symlink():
        raise FileNotFoundError(f"nothing to grade at {p}")
    check_no_symlinks(p)
    isolation = isolation or detect_isolation()
    report = GradeReport(path=p, isolation=isolation)
    cands = submission_candidates(p)
    if p.is_file() and not cands:
        raise ValueError(f"{p.name} is not an exercise file (names start with ex01_, ex02_, ...)")
    if exercises:
        keys = [get_exercise(k).key for k in exercises]
    elif p.is_file():
        keys = list(cands)
    else:
        ok, bad = available_exercises()
        keys = [e.key for e in ok]
        for k, why in bad.items():
            report.notes.append(f"exercise {k} is not available in this navbook ({why})")
    if isolation == "none" and not _UNSANDBOXED_SAID:
        report.notes.append(isolation_description("none"))
        _UNSANDBOXED_SAID = True
    src_root = p.parent if p.is_file() else p
    with tempfile.TemporaryDirectory(prefix="navbook-grade-") as tmp:
        os.chmod(tmp, 0o711)  # the sandbox's uid may traverse it, not list it
        staged = Path(tmp) / secrets.token_hex(8)
        staged.mkdir()
        graded = [f for files in cands.values() for f in files]
        report.notes += _stage(src_root, staged, graded if not p.is_file() else [p],
                               recursive=not p.is_file())
        for key in keys:
            ex = get_exercise(key)
            files = cands.get(key, [])
            if files:
                rel = files[0].relative_to(src_root)
                report.files[key] = str(rel)
                if len(files) > 1:
                    report.notes.append(
                        f"{key}: several files could be this exercise "
                        f"({', '.join(str(f.relative_to(src_root)) for f in files)}); graded "
                        f"{rel}. Remove or rename the others.")
            target = staged / report.files[key] if key in report.files else None
            if deadline is not None and time.monotonic() >= deadline:
                why = (f"not graded: the submission's total time budget ({budget:g} s) ran "
                       "out before this exercise (a slow import or slow functions in the "
                       "exercises graded before it)")
                if not any("total time budget" in n for n in report.notes):
                    report.notes.append(f"{key}: {why}; this and the following exercises "
                                        "score 0")
                report.tests += [TestResult(ex.key, c.function, c.name, 0.0, c.points, why)
                                 for c in ex.checks
                                 if functions is None or c.function in functions]
                continue
            try:
                report.tests += grade_exercise(ex, target, root=staged, seed=seed,
                                               allow_navbook=allow_navbook,
                                               isolation=isolation, notes=report.notes,
                                               functions=functions, deadline=deadline)
            except (Exception, WorkerFailure) as exc:  # costs this exercise only
                why = (f"the grader failed on this exercise ({type(exc).__name__}: "
                       f"{clean_text(exc, one_line=True)[:200]})")
                report.notes.append(f"{key}: {why}")
                report.tests += [TestResult(ex.key, c.function, c.name, 0.0, c.points,
                                            f"not graded: {why}") for c in ex.checks
                                 if functions is None or c.function in functions]
    report.execution_time = time.perf_counter() - t0
    if output is not None:
        report.write_json(output)
    if stream is not None:
        print(report.table(verbose=verbose), file=stream)
    return report


def _reraise(result: Any) -> Any:
    """``result``, or raise it if it is the exception a parallel grader returned."""
    if isinstance(result, BaseException):
        raise result
    return result


def grade_batch(folder: str | os.PathLike[str], *, seed: int = DEFAULT_SEED,
                exercises: list[str] | None = None, stream: TextIO | None = None,
                summary: str | os.PathLike[str] | None = None,
                unsandboxed: bool = False, isolation: str | None = None,
                results_dir: str | os.PathLike[str] | None = None,
                budget: float | None = SUBMISSION_BUDGET) -> dict[str, GradeReport]:
    """Grade every sub-folder of ``folder`` as one student's submission.

    Each student is graded by fresh workers; a failure costs only that student's checks.
    Writes each student's ``results.json`` (into the student's folder, or into
    ``results_dir/NAME.json``) and a CSV summary (one row per student, one column per
    graded function, then the total) to ``summary`` (default ``folder/summary.csv``), all
    after the student's workers are gone, atomically, never following symbolic links.
    A student folder that is or holds a symbolic link is refused (scored 0, with a note).

    Raises
    ------
    SandboxUnavailable
        If no sandbox is available and ``unsandboxed`` is not set.
    """
    isolation = isolation or detect_isolation()
    if isolation == "none" and not unsandboxed:
        raise SandboxUnavailable(
            "no sandbox is available here (bubblewrap cannot run and the grader is not "
            "root), so other people's submissions would run with your permissions; pass "
            "--unsandboxed to grade anyway")
    root = Path(folder)
    subs = sorted(d for d in root.iterdir() if not d.name.startswith(".")
                  and (d.is_dir() or d.is_symlink()) and d.name != "summary.csv")
    reports: dict[str, GradeReport] = {}
    all_keys = [get_exercise(k).key for k in exercises] if exercises else \
        [e.key for e in available_exercises()[0]]
    with hidden_from_workers(root):  # no worker reaches a classmate's original folder
        graded = dict(zip(subs, parallel_map(  # up to the cores, one grader process each
            lambda d: grade(d, exercises=exercises, seed=seed, isolation=isolation,
                            budget=budget), subs), strict=True))
    for d in subs:
        name = clean_text(d.name, one_line=True)
        try:
            rep = _reraise(graded[d])
        except SubmissionRefused as exc:
            rep = _refused(d, str(exc), all_keys)
        except (Exception, WorkerFailure) as exc:  # an internal error costs this student only
            rep = _refused(d, f"the grader failed on this submission ({type(exc).__name__}: "
                              f"{clean_text(exc)[:200]})", all_keys)
        reports[d.name] = rep
        out = (Path(results_dir) / f"{d.name}.json" if results_dir is not None
               else d / "results.json")
        unwritten = ""
        if d.is_symlink():
            unwritten = "the folder is a symbolic link"
        else:
            try:
                rep.write_json(out)
            except (OSError, ValueError) as exc:  # results.json a folder, a full disk, ...
                unwritten = f"{type(exc).__name__}: {clean_text(exc, one_line=True)[:200]}"
        if unwritten:
            rep.notes.append(f"results.json could not be written into this folder ({unwritten})")
        if stream is not None:
            print(f"{name}: {rep.score:g} / {rep.max_score:g}"
                  + (f" (its results.json was not written: {unwritten})"
                     if unwritten and not d.is_symlink() else ""), file=stream)
    cols: list[tuple[str, str]] = []
    for rep in reports.values():
        for k in rep.by_function():
            if k not in cols:
                cols.append(k)
    out = Path(summary) if summary is not None else root / "summary.csv"
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["submission"] + [f"{e}.{f}" for e, f in cols] + ["score", "max_score"])
    for name, rep in reports.items():
        bf = rep.by_function()
        w.writerow([clean_text(name, one_line=True)]
                   + [f"{bf.get(k, (0.0, 0.0))[0]:g}" for k in cols]
                   + [f"{rep.score:g}", f"{rep.max_score:g}"])
    write_atomic(out, buf.getvalue().encode("utf-8"))
    if stream is not None:
        print(f"summary written to {out}", file=stream)
    return reports
