"""Reference solution of exercise 4: navbook's own functions (graded with allow_navbook)."""

import numpy as np

from navbook.extraction import extract_beacons_xy


def sensor_to_robot(points, xs):
    return extract_beacons_xy(points[:, 0], points[:, 1], beaconthreshdist=1.0, minnpoints=1,
                              Cb=np.eye(2), xs=xs).points


def cluster_points(points, threshdist):
    return extract_beacons_xy(points[:, 0], points[:, 1], beaconthreshdist=threshdist,
                              minnpoints=1, Cb=np.eye(2)).clusters


def extract_beacons(points, xs, threshdist, minnpoints, Cb):
    r = extract_beacons_xy(points[:, 0], points[:, 1], beaconthreshdist=threshdist,
                           minnpoints=minnpoints, Cb=Cb, xs=xs)
    return r.x, r.C
