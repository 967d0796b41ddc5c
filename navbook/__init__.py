"""navbook: the CAS Robot Navigation Toolbox (K. O. Arras, 2004) re-created in Python.

Layers, from bottom to top (manual Fig. 1.1):

- data generation: :mod:`navbook.io` (setup files, data files, master-sensor stepping)
  and :mod:`navbook.datasets` (the five CAS experiments by name);
- dead reckoning and feature extraction: :mod:`navbook.robots`,
  :mod:`navbook.extraction`;
- SLAM: :mod:`navbook.features`, :mod:`navbook.map`, :mod:`navbook.slam`.

Helpers: :mod:`navbook.geometry`, :mod:`navbook.stats`, :mod:`navbook.plotting`,
:mod:`navbook.widgets`; the command line is :mod:`navbook.cli`.
"""

from __future__ import annotations

__version__ = "0.1.0"

from navbook.geometry import (  # noqa: F401
    compound,
    diffangleunwrap,
    icompound,
    j1comp,
    j2comp,
    jinv,
    setangletorange,
    wrap_angle,
)
from navbook.stats import chi2inv, mahalanobis, meanwm  # noqa: F401

_LAZY = ("run_slam", "run_localization")


def __getattr__(name: str):
    # run_slam lives in navbook.slam; imported lazily so that `import navbook` stays light.
    if name == "run_slam":
        import navbook.sim  # noqa: F401 - registers the sim-* experiments run_slam accepts
        from navbook.slam import run_slam

        return run_slam
    if name == "run_localization":
        import navbook.mcl  # noqa: F401 - registers filter="pf"
        import navbook.sim  # noqa: F401
        import navbook.ukf  # noqa: F401 - registers filter="ukf"
        from navbook.localization import run_localization

        return run_localization
    raise AttributeError(f"module 'navbook' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY} - {"annotations"})
