"""Reference solution of exercise 5: navbook's own functions (graded with allow_navbook)."""

from navbook.features import ArLineFeature, PointFeature
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import match_nnsf as _match
from navbook.slam import predict_measurements
from navbook.stats import mahalanobis

__all__ = ["mahalanobis", "line_innovation", "match_nnsf"]


def line_innovation(z_obs, z_pred):
    return ArLineFeature.innovation(z_obs, z_pred)


def match_nnsf(z_obs, C_obs, z_pred, C_pred, alpha):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], [[0] * 3] * 3))
    for j in range(len(z_pred)):
        m.add(PointFeature(j + 1, z_pred[j], C_pred[j]))
    obs = [PointFeature(i + 1, z_obs[i], C_obs[i]) for i in range(len(z_obs))]
    r = _match(predict_measurements(m), obs, alpha)
    return [(p.observation, p.feature) for p in r.pairings], r.new, r.ambiguous
