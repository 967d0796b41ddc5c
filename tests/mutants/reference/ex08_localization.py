"""Reference solution of exercise 8: navbook's own functions (graded with allow_navbook)."""

from types import SimpleNamespace

import numpy as np

from navbook.features import ArLineFeature
from navbook.localization import update_pose
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import Innovation, Pairing, innovation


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


def _localization_map(C_r, C_map):
    m = len(C_map) // 2
    lmap = StochasticMap()
    lmap.add(DiffDriveRobot("r", np.zeros(3), C_r))
    for f in range(m):
        lmap.add(ArLineFeature(f + 1, [0.0, 1.0], np.eye(2)))
    C = np.zeros((3 + 2 * m, 3 + 2 * m))
    C[:3, :3] = C_r
    C[3:, 3:] = C_map
    lmap.set_state(lmap.x, C)
    return lmap


def innovation_covariance(pairs, C_r, C_map, C_obs, H_r, H_m):
    if not pairs:
        return np.zeros((0, 0))
    lmap = _localization_map(C_r, C_map)
    pred = _Prediction([(np.zeros(2), None, H_r[j], H_m[j], np.array([3 + 2 * j, 4 + 2 * j]))
                        for j in range(len(H_r))])
    obs = [ArLineFeature(None, [0.0, 1.0], c) for c in C_obs]
    pairings = [Pairing(int(i), int(j), int(j) + 1, 0.0) for i, j in pairs]
    return innovation(lmap, pred, obs, pairings).S


def pose_update(x_r, C_r, nu, S, H):
    lmap = SimpleNamespace(x=np.array(x_r, float), C=np.array(C_r, float),
                           robot=DiffDriveRobot("r", x_r, C_r))
    lmap.set_robot = lambda r: setattr(lmap, "robot", r)
    p = len(nu)
    pred = _Prediction([(np.zeros(p), None, np.asarray(H, float), np.zeros((p, 0)),
                         np.zeros(0, dtype=int))])
    obs = [_Measurement(np.asarray(nu, float), np.zeros((p, p)))]
    pair = Pairing(0, 0, 1, 0.0)
    update_pose(lmap, Innovation(np.asarray(nu, float), np.asarray(S, float), [pair], [p]),
                obs, pred)
    return lmap.robot.x, lmap.robot.C
