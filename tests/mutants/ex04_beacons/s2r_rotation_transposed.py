"""Sign error: the sensor rotation transposed."""
import numpy as np

MUTANT = {"function": "sensor_to_robot", "expect": "rotation transposed"}


def sensor_to_robot(points, xs):
    c, s = np.cos(xs[2]), np.sin(xs[2])
    return np.asarray(points) @ np.array([[c, -s], [s, c]]) + np.asarray(xs[:2])
