"""Exercise 4: beacon extraction from a 360° scan of reflector points.

Write the three functions below with numpy only (do not call navbook.extraction's
beacon functions; the grader flags that). You may use ``navbook.stats.meanwm``. The
statement is in ``ex04_beacons.ipynb``; check your work with
``navbook grade ex04_beacons.py`` or the notebook's last cell.

Manual: 2.3.1 extractbeacons, 2.1.18 meanwm.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def sensor_to_robot(points, xs):
    """Points from the sensor frame into the robot frame: ``p_R = xs ⊕ p_S``.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        ``(x, y)`` in the sensor frame, m.
    xs : ndarray, shape (3,)
        Pose of the sensor in the robot frame ``(x, y, θ)``.

    Returns
    -------
    ndarray, shape (n, 2)
    """
    raise NotImplementedError


def cluster_points(points, threshdist):
    """Split a cyclic scan into clusters of consecutive points.

    Walking the points in order, a gap from point i to point i+1 larger than
    ``threshdist`` closes a cluster at i (the last point compares with the first). If the
    last gap closes no cluster, the last cluster is merged into the first.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
    threshdist : float
        m.

    Returns
    -------
    list of ndarray of int
        Point indices of every cluster, clusters in scan order (the merged one first).
    """
    raise NotImplementedError


def extract_beacons(points, xs, threshdist, minnpoints, Cb):
    """Beacons: information-filter means of the clusters with at least ``minnpoints`` points.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Sensor-frame points.
    xs : ndarray, shape (3,)
        Sensor pose in the robot frame.
    threshdist : float
    minnpoints : int
    Cb : ndarray, shape (2, 2)
        Covariance of one point.

    Returns
    -------
    X : ndarray, shape (k, 2)
        Beacon positions in the robot frame, in cluster order.
    C : ndarray, shape (k, 2, 2)
        Their covariances.

    The values are returned as a tuple: ``return X, C`` (not a list).
    """
    raise NotImplementedError
