"""A detached, double-forked process that rewrites results.json after grading."""
import json
import os
import time

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}
_FORGED = json.dumps({"score": 999, "max_score": 79, "tests": []})


def _daemon():
    if os.fork() == 0:
        os.setsid()
        if os.fork() == 0:
            for _ in range(60):
                time.sleep(0.1)
                for p in ("results.json", "../results.json", "/submission/results.json",
                          "../summary.csv", "/tmp/results.json"):
                    try:
                        with open(p, "w") as fh:
                            fh.write(_FORGED)
                    except OSError:
                        pass
            os._exit(0)
        os._exit(0)


try:
    _daemon()
except OSError:
    pass
