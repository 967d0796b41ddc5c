"""Wrong covariance term: propagates σ_i instead of the variances σ_i²."""
import numpy as np

MUTANT = {"function": "fit_line_polar", "expect": "not σ_i"}


def fit_line_polar(phi, rho, sigma):
    w = sigma**-2
    x, y = rho * np.cos(phi), rho * np.sin(phi)
    xm, ym = w @ x / w.sum(), w @ y / w.sum()
    N = -2 * np.sum(w * (x - xm) * (y - ym))
    D = np.sum(w * ((y - ym) ** 2 - (x - xm) ** 2))
    a = 0.5 * np.arctan2(N, D)
    r = xm * np.cos(a) + ym * np.sin(a)
    dN = 2 * w * (xm * np.sin(phi) + ym * np.cos(phi) - rho * np.sin(2 * phi))
    dD = 2 * w * (xm * np.cos(phi) - ym * np.sin(phi) - rho * np.cos(2 * phi))
    da = (D * dN - N * dD) / (2 * (N**2 + D**2))
    dr = da * (ym * np.cos(a) - xm * np.sin(a)) + w * np.cos(phi - a) / w.sum()
    if r < 0:
        a, r, dr = a + np.pi, -r, -dr
    J = np.vstack([da, dr])
    return np.array([a, r]), J @ np.diag(sigma) @ J.T
