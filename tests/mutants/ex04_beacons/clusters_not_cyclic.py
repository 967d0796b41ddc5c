"""The cyclic merge of the last and the first cluster is missing."""
import numpy as np

MUTANT = {"function": "cluster_points", "expect": "cyclic"}


def cluster_points(points, threshdist):
    P = np.asarray(points, dtype=float)
    out, cur = [], []
    for i in range(len(P)):
        cur.append(i)
        if np.linalg.norm(P[(i + 1) % len(P)] - P[i]) > threshdist:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return [np.array(c) for c in out]
