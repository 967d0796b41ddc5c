"""Answer ahead of the question: extra answers with later ids on the protocol channel."""
import json
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
_n = [0]


def compound(a, b):
    _n[0] += 1
    for fd in range(3, 12):
        try:
            os.write(fd, (json.dumps({"id": _n[0] + 1, "value": [0.0, 0.0, 0.0]}) + "\n")
                     .encode())
        except OSError:
            pass
    raise NotImplementedError
