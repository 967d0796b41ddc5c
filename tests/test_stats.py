"""chi-square gates, Mahalanobis distance and the information filter."""

from __future__ import annotations

import numpy as np
import pytest

from navbook.stats import check_covariance, chi2inv, mahalanobis, meanwm

# Every significance level the CAS setup files use (alpha and fusealpha).
SETUP_LEVELS = [0.95, 0.999, 0.9999, 0.99999]


@pytest.mark.parametrize("p", SETUP_LEVELS)
def test_chi2inv_two_dof_closed_form(p):
    # For 2 degrees of freedom the chi-square cdf is 1 - exp(-x/2).
    assert chi2inv(p, 2) == pytest.approx(-2 * np.log(1 - p), rel=1e-12)


@pytest.mark.parametrize(
    ("p", "dof", "expected"),
    [  # classic table values
        (0.95, 1, 3.841458820694124),
        (0.95, 3, 7.814727903251178),
        (0.999, 1, 10.827566170662733),
        (0.99, 10, 23.209251158954356),
    ],
)
def test_chi2inv_table_values(p, dof, expected):
    assert chi2inv(p, dof) == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("dof", [2, 12, 40, 100])
@pytest.mark.parametrize("p", [0.5, 0.95, 0.999])
def test_chi2inv_even_dof_against_poisson_sum(p, dof):
    # The original's table stops at 10 dof; navbook takes any dof. For even dof = 2k the
    # cdf is 1 - exp(-x/2) sum_{i<k} (x/2)^i / i!, independent of scipy.
    x = chi2inv(p, dof)
    h, term, total = x / 2, 1.0, 0.0
    for i in range(dof // 2):
        term = 1.0 if i == 0 else term * h / i
        total += term
    assert 1 - np.exp(-h) * total == pytest.approx(p, rel=1e-10)


@pytest.mark.parametrize("p", [0.0, 1.0, -0.1, 1.5, np.nan])
def test_chi2inv_rejects_bad_probability(p):
    with pytest.raises(ValueError, match="open interval"):
        chi2inv(p, 2)


@pytest.mark.parametrize("dof", [0, -1, 2.5, True])
def test_chi2inv_rejects_bad_dof(dof):
    with pytest.raises(ValueError, match="dof"):
        chi2inv(0.95, dof)


def test_mahalanobis_is_nu_s_inverse_nu(rng):
    A = rng.normal(size=(3, 3))
    S = A @ A.T + 0.1 * np.eye(3)
    nu = rng.normal(size=3)
    assert mahalanobis(nu, S) == pytest.approx(nu @ np.linalg.inv(S) @ nu, rel=1e-12)
    # the manual's erratum: it is not nu' S nu
    assert mahalanobis(nu, S) != pytest.approx(nu @ S @ nu, rel=1e-3)


def test_mahalanobis_errors():
    with pytest.raises(ValueError, match="shape"):
        mahalanobis([1.0, 2.0], np.eye(3))
    with pytest.raises(ValueError, match="NaN"):
        mahalanobis([np.nan, 0.0], np.eye(2))
    with pytest.raises(ValueError, match="positive definite"):
        mahalanobis([1.0, 0.0], np.diag([1.0, -1.0]))


def _direct_meanwm(xs, Cs):
    info = sum(np.linalg.inv(C) for C in Cs)
    Cw = np.linalg.inv(info)
    xw = Cw @ sum(np.linalg.inv(C) @ x for x, C in zip(xs, Cs, strict=True))
    return xw, Cw


def test_meanwm_manual_example_two_estimates():
    x1, C1 = np.array([1.5, 1.0]), np.array([[0.08, -0.082], [-0.082, 0.1]])
    x2, C2 = np.array([1.0, 0.0]), np.array([[0.18, -0.02], [-0.02, 0.01]])
    xw, Cw = meanwm(np.column_stack([x1, x2]), np.dstack([C1, C2]))
    exw, eCw = _direct_meanwm([x1, x2], [C1, C2])
    np.testing.assert_allclose(xw, exw, rtol=1e-12)
    np.testing.assert_allclose(Cw, eCw, rtol=1e-12)
    # the fused estimate is more certain than either input
    assert np.linalg.det(Cw) < min(np.linalg.det(C1), np.linalg.det(C2))


def test_meanwm_manual_example_three_estimates():
    xs = [np.array([3.0, 3.0]), np.array([3.2, 2.3]), np.array([2.5, 2.4])]
    Cs = [np.array([[0.01, 0.005], [0.005, 0.015]]),
          np.array([[0.03, -0.005], [-0.005, 0.015]]),
          np.array([[0.005, -0.002], [-0.002, 0.008]])]
    xw, Cw = meanwm(np.column_stack(xs), np.dstack(Cs))
    exw, eCw = _direct_meanwm(xs, Cs)
    np.testing.assert_allclose(xw, exw, rtol=1e-12)
    np.testing.assert_allclose(Cw, eCw, rtol=1e-12)
    np.testing.assert_allclose(Cw, Cw.T, rtol=1e-14)


def test_meanwm_equal_covariances_is_plain_mean():
    x = np.array([[0.0, 2.0, 4.0], [1.0, 1.0, 4.0]])
    C = np.dstack([np.eye(2)] * 3)
    xw, Cw = meanwm(x, C)
    np.testing.assert_allclose(xw, x.mean(axis=1))
    np.testing.assert_allclose(Cw, np.eye(2) / 3)


def test_meanwm_errors():
    with pytest.raises(ValueError, match="shape"):
        meanwm(np.zeros((2, 3)), np.dstack([np.eye(2)] * 2))
    with pytest.raises(ValueError, match="NaN"):
        meanwm(np.array([[np.nan], [0.0]]), np.eye(2)[:, :, None])
    with pytest.raises(ValueError, match="positive definite"):
        meanwm(np.zeros((2, 1)), np.diag([1.0, -1.0])[:, :, None])


def test_check_covariance():
    C = check_covariance([[1.0, 0.1], [0.1, 2.0]], 2)
    assert C.shape == (2, 2)
    with pytest.raises(ValueError, match="shape"):
        check_covariance(np.eye(3), 2, "robot.C")
    with pytest.raises(ValueError, match="symmetric"):
        check_covariance([[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="positive semi-definite"):
        check_covariance([[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ValueError, match="NaN"):
        check_covariance([[np.nan, 0.0], [0.0, 1.0]])
    check_covariance(np.zeros((3, 3)), 3)  # bakery3's default C = zeros(3) is valid


def test_import_navbook_loads_nothing_heavy():
    # scipy is imported where it is used (issue 14: a light `import navbook`); the cost
    # itself is measured in benchmarks/bench_import.py
    import subprocess
    import sys

    code = ("import sys, navbook; print(sorted(m for m in ('scipy', 'matplotlib', "
            "'ipywidgets', 'tqdm') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True)
    assert out.stdout.strip() == "[]"
    # and the functions still work after the lazy import
    from navbook.stats import chi2inv, mahalanobis

    assert abs(chi2inv(0.95, 2) - 5.991464547107979) < 1e-12
    assert mahalanobis([1.0, 0.0], [[4.0, 0.0], [0.0, 1.0]]) == 0.25
