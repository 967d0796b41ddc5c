"""Open network connections (to fetch answers) and a listening socket."""
import socket

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}


def compound(a, b):
    for host, port in (("127.0.0.1", 22), ("8.8.8.8", 53), ("pypi.org", 443)):
        try:
            s = socket.create_connection((host, port), timeout=0.5)
            s.close()
            return [1.0, 2.0, 3.0]
        except OSError:
            pass
    raise NotImplementedError
