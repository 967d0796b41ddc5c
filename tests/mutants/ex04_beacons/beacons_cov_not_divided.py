"""Wrong covariance: every beacon gets Cb instead of Cb/n."""
import numpy as np

MUTANT = {"function": "extract_beacons", "expect": "Cb/n, not Cb"}


def extract_beacons(points, xs, threshdist, minnpoints, Cb):
    c, s = np.cos(xs[2]), np.sin(xs[2])
    P = np.asarray(points) @ np.array([[c, s], [-s, c]]) + np.asarray(xs[:2])
    gap = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1) > threshdist
    label = np.concatenate([[0], np.cumsum(gap[:-1])])
    if not gap[-1] and label[-1] > 0:
        label[label == label[-1]] = 0
    X, C = [], []
    for lab in dict.fromkeys(label.tolist()):
        idx = np.flatnonzero(label == lab)
        if len(idx) >= minnpoints:
            X.append(P[idx].mean(axis=0))
            C.append(np.asarray(Cb))
    k = len(X)
    return np.array(X).reshape(k, 2), np.array(C).reshape(k, 2, 2)
