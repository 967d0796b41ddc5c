"""An independent correct solution of exercise 4 (functions do not call each other)."""

import numpy as np


def sensor_to_robot(points, xs):
    c, s = np.cos(xs[2]), np.sin(xs[2])
    return np.asarray(points) @ np.array([[c, s], [-s, c]]) + np.asarray(xs[:2])


def cluster_points(points, threshdist):
    P = np.asarray(points, dtype=float)
    n = len(P)
    nxt = np.vstack([P[1:], P[:1]])
    breaks = [i for i in range(n) if np.linalg.norm(nxt[i] - P[i]) > threshdist]
    if not breaks:
        return [np.arange(n)]
    clusters, start = [], 0
    for e in breaks:
        clusters.append(list(range(start, e + 1)))
        start = e + 1
    if start < n:  # the last gap closed nothing: the tail belongs to the first cluster
        clusters[0] = list(range(start, n)) + clusters[0]
    return [np.array(c) for c in clusters]


def extract_beacons(points, xs, threshdist, minnpoints, Cb):
    c, s = np.cos(xs[2]), np.sin(xs[2])
    P = np.asarray(points) @ np.array([[c, s], [-s, c]]) + np.asarray(xs[:2])
    gap = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1) > threshdist
    label = np.concatenate([[0], np.cumsum(gap[:-1])])
    if not gap[-1] and label[-1] > 0:
        label[label == label[-1]] = 0
    X, C = [], []
    for lab in dict.fromkeys(label.tolist()):   # in order of first appearance
        idx = np.flatnonzero(label == lab)
        if len(idx) >= minnpoints:
            X.append(P[idx].mean(axis=0))     # equal covariances: the plain mean
            C.append(np.asarray(Cb) / len(idx))
    k = len(X)
    return np.array(X).reshape(k, 2), np.array(C).reshape(k, 2, 2)
