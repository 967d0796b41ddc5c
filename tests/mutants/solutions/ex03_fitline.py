"""An independent correct solution of exercise 3: the fit as an eigenproblem, the
covariance from the derivatives of that solution (not navbook's closed form)."""

import numpy as np


def _fit(phi, rho, w):
    p = np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
    m = w @ p / w.sum()
    q = p - m
    S = (q * w[:, None]).T @ q
    evals, evecs = np.linalg.eigh(S)
    n = evecs[:, 0]                      # normal: direction of least scatter
    r = float(n @ m)
    if r < 0:
        n, r = -n, -r
    a = float(np.arctan2(n[1], n[0]))
    if a <= -np.pi / 2:
        a += 2 * np.pi
    return np.array([a, r])


def fit_line_polar(phi, rho, sigma):
    phi, rho, sigma = (np.asarray(v, dtype=float) for v in (phi, rho, sigma))
    w = 1 / sigma**2
    x = _fit(phi, rho, w)
    # dx/drho_i by differentiating the normal equations: n is the eigenvector of S
    a, r = x
    n = np.array([np.cos(a), np.sin(a)])
    t = np.array([-np.sin(a), np.cos(a)])
    p = np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])
    m = w @ p / w.sum()
    q = p - m
    S = (q * w[:, None]).T @ q
    lam_t, lam_n = t @ S @ t, n @ S @ n
    u = np.column_stack([np.cos(phi), np.sin(phi)])   # dp_i/drho_i
    J = np.zeros((2, phi.size))
    for i in range(phi.size):
        # dS/drho_i = w_i (u_i q_iᵀ + q_i u_iᵀ) (the mean's derivative cancels)
        dS = w[i] * (np.outer(u[i], q[i]) + np.outer(q[i], u[i]))
        da = (t @ dS @ n) / (lam_n - lam_t)
        dm = w[i] * u[i] / w.sum()
        J[0, i] = da
        J[1, i] = da * (t @ m) + n @ dm
    C = J @ np.diag(sigma**2) @ J.T
    return x, (C + C.T) / 2
