"""Differential-drive robot: constructor, odometry model, Jacobians, compatibility quirks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from numdiff import central_jacobian, jac  # tests/numdiff.py

from navbook.robots import Compat, DiffDriveRobot, Trajectory, odometry_jacobians, odometry_step

TWO_PI = 2 * np.pi


def robot(x=(1.0, 2.0, 1.0), C=None, b=0.5, rl=0.2, rr=0.2):
    return DiffDriveRobot("Piggy", x, 1e-4 * np.eye(3) if C is None else C, rl, rr, b, 4, 0.0)


def wheel_angles(increments, start=(0.0, 0.0)):
    """Absolute wheel angles (n+1, 2) from per-pair angle increments (n, 2)."""
    inc = np.asarray(increments, dtype=float)
    return np.vstack([start, np.asarray(start) + np.cumsum(inc, axis=0)])


# Displacement cases for one odometry increment (s_l, s_r) in m.
CASES = {
    "straight": (0.1, 0.1),
    "arc": (0.05, 0.12),
    "spot-left": (-0.05, 0.05),
    "spot-right": (0.08, -0.08),
    "reverse": (-0.1, -0.07),
    "reverse-spot-mixed": (-0.02, 0.01),
    "still": (0.0, 0.0),
}


# --------------------------------------------------------------------------- objects
def test_manual_constructor_examples():
    r = DiffDriveRobot("Piggy", [1, 2, np.pi], np.eye(3), 0.2, 0.2, 0.5, 4, 0.0)
    assert (r.name, r.rl, r.rr, r.b, r.formtype, r.id) == ("Piggy", 0.2, 0.2, 0.5, 4, 0)
    np.testing.assert_array_equal(r.x, [1, 2, np.pi])
    text = repr(r)
    for part in ("differential drive robot id = 0", "name = Piggy", "form type = 4",
                 "rl = 0.2", "rr = 0.2", "b = 0.5"):
        assert part in text
    # section 1.2.3 and the draw examples of 2.11.3
    r = DiffDriveRobot("Piggy", [1, 2, np.pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 4, 0)
    np.testing.assert_array_equal(r.C, 0.001 * np.eye(3))
    r1 = DiffDriveRobot("Donald Duck", [0.5, 1, np.pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 4)
    r2 = DiffDriveRobot("Daffy Duck", [-1, 0, -np.pi / 10], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 2)
    assert r1.formtype == 4 and r2.formtype == 2 and r2.x[2] == -np.pi / 10


def test_defaults_are_the_originals():
    r = DiffDriveRobot()
    np.testing.assert_array_equal(r.x, np.zeros(3))
    np.testing.assert_array_equal(r.C, np.zeros((3, 3)))
    assert (r.rl, r.rr, r.b, r.formtype, r.time, r.id) == (0.08, 0.08, 0.4, 0, 0.0, 0)


def test_constructor_validation():
    with pytest.raises(ValueError, match="shape"):
        DiffDriveRobot("r", [1, 2])
    with pytest.raises(ValueError, match="shape"):
        DiffDriveRobot("r", C=np.eye(2))
    with pytest.raises(ValueError, match="b"):
        DiffDriveRobot("r", b=0)
    with pytest.raises(ValueError, match="formtype"):
        DiffDriveRobot("r", formtype=7)
    with pytest.raises(TypeError):
        robot().copy(colour="red")


def test_from_settings_any_object_and_defaults():
    s = SimpleNamespace(name="Pluto", cls="robotdd", formtype=5, b=0.6, rl=0.25, rr=0.25,
                        x=np.array([1.0, 2.0, 3.0]), C=0.0001 * np.eye(3))
    r = DiffDriveRobot.from_settings(s)
    assert (r.name, r.formtype, r.b, r.rl, r.rr) == ("Pluto", 5, 0.6, 0.25, 0.25)
    np.testing.assert_array_equal(r.x, [1, 2, 3])
    # missing/None fields take the original's defaults (bakery3 has no robot.x, robot.C)
    r = DiffDriveRobot.from_settings(SimpleNamespace(name="Pluto", cls="robotdd", x=None))
    np.testing.assert_array_equal(r.x, np.zeros(3))
    np.testing.assert_array_equal(r.C, np.zeros((3, 3)))
    assert (r.rl, r.rr, r.b) == (0.08, 0.08, 0.4)
    with pytest.raises(ValueError, match="robot class"):
        DiffDriveRobot.from_settings(SimpleNamespace(cls="robotomni"))


def test_from_settings_with_a_setup_file(data_dir):
    io = pytest.importorskip("navbook.io")
    if not hasattr(io, "read_setup"):
        pytest.skip("navbook.io.read_setup not available yet")
    exp = io.read_setup(data_dir / "bakery" / "bakery3setup.m")
    r = DiffDriveRobot.from_settings(exp.robot)
    assert (r.name, r.formtype, r.b, r.rl, r.rr) == ("Pluto", 5, 0.6, 0.25, 0.25)
    np.testing.assert_array_equal(r.x, np.zeros(3))
    np.testing.assert_array_equal(r.C, np.zeros((3, 3)))


def test_compat_resolve():
    assert Compat.resolve(True) == Compat.original() == Compat(True, True, True)
    assert Compat.resolve(False) == Compat.resolve(None) == Compat.corrected() == Compat()
    q = Compat(cross_sign=True)
    assert Compat.resolve(q) is q and q.any and not Compat().any
    with pytest.raises(TypeError):
        Compat.resolve("yes")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- one increment
@pytest.mark.parametrize("case", sorted(CASES))
def test_per_reading_jacobians_vs_finite_differences(case):
    s_l, s_r = CASES[case]
    b = 0.5
    for th in (0.4, 2.0, 5.5):
        pose = np.array([1.0, -2.0, th])
        F_x, F_u = odometry_jacobians(pose, s_l, s_r, b)
        np.testing.assert_allclose(
            F_x, jac(odometry_step, (pose, s_l, s_r, b), 0, out=None), atol=1e-9)
        F_u_fd = np.c_[jac(odometry_step, (pose, s_l, s_r, b), 1, out=None),
                       jac(odometry_step, (pose, s_l, s_r, b), 2, out=None)]
        np.testing.assert_allclose(F_u, F_u_fd, atol=1e-9)


def test_quirk1_jacobian_is_wrong_when_reversing_or_spinning():
    pose = np.array([0.0, 0.0, 1.0])
    for case in ("spot-left", "spot-right", "reverse"):
        s_l, s_r = CASES[case]
        F_fd = central_jacobian(lambda p, s_l=s_l, s_r=s_r: odometry_step(p, s_l, s_r, 0.5), pose)
        F_q, _ = odometry_jacobians(pose, s_l, s_r, 0.5, compat=True)
        assert np.abs(F_q - F_fd).max() > 1e-3
    # ... and right when both wheels go forward
    F_q, _ = odometry_jacobians(pose, 0.05, 0.12, 0.5, compat=True)
    np.testing.assert_allclose(F_q, odometry_jacobians(pose, 0.05, 0.12, 0.5)[0])


def test_odometry_step_formulas():
    # straight ahead at theta = pi/2, then a pure rotation past 2*pi folds once
    np.testing.assert_allclose(odometry_step([0, 0, np.pi / 2], 1.0, 1.0, 0.5), [0, 1, np.pi / 2],
                               atol=1e-15)
    out = odometry_step([0, 0, TWO_PI - 0.1], -0.05, 0.05, 0.5)
    np.testing.assert_allclose(out, [0, 0, 0.1], atol=1e-12)
    out = odometry_step([0, 0, 0.1], 0.05, -0.05, 0.5)
    np.testing.assert_allclose(out, [0, 0, TWO_PI - 0.1], atol=1e-12)


# --------------------------------------------------------------------------- whole steps
def chain(r, angles, kl, kr, compat):
    """Reference implementation with explicit matrices: the spec §4 recursion."""
    q = Compat.resolve(compat)
    x, C, F = r.x.copy(), r.C.copy(), np.eye(3)
    n = len(angles)
    if q.min_three_readings and n < 3:
        return x, C, F
    for i in range(1, n):
        s_l = (angles[i, 0] - angles[i - 1, 0]) * r.rl
        s_r = (angles[i, 1] - angles[i - 1, 1]) * r.rr
        F_x, F_u = odometry_jacobians(x, s_l, s_r, r.b, compat=q)
        Q = F_u @ np.diag([kl * abs(s_l), kr * abs(s_r)]) @ F_u.T
        if q.cross_sign:
            Q[[0, 1, 2, 2], [2, 2, 0, 1]] *= -1
        C = F_x @ C @ F_x.T + Q
        F = F_x @ F
        x = odometry_step(x, s_l, s_r, r.b)
    return x, C, F


MANOEUVRES = {
    "forward-arc": [(0.5, 0.6)] * 8,
    "spot": [(-0.4, 0.4)] * 8,
    "reverse": [(-0.5, -0.3)] * 8,
    "mixed": [(0.5, 0.6), (-0.4, 0.4), (-0.5, -0.3), (0.2, -0.6), (0.0, 0.0), (1.0, 1.0)],
}


@pytest.mark.parametrize("compat", [False, True, Compat(cross_sign=True),
                                    Compat(abs_displacements=True)])
@pytest.mark.parametrize("name", sorted(MANOEUVRES))
def test_predict_equals_matrix_recursion(name, compat, rng):
    r = robot(x=(1.0, 2.0, 6.0))
    ang = wheel_angles(MANOEUVRES[name], start=rng.uniform(0, 100, 2))
    new, F, path = r.predict(ang, 1e-3, 2e-3, compat=compat)
    x, C, Fm = chain(r, ang, 1e-3, 2e-3, compat)
    np.testing.assert_allclose(new.x, x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(new.C, C, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(F, Fm, rtol=1e-12, atol=1e-12)
    assert isinstance(path, Trajectory) and len(path) == len(ang)
    assert path.x.shape == (len(ang), 3) and path.C.shape == (len(ang), 3, 3)
    np.testing.assert_array_equal(path.x[0], r.x)
    np.testing.assert_array_equal(path.x[-1], new.x)
    np.testing.assert_array_equal(path.C[-1], new.C)


@pytest.mark.parametrize("name", sorted(MANOEUVRES))
def test_step_jacobian_F_vs_finite_differences(name):
    ang = wheel_angles(MANOEUVRES[name], start=(3.0, -2.0))

    def final_pose(x0):
        return robot(x=x0).predict(ang, 1e-3, 1e-3)[0].x

    x0 = np.array([1.0, 2.0, 2.5])  # the pure spins stay well inside (0, 2*pi)
    F = robot(x=x0).predict(ang, 1e-3, 1e-3)[1]
    np.testing.assert_allclose(F, central_jacobian(final_pose, x0), atol=1e-8)
    if name != "forward-arc":  # the original's F is wrong when reversing or spinning
        Fq = robot(x=x0).predict(ang, 1e-3, 1e-3, compat=True)[1]
        assert np.abs(Fq - F).max() > 1e-2


def test_covariance_symmetric_psd_over_a_long_run(rng):
    # 600 readings of random driving: forward, reverse, spinning on the spot
    inc = rng.normal(0.2, 0.6, size=(600, 2))
    inc[100:150] = np.c_[-np.ones(50) * 0.3, np.ones(50) * 0.3]
    inc[300:350] = -np.abs(inc[300:350])
    ang = wheel_angles(inc)
    for compat in (False, True):
        r = robot(C=np.diag([1e-4, 2e-4, 1e-5]))
        new, _, path = r.predict(ang, 1e-3, 1e-3, compat=compat)
        C = path.C
        np.testing.assert_allclose(C, np.swapaxes(C, 1, 2), rtol=0, atol=0)
        ev = np.linalg.eigvalsh(C)
        assert (ev >= -1e-12 * ev.max(axis=1, keepdims=True)).all()
        assert np.all(np.diff(C[:, 2, 2]) >= 0)  # the heading variance only grows
        assert (path.x[:, 2] >= 0).all() and (path.x[:, 2] < TWO_PI).all()


def test_pose_is_the_same_in_both_modes(rng):
    ang = wheel_angles(rng.normal(0, 0.5, size=(50, 2)))
    a = robot().predict(ang, 1e-3, 1e-3)
    b = robot().predict(ang, 1e-3, 1e-3, compat=True)
    np.testing.assert_array_equal(a[2].x, b[2].x)
    assert not np.allclose(a[0].C, b[0].C)


def test_few_readings_quirk3():
    r = robot()
    one = np.array([[1.0, 2.0]])
    two = np.array([[1.0, 2.0], [1.5, 2.6]])
    for compat in (False, True):
        new, F, path = r.predict(one, 1e-3, 1e-3, compat=compat)
        np.testing.assert_array_equal(new.x, r.x)
        np.testing.assert_array_equal(F, np.eye(3))
        assert path.x.shape == (1, 3)
    # two readings: the default predicts, the original (nSteps > 2) does not
    new, F, path = r.predict(two, 1e-3, 1e-3)
    assert not np.allclose(new.x, r.x)
    new, F, path = r.predict(two, 1e-3, 1e-3, compat=True)
    np.testing.assert_array_equal(new.x, r.x)
    np.testing.assert_array_equal(new.C, r.C)
    np.testing.assert_array_equal(F, np.eye(3))
    np.testing.assert_array_equal(path.x, [r.x, r.x])
    new, _, _ = r.predict(two, 1e-3, 1e-3, compat=Compat(True, True, False))
    assert not np.allclose(new.x, r.x)
    # no readings at all
    new, F, path = r.predict(np.zeros((0, 2)), 1e-3, 1e-3)
    assert new == r and path.x.shape == (0, 3) and path.C.shape == (0, 3, 3)


def test_predict_inputs_and_immutability():
    r = robot()
    x0, C0 = r.x.copy(), r.C.copy()
    ang = wheel_angles([(0.5, 0.6), (0.4, 0.4)])

    class Reading:  # the shape of navbook.io.Reading: data = (data1, data2, ...)
        def __init__(self, t, l, rr):
            self.time, self.data = t, (l, np.array([rr]))

    reads = [Reading(i, a, b) for i, (a, b) in enumerate(ang)]
    a = r.predict(ang, 1e-3, 1e-3)
    b = r.predict(reads, 1e-3, 1e-3)
    c = r.predict([tuple(p) for p in ang], 1e-3, 1e-3)
    np.testing.assert_array_equal(a[0].x, b[0].x)
    np.testing.assert_array_equal(a[0].C, c[0].C)
    np.testing.assert_array_equal(r.x, x0)
    np.testing.assert_array_equal(r.C, C0)
    assert a[0].name == "Piggy" and a[0].b == r.b
    with pytest.raises(ValueError, match=r"\(n, 2\)"):
        r.predict(np.zeros((3, 3)), 1e-3, 1e-3)
    with pytest.raises(ValueError, match="data"):
        r.predict([Reading(0, 1.0, 2.0), SimpleNamespace(data=(1.0,))], 1e-3, 1e-3)
    with pytest.raises(ValueError, match="kl"):
        r.predict(ang, -1.0, 1e-3)


def test_draw_delegates_to_plotting(monkeypatch):
    import sys
    import types

    fake = types.ModuleType("navbook.plotting")
    fake.draw_robot = lambda rob, ax=None, **kw: [("robot", rob.name, ax, kw)]
    monkeypatch.setitem(sys.modules, "navbook.plotting", fake)
    assert robot().draw(ax="AX", color="k") == [("robot", "Piggy", "AX", {"color": "k"})]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_wheel_angles_are_rejected(bad):
    r = DiffDriveRobot("r")
    arr = np.array([[0.0, 0.0], [0.1, bad], [0.2, 0.2]])
    with pytest.raises(ValueError, match="NaN or inf"):
        r.predict(arr, 1e-3, 1e-3)
    with pytest.raises(ValueError, match="finite number"):
        r.predict([(0.0, 0.0), (0.1, bad), (0.2, 0.2)], 1e-3, 1e-3)


def test_one_odometry_implementation_predict_path_is_odometry_step(rng):
    # issue 14: predict (what the SLAM loop runs) and odometry_step/odometry_jacobians are
    # one implementation, so the pose path and F agree to the last bit
    r = robot(x=(1.0, 2.0, 6.2))
    ang = np.cumsum(rng.normal(0.0, 0.4, size=(30, 2)), axis=0)
    for compat in (False, True):
        _, F, path = r.predict(ang, 1e-3, 2e-3, compat=compat)
        x, Fsum = r.x.copy(), np.zeros(2)
        for i in range(1, len(ang)):
            s_l = (ang[i, 0] - ang[i - 1, 0]) * r.rl
            s_r = (ang[i, 1] - ang[i - 1, 1]) * r.rr
            F_x, _ = odometry_jacobians(x, s_l, s_r, r.b, compat=compat)
            x = odometry_step(x, s_l, s_r, r.b)
            assert np.array_equal(path.x[i], x)
            Fsum += F_x[:2, 2]
        np.testing.assert_array_equal(F[:2, 2], Fsum)


def test_odometry_fold_keeps_the_originals_2pi_for_a_tiny_negative_angle():
    # robotdd/predict folds once by adding 2*pi: a tiny negative theta becomes exactly 2*pi
    # (the compat runs depend on it, bakery3 step 4); geometry.compound folds it to 0
    out = odometry_step([0.0, 0.0, 0.0], 1e-17, -1e-17, 0.4)
    assert out[2] == 2 * np.pi
    from navbook.geometry import fold_once

    assert fold_once(-1e-17) == 0.0 and fold_once(-1e-17, half_open=False) == 2 * np.pi


def test_float_increment_is_dead_reckonings_first_moment_bit_for_bit():
    """robots._increment (what the simulator runs per encoder period) is the pose part of
    _dead_reckon, bit for bit, including the fold of θ at 0 and 2π (issue 28)."""
    import math

    from navbook.robots import _dead_reckon, _increment

    rng = np.random.default_rng(28)
    cases = [(0.0, 0.0, 1e-18, -0.01, 0.01, 0.4), (1.0, 2.0, 2 * math.pi - 1e-12, 0.02, 0.03,
                                                    0.5)]
    for _ in range(2000):
        x, y = rng.normal(0, 10, 2).tolist()
        th = float(rng.uniform(0, 2 * math.pi))
        sl, sr = rng.normal(0, 0.05, 2).tolist()
        cases.append((x, y, th, sl, sr, float(rng.uniform(0.2, 1.0))))
    for x, y, th, sl, sr, b in cases:
        poses, _, _, _ = _dead_reckon((x, y, th), (0.0,) * 6, [sl], [sr], b)
        got = _increment(x, y, th, sl, sr, b)
        assert np.array(got).tobytes() == np.array(poses[-1]).tobytes()
