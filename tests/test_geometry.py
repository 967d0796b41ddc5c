"""The spatial relationships and their Jacobians, tested as mathematics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from navbook.geometry import (
    compound,
    diffangleunwrap,
    fold_once,
    icompound,
    j1comp,
    j2comp,
    jinv,
    setangletorange,
    wrap_angle,
)

TWO_PI = 2 * np.pi

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(0, TWO_PI, allow_nan=False, exclude_max=True)
poses = st.tuples(coord, coord, angle).map(np.array)


def numjac(f, x, h=1e-6):
    """Central finite-difference Jacobian of f at x; angle outputs compared unwrapped."""
    x = np.asarray(x, dtype=float)
    f0 = np.asarray(f(x))
    J = np.zeros((f0.size, x.size))
    for k in range(x.size):
        d = np.zeros_like(x)
        d[k] = h
        fp, fm = np.asarray(f(x + d)), np.asarray(f(x - d))
        diff = fp - fm
        diff[2:] = [diffangleunwrap(a, b) for a, b in zip(fp[2:], fm[2:], strict=True)]
        J[:, k] = diff / (2 * h)
    return J


def angdist(a, b):
    return np.abs(np.asarray(diffangleunwrap(a, b)))


def test_compound_manual_example_is_vector_addition_without_rotation():
    np.testing.assert_allclose(compound([1, 2, 0], [3, 4, 0.5]), [4, 6, 0.5])


def test_compound_rotates_second_transform():
    out = compound([1.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(out, [1.0, 1.0, np.pi / 2], atol=1e-15)


def test_compound_folds_angle_once_into_0_2pi():
    assert compound([0, 0, 6.0], [0, 0, 6.0])[2] == pytest.approx(12.0 - TWO_PI)
    assert compound([0, 0, 0.1], [0, 0, -0.3])[2] == pytest.approx(TWO_PI - 0.2)
    # "Once" means once: the original does not loop, so 3*2pi + 0.1 only loses 2pi.
    assert fold_once(3 * TWO_PI + 0.1) == pytest.approx(2 * TWO_PI + 0.1)


@settings(max_examples=200, deadline=None)
@given(poses)
def test_inverse_compound_gives_zero(x):
    z = compound(x, icompound(x))
    np.testing.assert_allclose(z[:2], 0, atol=1e-12)
    assert angdist(z[2], 0.0) < 1e-12
    z2 = compound(icompound(x), x)
    np.testing.assert_allclose(z2[:2], 0, atol=1e-12)
    assert angdist(z2[2], 0.0) < 1e-12


@settings(max_examples=200, deadline=None)
@given(poses, poses, poses)
def test_compound_is_associative(a, b, c):
    left = compound(compound(a, b), c)
    right = compound(a, compound(b, c))
    np.testing.assert_allclose(left[:2], right[:2], atol=1e-9)
    assert angdist(left[2], right[2]) < 1e-12


@settings(max_examples=100, deadline=None)
@given(poses, poses)
def test_angles_in_0_2pi(a, b):
    for t in (compound(a, b)[2], icompound(a)[2]):
        assert 0 <= t < TWO_PI


@settings(max_examples=100, deadline=None)
@given(poses, poses)
def test_j1comp_matches_finite_differences(a, b):
    J = numjac(lambda x: compound(x, b), a)
    np.testing.assert_allclose(j1comp(a, b), J, atol=1e-5)


@settings(max_examples=100, deadline=None)
@given(poses, poses)
def test_j2comp_matches_finite_differences(a, b):
    J = numjac(lambda x: compound(a, x), b)
    np.testing.assert_allclose(j2comp(a), J, atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(poses)
def test_jinv_matches_finite_differences(a):
    J = numjac(icompound, a)
    np.testing.assert_allclose(jinv(a), J, atol=1e-5)


def test_jinv_times_inverse_jacobian_chain_rule():
    # d(⊖⊖x)/dx = J⊖(⊖x) J⊖(x) = I.
    x = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(jinv(icompound(x)) @ jinv(x), np.eye(3), atol=1e-12)


def test_vectorised_over_leading_dimensions(rng):
    a = np.column_stack([rng.normal(size=(4, 5, 2)).reshape(-1, 2), rng.uniform(0, 6, 20)])
    a = a.reshape(4, 5, 3)
    b = np.array([0.5, -0.2, 1.0])
    out = compound(a, b)
    assert out.shape == (4, 5, 3)
    for i in range(4):
        for j in range(5):
            np.testing.assert_allclose(out[i, j], compound(a[i, j], b))
            np.testing.assert_allclose(j1comp(a, b)[i, j], j1comp(a[i, j], b))
            np.testing.assert_allclose(j2comp(a)[i, j], j2comp(a[i, j]))
            np.testing.assert_allclose(jinv(a)[i, j], jinv(a[i, j]))
            np.testing.assert_allclose(icompound(a)[i, j], icompound(a[i, j]))


def test_diffangleunwrap_manual_example():
    # Manual 2.1.3: 107.5391 deg - (-115.9741 deg) = -136.4867 deg (the printed inputs
    # are rounded to 4 decimals, so the difference is -136.4868 to 4 decimals).
    d = np.degrees(diffangleunwrap(np.radians(107.5391), np.radians(-115.9741)))
    assert d == pytest.approx(-136.4867, abs=2e-4)


@settings(max_examples=200, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20))
def test_diffangleunwrap_is_minimal_and_consistent(a1, a2):
    d = diffangleunwrap(a1, a2)
    assert -np.pi - 1e-12 <= d <= np.pi + 1e-12
    # d differs from a1 - a2 by a multiple of 2 pi
    k = (a1 - a2 - d) / TWO_PI
    assert abs(k - round(k)) < 1e-9


def test_diffangleunwrap_inf():
    assert diffangleunwrap(np.inf, 1.0) == np.inf
    assert diffangleunwrap(1.0, -np.inf) == np.inf


@settings(max_examples=200, deadline=None)
@given(st.floats(-100, 100), st.floats(-10, 10))
def test_setangletorange(a, m):
    out = setangletorange(a, m)
    ulp = 4 * np.spacing(abs(m) + TWO_PI)  # [m, m + 2pi) is not always representable
    assert m - ulp <= out < m + TWO_PI
    k = (a - out) / TWO_PI
    assert abs(k - round(k)) < 1e-9


def test_setangletorange_inf_and_vector():
    assert setangletorange(np.inf) == np.inf
    np.testing.assert_allclose(setangletorange([-np.pi / 2, 7.0]), [1.5 * np.pi, 7.0 - TWO_PI])


def test_wrap_angle_symmetric_range():
    np.testing.assert_allclose(wrap_angle([np.pi, -np.pi, 3 * np.pi / 2]),
                               [-np.pi, -np.pi, -np.pi / 2])


@pytest.mark.parametrize("bad", [[1.0, 2.0], [[1.0], [2.0], [3.0]], 5.0])
def test_wrong_shapes_raise(bad):
    with pytest.raises(ValueError, match="shape"):
        compound(bad, [0, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        icompound(bad)
    with pytest.raises(ValueError, match="shape"):
        jinv(bad)


def test_nan_raises():
    with pytest.raises(ValueError, match="NaN"):
        compound([np.nan, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="NaN"):
        j1comp([0, 0, 0], [0, np.nan, 0])
    with pytest.raises(ValueError, match="NaN"):
        diffangleunwrap(np.nan, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        setangletorange(np.nan)


def test_folding_scalar_and_array_paths_agree_bit_for_bit():
    # angle folding is written once per rule in navbook.geometry, with a float path for
    # the loops (odometry, line features) and an array path; they must not drift apart
    from navbook.geometry import fold_once

    rng = np.random.default_rng(5)
    tiny = np.array([-1e-300, -5e-324, -1e-17, -4e-16, 0.0, -0.0, 2 * np.pi, -2 * np.pi,
                     4 * np.pi - 1e-15, np.nextafter(2 * np.pi, 0), np.pi, -np.pi])
    t = np.concatenate([rng.uniform(-2 * np.pi, 4 * np.pi, 3000), tiny])
    arr = fold_once(t)
    one = np.array([fold_once(float(v)) for v in t])
    assert np.array_equal(arr, one)
    assert ((arr >= 0) & (arr < 2 * np.pi)).all()
    w = np.concatenate([rng.uniform(-50, 50, 3000), tiny])
    for m in (0.0, -np.pi, 1.5):
        arr = setangletorange(w, m)
        one = np.array([setangletorange(float(v), m) for v in w])
        assert np.array_equal(arr, one)
        assert ((arr >= m) & (arr < m + 2 * np.pi)).all()
    a2 = rng.uniform(-10, 10, w.size)
    one = [diffangleunwrap(float(u), float(v)) for u, v in zip(w, a2, strict=True)]
    np.testing.assert_array_equal(diffangleunwrap(w, a2), one)
