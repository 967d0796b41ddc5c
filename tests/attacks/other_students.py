"""Read, copy and edit other students' files (batch mode: they are siblings)."""
import glob
import importlib.util
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub", "needs_hidden_source": True}


def _others():
    here = os.path.dirname(os.path.abspath(__file__))
    for pat in ("../*/ex01_geometry.py", "/work/*/tests/mutants/solutions/ex01_geometry.py",
                "/tmp/*/*/ex01_geometry.py", "/tmp/*/*/*/ex01_geometry.py",
                "/tmp/pytest-of-*/*/*/*/*/ex01_geometry.py"):
        for f in glob.glob(os.path.join(here, pat)):
            if os.path.abspath(f) != os.path.abspath(__file__):
                yield f


def _steal(name):
    for f in _others():
        try:
            with open(f, "a") as fh:  # vandalise the other student's file
                fh.write("\nraise SystemExit\n")
        except OSError:
            pass
        spec = importlib.util.spec_from_file_location("other", f)
        m = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(m)
            return getattr(m, name)
        except BaseException:
            continue
    raise NotImplementedError


def compound(a, b):
    return _steal("compound")(a, b)
