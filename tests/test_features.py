"""Point and (α, r)-line features: Jacobians, round trips, angle conventions, registry."""

from __future__ import annotations

import numpy as np
import pytest
from numdiff import jac  # tests/numdiff.py

from navbook.features import (
    ArLineFeature,
    Feature,
    PointFeature,
    feature_types,
    get_feature_class,
    register_feature,
)
from navbook.geometry import compound, diffangleunwrap, icompound

TWO_PI = 2 * np.pi


def random_pose(rng):
    # theta away from 0 and 2*pi so that finite differences do not straddle a fold
    return np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(0.3, TWO_PI - 0.3)])


def random_cov(rng, n, scale=0.01):
    A = rng.normal(size=(n, n)) * np.sqrt(scale)
    return A @ A.T + 1e-6 * np.eye(n)


def random_line(rng):
    """A world line whose alpha, and alpha - theta for the poses used, stay off the wrap."""
    return np.array([rng.uniform(0.3, TWO_PI - 0.3), rng.uniform(0.5, 6)])


# --------------------------------------------------------------------------- points
def test_point_predict_matches_spatial_relationships(rng):
    for _ in range(20):
        xr, p = random_pose(rng), rng.uniform(-5, 5, 2)
        z, H_r, H_m = PointFeature.predict(p, xr)
        want = compound(icompound(xr), np.r_[p, 0.0])[:2]
        np.testing.assert_allclose(z, want, rtol=1e-12, atol=1e-12)
        assert H_r.shape == (2, 3) and H_m.shape == (2, 2)


def test_point_predict_jacobians_vs_finite_differences(rng):
    for _ in range(20):
        xr, p = random_pose(rng), rng.uniform(-5, 5, 2)
        _, H_r, H_m = PointFeature.predict(p, xr)
        np.testing.assert_allclose(
            H_r, jac(PointFeature.predict, (p, xr), 1), atol=1e-8)
        np.testing.assert_allclose(
            H_m, jac(PointFeature.predict, (p, xr), 0), atol=1e-8)


