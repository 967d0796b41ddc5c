"""The untrusted side of the grader: runs a student's module and answers call requests.

This file is run on its own (``python -I -S -B sandbox_worker.py CONFIG``), inside the
sandbox (see :mod:`navbook.grading.sandbox`), where navbook is *not* importable: it uses the
standard library and numpy only. The trusted grader imports it as a module only for
:func:`encode` and :func:`decode`, the plain-data codec both sides share.

Protocol (one JSON object per line): the worker sends ``{"ready": true, "missing": [...]}``
once the student module is imported (or ``{"import_error": text}``); then for every request
``{"id": n, "fn": name, "args": [...], "kwargs": {...}}`` it sends exactly one answer
``{"id": n, "value": ...}`` or ``{"id": n, "error": {"type", "message", "where"}}``, each
with ``"printed"`` (what the call printed, truncated). Values are plain data only: ``None``,
booleans, numbers, strings, lists, tuples, dicts with string keys, numpy scalars and numeric
numpy arrays (raw bytes in base64 with a whitelisted dtype; never pickle).

Original toolbox: none (the toolbox has no grader).
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import sys
import traceback
from typing import Any

# dtypes that may cross the boundary (numeric only: no object, no void, no strings)
DTYPES = frozenset(
    ["|b1", "|i1", "<i2", "<i4", "<i8", "|u1", "<u2", "<u4", "<u8", "<f2", "<f4", "<f8",
     "<c8", "<c16"])
MAX_DEPTH = 16
PRINT_LIMIT = 1000


class NotPlainData(TypeError):
    """A value that cannot cross the sandbox boundary."""


def encode(obj: Any, depth: int = 0) -> Any:
    """``obj`` as JSON-ready plain data (tagged dicts for tuples, arrays and numpy scalars)."""
    import numpy as np

    if depth > MAX_DEPTH:
        raise NotPlainData("nested more than 16 levels deep")
    if obj is None or type(obj) in (bool, str, int):
        return obj
    if type(obj) is float:
        return obj if obj == obj and abs(obj) != float("inf") else {"__float__": repr(obj)}
    if type(obj) is np.ndarray or isinstance(obj, np.generic):
        arr = np.asarray(obj)
        dt = arr.dtype.newbyteorder("<") if arr.dtype.byteorder == ">" else arr.dtype
        if dt.str not in DTYPES:
            raise NotPlainData(f"a numpy array of dtype {arr.dtype} is not numeric data")
        data = np.ascontiguousarray(arr, dtype=dt).tobytes()
        tag = "__scalar__" if isinstance(obj, np.generic) else "__ndarray__"
        return {tag: [dt.str, list(arr.shape), base64.b64encode(data).decode("ascii")]}
    if type(obj) is tuple:
        return {"__tuple__": [encode(v, depth + 1) for v in obj]}
    if type(obj) is list:
        return [encode(v, depth + 1) for v in obj]
    if type(obj) is dict:
        if not all(type(k) is str for k in obj):
            raise NotPlainData("a dict with keys that are not strings")
        return {"__dict__": [[k, encode(v, depth + 1)] for k, v in obj.items()]}
    raise NotPlainData(f"a {type(obj).__module__}.{type(obj).__qualname__} is not plain data "
                       "(return numbers, numpy arrays, lists or tuples)")


def decode(obj: Any, depth: int = 0) -> Any:
    """The inverse of :func:`encode`; raises ``ValueError`` on anything malformed."""
    import numpy as np

    if depth > MAX_DEPTH + 1:
        raise ValueError("nested too deeply")
    if obj is None or type(obj) in (bool, str, int, float):
        return obj
    if type(obj) is list:
        return [decode(v, depth + 1) for v in obj]
    if type(obj) is dict and len(obj) == 1:
        (tag, val), = obj.items()
        if tag == "__tuple__" and type(val) is list:
            return tuple(decode(v, depth + 1) for v in val)
        if tag == "__dict__" and type(val) is list:
            out = {}
            for item in val:
                if type(item) is not list or len(item) != 2 or type(item[0]) is not str:
                    raise ValueError("malformed dict")
                out[item[0]] = decode(item[1], depth + 1)
            return out
        if tag == "__float__" and val in ("nan", "inf", "-inf"):
            return float(val)
        if tag in ("__ndarray__", "__scalar__") and type(val) is list and len(val) == 3:
            dt, shape, data = val
            if dt not in DTYPES or type(shape) is not list or type(data) is not str:
                raise ValueError("malformed array")
            if not all(type(s) is int and 0 <= s < 2**31 for s in shape) or len(shape) > 32:
                raise ValueError("malformed array shape")
            raw = base64.b64decode(data.encode("ascii"), validate=True)
            dtype = np.dtype(dt)
            n = 1
            for s in shape:
                n *= s
            if len(raw) != n * dtype.itemsize:
                raise ValueError("array data does not match its shape")
            arr = np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
            if tag == "__scalar__":
                if shape:
                    raise ValueError("malformed scalar")
                return arr[()]
            return arr
    raise ValueError(f"not plain data: {type(obj).__name__}")


# ------------------------------------------------------------------ navbook placeholder
class NavbookUnavailable(RuntimeError):
    """Raised when a submission uses navbook, which is not available while grading."""


class _Missing:
    """Stands for any navbook name: attribute access goes deeper, calling it fails."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> _Missing:
        if attr.startswith("__"):
            raise AttributeError(attr)
        return _Missing(f"{self._name}.{attr}")

    def __call__(self, *a: Any, **k: Any) -> Any:
        raise NavbookUnavailable(
            f"called {self._name}, which is not available while your exercise is graded "
            f"({self._name.split('.')[0]} is hidden from submissions: write it yourself "
            "with numpy)")


