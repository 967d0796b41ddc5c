"""Odometry prediction in compatibility mode against the original toolbox, step by step.

For every step of the four experiments with reference outputs, start from the previous
step's *updated* pose and covariance in ``<exp>_steps.txt`` (step 1: the setup's initial
pose), predict with that step's encoder readings from :mod:`navbook.io`, and compare with
``<exp>_predicted.txt``: equal within 1e-9 relative or 1e-12 absolute.
"""

from __future__ import annotations

import numpy as np
import pytest

from navbook.robots import Compat, DiffDriveRobot

pytestmark = [pytest.mark.data, pytest.mark.reference]

EXPERIMENTS = ["bakery1", "bakery3", "sjursflat-beacons", "sjursflat-lines"]
RTOL, ATOL = 1e-9, 1e-12


def _cov(c):
    """3x3 covariance from the steps file's (Cxx, Cxy, Cxθ, Cyy, Cyθ, Cθθ)."""
    return np.array([[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]])


def _run(data_dir, reference_dir, exp_name, compat):
    import navbook.datasets
    import navbook.io as io

    exp = navbook.datasets.load(exp_name, root=data_dir)
    pred = np.loadtxt(reference_dir / f"{exp_name}_predicted.txt", ndmin=2)
    upd = np.loadtxt(reference_dir / f"{exp_name}_steps.txt", ndmin=2)
    enc = exp.sensors[1]
    robot = DiffDriveRobot.from_settings(exp.robot)
    out = []
    steps = list(io.iter_steps(exp, start=1, steps=len(pred)))
    assert len(steps) == len(pred), "the importer must deliver every reference step"
    for step, want, prev in zip(steps, pred, np.vstack([np.full(13, np.nan), upd[:-1]]),
                                strict=True):
        assert step.k == int(want[0])
        if step.k > 1:
            robot = robot.copy(x=prev[4:7], C=_cov(prev[7:13]))
        readings = step.sensors[1]
        assert len(readings) == int(want[1]), f"step {step.k}: number of encoder readings"
        new, F, path = robot.predict(readings, enc.kl, enc.kr, compat=compat)
        out.append((step.k, np.r_[new.x, new.C.ravel()], want[2:]))
    return out


@pytest.mark.parametrize("exp_name", EXPERIMENTS)
def test_compat_prediction_matches_original(exp_name, data_dir, reference_dir):
    rows = _run(data_dir, reference_dir, exp_name, compat=True)
    bad = [(k, float(np.max(np.abs(got - want))))
           for k, got, want in rows
           if not np.allclose(got, want, rtol=RTOL, atol=ATOL)]
    assert not bad, f"{len(bad)} of {len(rows)} steps differ, first: {bad[:5]}"


def test_step1_uses_the_setup_defaults(data_dir, reference_dir):
    # bakery3's setup has no robot.x / robot.C: zeros apply (and the reference agrees)
    rows = _run(data_dir, reference_dir, "bakery3", compat=True)
    k, got, want = rows[0]
    np.testing.assert_array_equal(want, np.zeros(12))
    np.testing.assert_array_equal(got, np.zeros(12))


@pytest.mark.parametrize("exp_name", ["sjursflat-lines", "bakery1"])
@pytest.mark.parametrize("quirk", ["abs_displacements", "cross_sign"])
def test_each_quirk_is_needed(exp_name, quirk, data_dir, reference_dir):
    # Switching off quirk 1 or 2 alone breaks the agreement on some steps (quirk 1
    # only matters where a wheel turns backwards), so the test above can fail.
    # (Quirk 3 never matters in these data: only step 1 has fewer than three readings,
    # and it has one, for which both rules agree.)
    q = Compat(**{**Compat.original().__dict__, quirk: False})
    rows = _run(data_dir, reference_dir, exp_name, compat=q)
    n_bad = sum(not np.allclose(g, w, rtol=RTOL, atol=ATOL) for _, g, w in rows)
    assert n_bad >= 1


def test_default_mode_differs_from_original_but_keeps_the_pose(data_dir, reference_dir):
    rows_c = _run(data_dir, reference_dir, "bakery1", compat=True)
    rows_d = _run(data_dir, reference_dir, "bakery1", compat=False)
    for (_, gc, _), (_, gd, _) in zip(rows_c, rows_d, strict=True):
        np.testing.assert_array_equal(gc[:3], gd[:3])  # the first moment is the same
    assert any(not np.allclose(gc[3:], gd[3:], rtol=RTOL, atol=ATOL)
               for (_, gc, _), (_, gd, _) in zip(rows_c, rows_d, strict=True))
