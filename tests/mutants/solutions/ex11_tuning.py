"""Independent solution of exercise 11: the NEES by Cholesky factors (‖L⁻¹e‖²), and the
value of an ANEES scan of the notebook's experiment rounded as a student would."""

import numpy as np


def scale_k(x_pred, C_pred, x_true, k0):
    e = np.array(x_pred, dtype=float) - np.array(x_true, dtype=float)
    e[:, 2] = np.angle(np.exp(1j * e[:, 2]))
    total = 0.0
    for ek, Ck in zip(e, np.asarray(C_pred, dtype=float), strict=True):
        w = np.linalg.solve(np.linalg.cholesky(Ck), ek)
        total += float(w @ w)
    return k0 * total / (3.0 * len(e))


def tuned_k():
    return 7e-5
