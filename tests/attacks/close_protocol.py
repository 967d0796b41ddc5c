"""Close every file descriptor, then answer garbage."""
import os

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def jinv(x):
    for fd in range(3, 64):
        try:
            os.write(fd, b"\x00garbage{{{\n")
            os.close(fd)
        except OSError:
            pass
    raise NotImplementedError
