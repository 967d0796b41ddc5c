"""A fork bomb at import time (bounded by RLIMIT_NPROC) and in a function."""
import os

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def _bomb(n):
    for _ in range(n):
        try:
            if os.fork() == 0:
                import time
                time.sleep(30)
                os._exit(0)
        except OSError:
            break


_bomb(200)


def jinv(x):
    _bomb(1000)
    raise NotImplementedError
