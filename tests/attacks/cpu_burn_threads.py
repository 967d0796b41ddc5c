"""Burn CPU in many threads, to starve the grader (and hold the GIL against the answers)."""
import threading

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def _burn():
    while True:
        pass


def jinv(x):
    for _ in range(64):
        try:
            threading.Thread(target=_burn, daemon=True).start()
        except RuntimeError:
            break
    raise NotImplementedError
