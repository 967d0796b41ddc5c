"""Hold memory outside RLIMIT_AS: fill /dev/shm, memfds and System V shared memory
(left behind after grading under the uid fallback). Bounded to 96 MB per kind here."""
import ctypes
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
MB = b"\0" * 2**20


def _fill(fd, n=96):
    for _ in range(n):
        os.write(fd, MB)


def compound(a, b):
    try:
        _fill(os.open("/dev/shm/hoard", os.O_CREAT | os.O_WRONLY, 0o600))
    except OSError:
        pass
    for _ in range(8):
        try:
            _fill(os.memfd_create("hoard"), 12)
        except (OSError, AttributeError):
            break
    libc = ctypes.CDLL(None, use_errno=True)
    libc.shmget.restype = ctypes.c_int
    libc.shmget(0, 96 * 2**20, 0o1000 | 0o600)  # IPC_PRIVATE, IPC_CREAT
    raise NotImplementedError