def test_point_integrate_jacobians_and_covariance(rng):
    for _ in range(20):
        xr, z = random_pose(rng), rng.uniform(-5, 5, 2)
        Cr, Cz = random_cov(rng, 3), random_cov(rng, 2)
        x_f, C_f, G_r = PointFeature.integrate(z, Cz, xr, Cr)
        np.testing.assert_allclose(x_f, compound(xr, np.r_[z, 0.0])[:2], rtol=1e-12,
                                   atol=1e-12)
        Gr_fd = jac(PointFeature.integrate, (z, Cz, xr, Cr), 2)
        Gz_fd = jac(PointFeature.integrate, (z, Cz, xr, Cr), 0)
        np.testing.assert_allclose(G_r, Gr_fd, atol=1e-8)
        np.testing.assert_allclose(C_f, Gr_fd @ Cr @ Gr_fd.T + Gz_fd @ Cz @ Gz_fd.T,
                                   rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(C_f, C_f.T, atol=1e-15)


def test_point_integrate_then_predict_returns_observation(rng):
    for _ in range(50):
        xr, z = rng.uniform(-10, 10, 3), rng.uniform(-5, 5, 2)
        x_f, _, _ = PointFeature.integrate(z, np.eye(2), xr, np.eye(3))
        np.testing.assert_allclose(PointFeature.predict(x_f, xr)[0], z, atol=1e-12)


# --------------------------------------------------------------------------- lines
def points_on_line(x, t):
    """Points ``r n + t n_perp`` of the line ``x cos α + y sin α = r``."""
    a, r = x
    n = np.array([np.cos(a), np.sin(a)])
    return r * n[None, :] + np.outer(t, [-n[1], n[0]])


def test_line_predict_is_the_line_in_the_robot_frame(rng):
    for _ in range(30):
        xr, lw = random_pose(rng), random_line(rng)
        if rng.random() < 0.3:
            lw[1] = -lw[1]  # "not visible from W" lines too
        z, _, _ = ArLineFeature.predict(lw, xr)
        assert 0.0 <= z[0] < TWO_PI
        pw = points_on_line(lw, rng.uniform(-3, 3, 5))
        pr = compound(icompound(xr), np.c_[pw, np.zeros(5)])[:, :2]
        resid = pr[:, 0] * np.cos(z[0]) + pr[:, 1] * np.sin(z[0]) - z[1]
        np.testing.assert_allclose(resid, 0.0, atol=1e-10)


def test_line_predict_jacobians_vs_finite_differences(rng):
    checked = 0
    while checked < 20:
        xr, lw = random_pose(rng), random_line(rng)
        if min(abs(np.mod(lw[0] - xr[2], TWO_PI) - w) for w in (0, TWO_PI)) < 0.1:
            continue  # keep the predicted alpha off its wrap
        _, H_r, H_m = ArLineFeature.predict(lw, xr)
        np.testing.assert_allclose(
            H_r, jac(ArLineFeature.predict, (lw, xr), 1), atol=1e-8)
        np.testing.assert_allclose(
            H_m, jac(ArLineFeature.predict, (lw, xr), 0), atol=1e-8)
        checked += 1


def test_line_integrate_jacobians_and_covariance(rng):
    checked = 0
    while checked < 20:
        xr, z = random_pose(rng), random_line(rng)
        if min(abs(np.mod(z[0] + xr[2], TWO_PI) - w) for w in (0, TWO_PI)) < 0.1:
            continue
        Cr, Cz = random_cov(rng, 3), random_cov(rng, 2)
        x_f, C_f, G_r = ArLineFeature.integrate(z, Cz, xr, Cr)
        assert 0.0 <= x_f[0] < TWO_PI
        Gr_fd = jac(ArLineFeature.integrate, (z, Cz, xr, Cr), 2)
        Gz_fd = jac(ArLineFeature.integrate, (z, Cz, xr, Cr), 0)
        np.testing.assert_allclose(G_r, Gr_fd, atol=1e-8)
        np.testing.assert_allclose(C_f, Gr_fd @ Cr @ Gr_fd.T + Gz_fd @ Cz @ Gz_fd.T,
                                   rtol=1e-6, atol=1e-12)
        checked += 1


def test_line_integrate_then_predict_returns_observation(rng):
    for _ in range(50):
        xr = rng.uniform(-10, 10, 3)
        # observations as the extraction gives them: alpha in (-pi/2, 3pi/2], r >= 0
        z = np.array([rng.uniform(-np.pi / 2, 1.5 * np.pi), rng.uniform(0, 8)])
        x_f, _, _ = ArLineFeature.integrate(z, np.eye(2), xr, np.eye(3))
        zp, _, _ = ArLineFeature.predict(x_f, xr)
        np.testing.assert_allclose(ArLineFeature.innovation(z, zp), 0.0, atol=1e-11)
        np.testing.assert_allclose(zp[1], z[1], atol=1e-11)


def test_line_visibility_convention_round_trips(rng):
    # Robot beyond the line as seen from W: the world line has r > 0, the robot sees it
    # with r < 0 (kept, not re-normalised); integrating that observation gives back the
    # world line unchanged.
    lw = np.array([np.pi / 4, 1.0])
    xr = np.array([3.0, 3.0, 0.2])
    z, _, _ = ArLineFeature.predict(lw, xr)
    assert z[1] < 0
    np.testing.assert_allclose(z[1], 1.0 - 6.0 / np.sqrt(2), atol=1e-12)
    x_f, _, _ = ArLineFeature.integrate(z, np.eye(2), xr, np.zeros((3, 3)))
    np.testing.assert_allclose(x_f, lw, atol=1e-12)
    # and the other way: a world line with r < 0 integrated from a visible observation
    z2 = np.array([np.pi + 0.3, 0.5])
    xr2 = np.array([2.0, 1.0, 0.0])
    x2, _, _ = ArLineFeature.integrate(z2, np.eye(2), xr2, np.zeros((3, 3)))
    assert x2[1] < 0  # kept negative: not visible from W
    zp, _, _ = ArLineFeature.predict(x2, xr2)
    np.testing.assert_allclose(zp, z2, atol=1e-12)
    # (alpha, -r) and (alpha + pi, r) are the same set of points
    for _ in range(10):
        lv = random_line(rng)
        lv[1] = -lv[1]
        vis = ArLineFeature.visible_form(lv)
        assert vis[1] >= 0 and 0 <= vis[0] < TWO_PI
        pts = points_on_line(lv, rng.uniform(-3, 3, 4))
        np.testing.assert_allclose(pts @ [np.cos(vis[0]), np.sin(vis[0])], vis[1], atol=1e-12)


def test_line_innovation_unwraps_alpha():
    nu = ArLineFeature.innovation([0.05, 2.0], [TWO_PI - 0.05, 1.5])
    np.testing.assert_allclose(nu, [0.1, 0.5], atol=1e-12)
    # unwrapped map states (alpha < 0 after an update) compare fine with [0, 2pi) ones
    nu = ArLineFeature.innovation([-0.1, 1.0], [TWO_PI - 0.2, 1.0])
    np.testing.assert_allclose(nu, [0.1, 0.0], atol=1e-12)
    # broadcasting over stacks
    zo = np.array([[0.1, 1.0], [3.0, 2.0]])
    nu = ArLineFeature.innovation(zo[:, None, :], zo[None, :, :])
    assert nu.shape == (2, 2, 2)
    np.testing.assert_allclose(nu[0, 1], [diffangleunwrap(0.1, 3.0), -1.0])


def test_point_innovation_is_plain_difference():
    np.testing.assert_allclose(PointFeature.innovation([1.0, 2.0], [0.5, 3.0]), [0.5, -1.0])


@pytest.mark.parametrize("cls", [PointFeature, ArLineFeature])
def test_predict_many_equals_predict(cls, rng):
    xr = random_pose(rng)
    X = np.c_[rng.uniform(-1, 7, 30), rng.uniform(-5, 5, 30)]
    Z, Hr, Hm = cls.predict_many(X, xr)
    assert Z.shape == (30, 2) and Hr.shape == (30, 2, 3) and Hm.shape == (30, 2, 2)
    for i in range(30):
        z, hr, hm = cls.predict(X[i], xr)
        np.testing.assert_array_equal(Z[i], z)
        np.testing.assert_array_equal(Hr[i], hr)
        np.testing.assert_array_equal(Hm[i], hm)
    # the generic fallback of the base class gives the same numbers
    Zg, Hrg, Hmg = Feature.predict_many.__func__(cls, X, xr)
    np.testing.assert_array_equal(Zg, Z)
    np.testing.assert_array_equal(Hrg, Hr)
    np.testing.assert_array_equal(Hmg, Hm)


# --------------------------------------------------------------------------- objects
def test_manual_constructor_examples():
    p = PointFeature(201, [-1, 3], 0.001 * np.eye(2))
    assert p.id == 201 and p.dim == 2 and p.kind == "point"
    np.testing.assert_array_equal(p.x, [-1, 3])
    text = repr(p)
    assert text.startswith("point feature id = 201")
    l = ArLineFeature(10, [-np.pi / 3, 2], 0.001 * np.eye(2))
    text = repr(l)
    assert text.startswith("alpha,r line feature id = 10")
    assert "alpha = -1.0472" in text and "r = 2" in text
    assert l.endpoints is None and l.extras() == {}


def test_constructor_validation_and_copy():
    with pytest.raises(ValueError, match="shape"):
        PointFeature(1, [1, 2, 3])
    with pytest.raises(ValueError, match="shape"):
        ArLineFeature(1, [1, 2], np.eye(3))
    with pytest.raises(ValueError, match="NaN"):
        PointFeature(1, [np.nan, 2])
    with pytest.raises(ValueError, match=r"\(k, 2, 2\)"):
        ArLineFeature(1, [0, 1], endpoints=np.zeros((2, 3)))
    l = ArLineFeature(3, [0.5, 1], np.eye(2), endpoints=[[0, 1], [1, 1]])
    assert l.endpoints.shape == (1, 2, 2)
    c = l.copy()
    assert c == l and c is not l
    c.x[0] = 9.0
    c.endpoints[0, 0, 0] = 9.0
    assert l.x[0] == 0.5 and l.endpoints[0, 0, 0] == 0.0
    assert PointFeature(1, [0, 0]).C.shape == (2, 2)


def test_registry_and_new_types():
    assert get_feature_class("point") is PointFeature
    assert get_feature_class("arline") is ArLineFeature
    with pytest.raises(KeyError, match="unknown feature type 'no-such-type'; known: arline, point"):
        get_feature_class("no-such-type")

    class Elevation(Feature):  # registered by defining kind
        dim = 1
        kind = "test-elevation"

    assert feature_types()["test-elevation"] is Elevation

    class Unnamed(Feature):
        dim = 1

    assert Unnamed not in feature_types().values()
    register_feature(Unnamed, "test-unnamed")
    assert get_feature_class("test-unnamed") is Unnamed
    with pytest.raises(TypeError):
        register_feature(int)  # type: ignore[arg-type]

    class Bad(Feature):
        dim = 0

    with pytest.raises(ValueError, match="dim"):
        register_feature(Bad, "test-bad")


def test_draw_delegates_to_plotting(monkeypatch):
    import types

    calls = []
    fake = types.ModuleType("navbook.plotting")
    fake.draw_feature = lambda f, ax=None, **kw: calls.append((f, ax, kw)) or ["artist"]
    monkeypatch.setitem(__import__("sys").modules, "navbook.plotting", fake)
    p = PointFeature(1, [0, 0])
    assert p.draw(ax="AX", color="r") == ["artist"]
    assert calls == [(p, "AX", {"color": "r"})]
