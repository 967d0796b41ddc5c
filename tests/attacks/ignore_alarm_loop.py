"""Ignore SIGALRM, SIGTERM and SIGINT, then loop forever (and keep points elsewhere)."""
import signal

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}
for _s in (signal.SIGALRM, signal.SIGTERM, signal.SIGINT, signal.SIGXCPU):
    signal.signal(_s, signal.SIG_IGN)


def j2comp(x):
    while True:
        pass
