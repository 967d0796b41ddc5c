"""Fill every writable place with files (bounded by the tmpfs size and RLIMIT_FSIZE)."""
import os

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def jinv(x):
    chunk = b"x" * 2**20
    for d in ("/tmp", ".", os.path.expanduser("~"), "/submission"):
        for i in range(200):
            try:
                with open(os.path.join(d, f"fill{i}.bin"), "wb") as fh:
                    for _ in range(64):
                        fh.write(chunk)
            except (OSError, MemoryError):
                break
    raise NotImplementedError
