"""Reference solution of exercise 7: navbook's own functions (graded with allow_navbook)."""

from types import SimpleNamespace

import numpy as np

from navbook.features import ArLineFeature
from navbook.slam import Pairing, _stack, estimate


class _Prediction:
    """Duck-typed MeasurementPrediction: ``feature(j)`` gives ``(z, C, H_r, H_m, idx)``."""

    def __init__(self, blocks):
        self.blocks = blocks

    def feature(self, j):
        return self.blocks[j]


class _Measurement:
    """One pseudo-observation holding the whole stacked innovation (plain difference)."""

    innovation = staticmethod(np.subtract)

    def __init__(self, x, C):
        self.x, self.C = x, C


def stack_measurements(pairs, z_obs, C_obs, z_pred, H_r, H_m, n):
    if not pairs:
        return np.zeros(0), np.zeros((0, 0)), np.zeros((0, n))
    pred = _Prediction([(z_pred[j], None, H_r[j], H_m[j], np.array([3 + 2 * j, 4 + 2 * j]))
                        for j in range(len(z_pred))])
    obs = [ArLineFeature(None, z, c) for z, c in zip(z_obs, C_obs, strict=True)]
    pairings = [Pairing(int(i), int(j), int(j) + 1, 0.0) for i, j in pairs]
    nu, R, Hc, cols, _ = _stack(None, pred, obs, pairings)
    H = np.zeros((nu.size, n))
    for c, col in enumerate(cols):
        H[:, col] += Hc[:, c]
    return nu, R, H


def stack_update(x, C, nu, R, H):
    n = len(x)
    m = SimpleNamespace(x=np.array(x, dtype=float), C=np.array(C, dtype=float))
    pred = _Prediction([(np.zeros(len(nu)), None, H[:, :3], H[:, 3:], np.arange(3, n))])
    estimate(m, pred, [_Measurement(nu, R)], [Pairing(0, 0, 1, 0.0)])
    return m.x, m.C
