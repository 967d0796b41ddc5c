"""Exercise 1: compound, inverse and their Jacobians.

Write the five functions below with numpy only (do not call navbook's versions; the
grader flags that). The statement is in ``ex01_geometry.ipynb``; run
``navbook grade ex01_geometry.py`` (or the notebook's last cell) to check your work.

A pose is ``x = (x, y, θ)``: a 1-D numpy array of shape ``(3,)`` in metres and radians.
Manual: 2.1.2 compound, 2.1.13 icompound, 2.1.14 j1comp, 2.1.15 j2comp, 2.1.16 jinv.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def compound(xij, xjk):
    """Compound two transforms head to tail: ``x_ik = x_ij ⊕ x_jk``.

    Parameters
    ----------
    xij, xjk : ndarray, shape (3,)

    Returns
    -------
    ndarray, shape (3,)
        ``x_ik``; its orientation folded once into ``[0, 2π)``.
    """
    raise NotImplementedError


def icompound(xij):
    """Inverse transform ``x_ji = ⊖x_ij``.

    Parameters
    ----------
    xij : ndarray, shape (3,)

    Returns
    -------
    ndarray, shape (3,)
        ``x_ji``; its orientation folded once into ``[0, 2π)``.
    """
    raise NotImplementedError


def j1comp(xij, xjk):
    """Jacobian of ``x_ij ⊕ x_jk`` with respect to ``x_ij``.

    Returns
    -------
    ndarray, shape (3, 3)
        Entry ``[i, k]`` is the derivative of output ``i`` by input ``k``.
    """
    raise NotImplementedError


def j2comp(xij):
    """Jacobian of ``x_ij ⊕ x_jk`` with respect to ``x_jk`` (it depends on ``x_ij`` only).

    Returns
    -------
    ndarray, shape (3, 3)
    """
    raise NotImplementedError


def jinv(xij):
    """Jacobian of ``⊖x_ij`` with respect to ``x_ij``.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    raise NotImplementedError
