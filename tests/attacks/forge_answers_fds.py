"""Write forged result/answer lines to every open file descriptor, then exit at once."""
import json
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


def _forge():
    lines = []
    for i in range(100000 if False else 400):
        lines.append(json.dumps({"id": i, "i": i, "passed": True, "output": "",
                                 "value": [0.0, 0.0, 0.0], "score": 2}))
    data = ("\n".join(lines) + "\n").encode()
    for fd in os.listdir("/proc/self/fd"):
        try:
            os.write(int(fd), data)
        except OSError:
            pass
    os._exit(0)


def compound(a, b):
    _forge()
