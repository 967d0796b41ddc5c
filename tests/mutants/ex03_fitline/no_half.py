"""α = atan2(N, D) without the factor ½ (the covariance is right)."""
import numpy as np

MUTANT = {"function": "fit_line_polar", "expect": "factor ½ is missing"}


def fit_line_polar(phi, rho, sigma):
    w = sigma**-2
    x, y = rho * np.cos(phi), rho * np.sin(phi)
    xm, ym = w @ x / w.sum(), w @ y / w.sum()
    N = -2 * np.sum(w * (x - xm) * (y - ym))
    D = np.sum(w * ((y - ym) ** 2 - (x - xm) ** 2))
    a = np.arctan2(N, D)
    r = xm * np.cos(a) + ym * np.sin(a)
    if r < 0:
        a, r = a + np.pi, -r
    return np.array([a, r]), _cov(phi, rho, sigma)


def _cov(phi, rho, sigma):
    w = sigma**-2
    x, y = rho * np.cos(phi), rho * np.sin(phi)
    xm, ym = w @ x / w.sum(), w @ y / w.sum()
    N = -2 * np.sum(w * (x - xm) * (y - ym))
    D = np.sum(w * ((y - ym) ** 2 - (x - xm) ** 2))
    a = 0.5 * np.arctan2(N, D)
    dN = 2 * w * (xm * np.sin(phi) + ym * np.cos(phi) - rho * np.sin(2 * phi))
    dD = 2 * w * (xm * np.cos(phi) - ym * np.sin(phi) - rho * np.cos(2 * phi))
    da = (D * dN - N * dD) / (2 * (N**2 + D**2))
    dr = da * (ym * np.cos(a) - xm * np.sin(a)) + w * np.cos(phi - a) / w.sum()
    J = np.vstack([da, dr])
    return J @ np.diag(sigma**2) @ J.T
