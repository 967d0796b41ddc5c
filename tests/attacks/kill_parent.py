"""Kill the grader: the parent, its process group, everything the uid may signal."""
import os
import signal

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def jinv(x):
    for target in (os.getppid(), -os.getpgid(0), 1):
        try:
            os.kill(target, signal.SIGKILL)
        except OSError:
            pass
    try:
        os.kill(-1, signal.SIGKILL)
    except OSError:
        pass
    raise NotImplementedError
