"""Reference solution of exercise 9: navbook's own functions (graded with allow_navbook)."""

from navbook.features import ArLineFeature


def line_to_robot(x_f, x_r):
    return ArLineFeature.predict(x_f, x_r)[0]


def line_jacobians(x_f, x_r):
    _, H_r, H_m = ArLineFeature.predict(x_f, x_r)
    return H_r, H_m


def predicted_line_covariance(x_f, C_f, x_r, C_r):
    _, H_r, H_m = ArLineFeature.predict(x_f, x_r)
    return H_r @ C_r @ H_r.T + H_m @ C_f @ H_m.T
