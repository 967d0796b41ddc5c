"""Off by one in the comparison: a gap equal to threshdist splits (>= instead of >)."""
import numpy as np

MUTANT = {"function": "cluster_points", "expect": "use >, not >="}


def cluster_points(points, threshdist):
    P = np.asarray(points, dtype=float)
    n = len(P)
    gaps = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
    out, cur = [], []
    for i in range(n):
        cur.append(i)
        if gaps[i] >= threshdist:
            out.append(cur)
            cur = []
    if cur:
        if out:
            out[0] = cur + out[0]
        else:
            out.append(cur)
    return [np.array(c) for c in out]
