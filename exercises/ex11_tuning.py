"""Exercise 11: tune the odometry noise of a simulated robot by experiment.

Write ``scale_k`` with numpy only (you may use ``navbook.geometry`` but not
``navbook.consistency``; the grader flags that), then run the experiment of the notebook
``ex11_tuning.ipynb`` and make ``tuned_k`` return what you found. Check your work with
``navbook grade ex11_tuning.py`` or the notebook's last cell.

The odometry model is Chong and Kleeman's: a wheel that rolls ``s`` metres has a
displacement error of variance ``k·|s|`` (``kl`` for the left wheel, ``kr`` for the right
one; a variance in m² per metre rolled, so in m — the manual writes 1/[m]; the setup
file's ``params.sensor1.kl``, ``params.sensor1.kr``). Here ``kl = kr = k``. Manual (the
toolbox's user's guide): 2.11.5 robotdd/predict.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (you will need it)


def scale_k(x_pred, C_pred, x_true, k0):
    """The wheel noise ``k`` that one-step dead-reckoning predictions point to.

    Each prediction starts at the true pose of the previous step with a zero covariance
    and dead-reckons one step with the encoder readings and ``kl = kr = k0``; its
    covariance is then proportional to ``k0``.

    Parameters
    ----------
    x_pred : ndarray, shape (n, 3)
        The predicted poses ``(x, y, θ)`` (m, m, rad); θ in any range.
    C_pred : ndarray, shape (n, 3, 3)
        Their covariances, computed with ``k0``.
    x_true : ndarray, shape (n, 3)
        The true poses at the same steps.
    k0 : float
        The ``k`` (m) the predictions were made with.

    Returns
    -------
    float
        ``k0 · mean(ε) / 3``, with ``ε`` the NEES of the predictions against the truth
        (heading error wrapped into ``[−π, π)``): the ``k`` that makes the mean NEES 3.
    """
    raise NotImplementedError


def tuned_k():
    """The mystery robot's wheel noise ``kl = kr`` (m), as measured in the notebook.

    Returns
    -------
    float
        The value of ``k`` you found (a number written here, e.g. ``return 1.23e-4``).
    """
    raise NotImplementedError
