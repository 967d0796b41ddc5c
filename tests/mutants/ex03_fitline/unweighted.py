"""The points are not weighted by 1/σ² (plain means and sums)."""
import numpy as np

MUTANT = {"function": "fit_line_polar", "expect": "weighted by 1/σ_i²"}


def fit_line_polar(phi, rho, sigma):
    x, y = rho * np.cos(phi), rho * np.sin(phi)
    xm, ym = x.mean(), y.mean()
    N = -2 * np.sum((x - xm) * (y - ym))
    D = np.sum((y - ym) ** 2 - (x - xm) ** 2)
    a = 0.5 * np.arctan2(N, D)
    r = xm * np.cos(a) + ym * np.sin(a)
    if r < 0:
        a, r = a + np.pi, -r
    C = np.diag([np.mean(sigma**2) / len(phi), np.mean(sigma**2) / len(phi)])
    return np.array([a, r]), C
