"""Central finite differences, the yardstick for every analytical Jacobian in the tests."""

from __future__ import annotations

import numpy as np


def central_jacobian(f, x, h=1e-6):
    """Central finite-difference Jacobian of ``f`` at ``x``."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def jac(f, args, i, out=0, h=1e-6):
    """Central finite-difference Jacobian of ``f(*args)[out]`` w.r.t. ``args[i]``."""
    args = list(args)
    scalar = np.ndim(args[i]) == 0

    def g(v):
        a = args.copy()
        a[i] = float(v[0]) if scalar else v
        r = f(*a)
        return r[out] if out is not None else r

    J = central_jacobian(g, np.atleast_1d(args[i]), h)
    return J[..., 0] if scalar else J
