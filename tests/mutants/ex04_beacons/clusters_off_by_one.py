"""Off by one: the gap is tested between i-1 and i after appending i, so the point after
a gap stays in the cluster before it."""
import numpy as np

MUTANT = {"function": "cluster_points", "expect": "off by one"}


def cluster_points(points, threshdist):
    P = np.asarray(points, dtype=float)
    out, cur = [], []
    for i in range(len(P)):
        cur.append(i)
        if i > 0 and np.linalg.norm(P[i] - P[i - 1]) > threshdist:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    if np.linalg.norm(P[0] - P[-1]) <= threshdist and len(out) > 1:
        out[0] = out[-1] + out[0]
        out.pop()
    return [np.array(c) for c in out]
