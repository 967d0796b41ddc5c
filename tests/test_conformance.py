"""navbook.conformance.check_feature passes the shipped feature types and names what is
wrong with broken ones (the self-check of project 3)."""

from __future__ import annotations

import numpy as np
import pytest

from navbook import features
from navbook.conformance import check_feature
from navbook.features import ArLineFeature, PointFeature


@pytest.mark.parametrize("cls", [PointFeature, ArLineFeature])
def test_shipped_feature_types_conform(cls):
    rep = check_feature(cls, np.random.default_rng(4))
    assert rep.passed, rep.summary()
    assert len(rep.results) == 8


@pytest.fixture
def broken():
    """Point features with one mistake each, registered for the test only."""
    made = []

    def make(kind, **methods):
        cls = type(f"Broken_{kind}", (PointFeature,), {"kind": kind, **methods})
        made.append(kind)
        return cls

    yield make
    for kind in made:
        features.FEATURE_TYPES.unregister(kind)


def _failed(rep):
    return {name for name, _ in rep.failures()}


def test_a_transposed_jacobian_is_caught(broken):
    def predict(cls, x_f, x_r):
        z, Hr, Hm = PointFeature.predict(x_f, x_r)
        return z, Hr, Hm.T
    rep = check_feature(broken("bad_hm", predict=classmethod(predict)))
    # the inherited, vectorised predict_many now disagrees with predict too
    assert _failed(rep) == {"predict's Jacobians H_r, H_m match finite differences",
                            "predict_many matches predict"}


def test_a_forgotten_robot_term_in_the_covariance_is_caught(broken):
    def integrate(cls, z, C_z, x_r, C_r):
        x_f, C_f, G_r = PointFeature.integrate(z, C_z, x_r, C_r)
        return x_f, C_f - G_r @ np.asarray(C_r) @ G_r.T, G_r
    rep = check_feature(broken("bad_cf", integrate=classmethod(integrate)))
    assert _failed(rep) == {"integrate inverts predict, its G_r and C_f are right, C_f is "
                            "symmetric PSD"}
    assert "C_f vs G_r C_r G_rᵀ" in rep.summary()


def test_a_method_that_raises_is_reported_not_raised(broken):
    def predict(cls, x_f, x_r):
        raise RuntimeError("not written yet")
    rep = check_feature(broken("bad_raise", predict=classmethod(predict)))
    assert not rep.passed and "raised RuntimeError: not written yet" in rep.summary()


def test_not_a_feature():
    rep = check_feature(int)
    assert not rep.passed and rep.results[0][0] == "a Feature subclass"