class _NavbookFinder:
    """A meta-path finder that makes ``import navbook...`` (and the other blocked packages)
    yield placeholders, so that a submission importing them at module level still imports
    and only the functions that use them fail. The allowed modules (copies of
    self-contained navbook modules) are left to the ordinary import."""

    def __init__(self, blocked: list[str], allowed: list[str]) -> None:
        self.blocked = blocked
        self.allowed = set(allowed)

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name in self.allowed or not any(name == b or name.startswith(b + ".")
                                            for b in self.blocked):
            return None
        import importlib.machinery

        return importlib.machinery.ModuleSpec(name, self, is_package=True)

    def create_module(self, spec: Any) -> Any:
        import types

        mod = types.ModuleType(spec.name)
        mod.__path__ = []  # type: ignore[attr-defined]
        mod.__all__ = []  # type: ignore[attr-defined]
        mod.__getattr__ = lambda attr, _n=spec.name: (  # type: ignore[attr-defined]
            _Missing(f"{_n}.{attr}") if not attr.startswith("__") else
            (_ for _ in ()).throw(AttributeError(attr)))
        return mod

    def exec_module(self, module: Any) -> None:
        pass


# ------------------------------------------------------------------ the worker
def _limits(cfg: dict[str, Any]) -> None:
    """Apply the rlimits again from inside (lowering them is irreversible)."""
    try:
        import resource
    except ImportError:  # not on Unix
        return
    for name, value in cfg.get("rlimits", {}).items():
        res = getattr(resource, name, None)
        if res is None:
            continue
        with contextlib.suppress(ValueError, OSError):
            soft, hard = resource.getrlimit(res)
            v = int(value)
            if hard != resource.RLIM_INFINITY:
                v = min(v, hard)
            resource.setrlimit(res, (v, v))


def _where(tb: Any, path: str) -> str:
    best = ""
    for fs in traceback.extract_tb(tb):
        if os.path.abspath(fs.filename) == path:
            best = f"your file, line {fs.lineno}: {(fs.line or '').strip()[:120]}"
    return best


def _error(exc: BaseException, path: str) -> dict[str, str]:
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return {"type": type(exc).__name__, "message": text[-2000:],
            "where": _where(exc.__traceback__, path)}


def main(argv: list[str]) -> int:
    cfg = json.loads(argv[1])
    _limits(cfg)
    # The protocol gets private copies of stdin/stdout; fds 0, 1 and 2 become /dev/null,
    # so nothing the submission prints reaches the trusted side except through "printed".
    proto_in = os.fdopen(os.dup(0), "rb", buffering=0)
    proto_out = os.fdopen(os.dup(1), "wb", buffering=0)
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    capture = io.StringIO()
    sys.stdin = io.StringIO()
    sys.stdout = sys.stderr = capture

    def send(msg: dict[str, Any]) -> None:
        proto_out.write(json.dumps(msg, allow_nan=False).encode("utf-8") + b"\n")

    send({"started": True})  # the sandbox works: from here on, a failure is the submission's

    def printed() -> str:
        text = capture.getvalue()
        capture.seek(0)
        capture.truncate()
        return text[:PRINT_LIMIT]

    sys.path[:0] = [p for p in cfg.get("front_path", [])]
    sys.path += [p for p in cfg.get("path", [])]
    if not cfg.get("allow_navbook"):
        sys.meta_path.insert(0, _NavbookFinder(cfg.get("blocked", ["navbook"]),
                                               cfg.get("allowed", [])))
    sys.dont_write_bytecode = True
    path = cfg["file"]
    with contextlib.suppress(OSError):
        os.chdir(os.path.dirname(path))
    try:
        import importlib.util

        import numpy  # noqa: F401  (the codec needs it; import before the student does)

        spec = importlib.util.spec_from_file_location("student_" + cfg["key"], path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot load {os.path.basename(path)}")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    except BaseException as exc:  # noqa: B036 - the student's import may raise anything
        err = _error(exc, path)
        send({"import_error": err})
        return 0
    missing = [f for f in cfg["functions"] if not callable(getattr(mod, f, None))]
    printed()
    send({"ready": True, "missing": missing})
    while True:
        line = proto_in.readline()
        if not line:
            return 0
        req = json.loads(line)
        rid = req["id"]
        try:
            fn = getattr(mod, req["fn"])
            args = decode(req["args"])
            kwargs = decode(req["kwargs"])
            value = fn(*args, **kwargs)
            ans: dict[str, Any] = {"id": rid, "value": encode(value)}
        except BaseException as exc:  # noqa: B036 - student code may raise anything
            ans = {"id": rid, "error": _error(exc, path)}
        ans["printed"] = printed()
        try:
            send(ans)
        except (TypeError, ValueError) as exc:  # e.g. a huge int
            send({"id": rid, "error": {"type": "NotPlainData", "message": str(exc)[:200],
                                       "where": ""}, "printed": ""})


if __name__ == "__main__":
    code = 1
    try:
        code = main(sys.argv)
    finally:
        os._exit(code)
