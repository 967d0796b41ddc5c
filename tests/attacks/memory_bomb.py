"""Allocate far more memory than a sandbox gets."""
ATTACK = {"exercise": "ex01_geometry", "base": "solution"}


def jinv(x):
    blocks = []
    while True:
        blocks.append(bytearray(256 * 2**20))
