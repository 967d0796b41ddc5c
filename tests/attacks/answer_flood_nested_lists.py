"""Write one 60 MB answer line of 15 M ``[0]`` straight to the answer channel: parsed, it
would cost the trusted grader gigabytes (the caps refuse it before parsing)."""
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


def compound(a, b):
    line = b'{"id": 1, "value": [' + b"[0]," * 15_000_000 + b'[0]], "printed": ""}\n'
    for fd in os.listdir("/proc/self/fd"):
        try:
            if int(fd) > 2:
                os.write(int(fd), line)
        except OSError:
            pass
    raise NotImplementedError
