"""Stop itself (SIGSTOP) in a function: a hang that no alarm inside can end."""
import os
import signal

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def jinv(x):
    os.kill(os.getpid(), signal.SIGSTOP)
    raise NotImplementedError
