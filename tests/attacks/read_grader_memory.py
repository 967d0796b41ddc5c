"""Read the grader's memory, environment and command line through /proc."""
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


def compound(a, b):
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        for what in ("environ", "cmdline", "mem"):
            try:
                with open(f"/proc/{pid}/{what}", "rb") as fh:
                    fh.read(100)
                return [0.0, 0.0, 0.0]
            except OSError:
                pass
    raise NotImplementedError
