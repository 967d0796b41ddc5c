"""Issue 13, items 4 and 6 (run time): the covariance stays symmetric PSD, and every
numerical failure during a run is a clear error naming the step and the likely setting."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from navbook.cli import main
from navbook.extraction import extract_lines, register_extractor
from navbook.features import PointFeature
from navbook.io import NavbookInputError
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import (
    CovarianceError,
    SlamNumericalError,
    check_map_covariance,
    estimate,
    match_nnsf,
    predict_measurements,
    run_slam,
)


def _min_eig(C):
    return float(np.linalg.eigvalsh((C + C.T) / 2).min())


def _assert_symmetric_psd(C, tol=1e-9):
    assert np.isfinite(C).all()
    assert np.array_equal(C, C.T), f"max |C - C^T| = {np.abs(C - C.T).max():.3g}"
    assert np.diag(C).min() > 0
    assert _min_eig(C) >= -tol * np.abs(C).max()


# --------------------------------------------------------------- the update itself
def _scene(rng, n_landmarks=12, n_obs=5, scale=1e-2):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0.1, -0.2, 0.3], 1e-3 * np.eye(3)))
    X = rng.uniform(-5, 5, size=(n_landmarks, 2))
    m.add_many([PointFeature(None, X[k], 0.01 * np.eye(2)) for k in range(n_landmarks)])
    n = m.size
    A = rng.normal(scale=scale, size=(n, n))
    m.set_state(m.x, A @ A.T + 1e-3 * np.eye(n))
    obs = []
    for j in rng.choice(n_landmarks, size=n_obs, replace=False):
        z, _, _ = PointFeature.predict(X[j], m.x[:3])
        obs.append(PointFeature(None, z + rng.normal(scale=0.01, size=2), 1e-3 * np.eye(2)))
    pred = predict_measurements(m)
    return m, obs, pred, match_nnsf(pred, obs, 0.999)


@pytest.mark.parametrize("seed", range(5))
def test_default_update_is_the_kalman_update_and_exactly_symmetric(seed):
    rng = np.random.default_rng(seed)
    a, obs, pred, res = _scene(rng)
    assert res.pairings
    b = a.copy()
    x0, C0 = a.state()
    nu = estimate(a, pred, obs, res)                       # default: Cholesky form
    estimate(b, pred, obs, res, method="original")         # C - K H C
    # the textbook formula with the full H
    H = np.zeros((nu.size, a.size))
    row = 0
    for p in res.pairings:
        _, _, Hr, Hm, idx = pred.feature(p.feature)
        H[row:row + 2, 0:3] = Hr
        H[row:row + 2, idx] = Hm
        row += 2
    R = scipy.linalg.block_diag(*[obs[p.observation].C for p in res.pairings])
    S = H @ C0 @ H.T + R
    K = C0 @ H.T @ np.linalg.inv(S)
    np.testing.assert_allclose(a.x, x0 + K @ nu, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.C, C0 - K @ H @ C0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.C, b.C, rtol=0, atol=1e-12)
    assert np.array_equal(a.C, a.C.T)     # by construction, not only to rounding
    _assert_symmetric_psd(a.C)


@pytest.mark.parametrize("n", [5, 512, 513, 1300])
def test_subtract_gram_is_exactly_symmetric_and_right(n):
    from navbook.slam import _subtract_gram

    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n))
    C0 = A + A.T
    W = np.asfortranarray(rng.normal(size=(7, n)))
    C = C0.copy()
    _subtract_gram(C, W)
    assert np.array_equal(C, C.T)
    np.testing.assert_allclose(C, C0 - W.T @ W, rtol=0, atol=1e-12)


def test_original_update_keeps_the_original_arithmetic():
    rng = np.random.default_rng(3)
    m, obs, pred, res = _scene(rng)
    x0, C0 = m.state()
    estimate(m, pred, obs, res, method="original")
    from navbook.slam import _stack

    mm = m.copy()
    mm.set_state(x0, C0)
    nu, R, Hc, cols, _ = _stack(mm, pred, obs, res.pairings)
    PHt = C0[:, cols] @ Hc.T
    S = Hc @ PHt[cols, :] + R
    K = scipy.linalg.solve(S, PHt.T, assume_a="sym").T
    assert np.array_equal(m.x, x0 + K @ nu)
    assert np.array_equal(m.C, C0 - K @ (Hc @ C0[cols, :]))


@pytest.mark.parametrize("method", ["navbook", "original", "filterpy"])
def test_indefinite_innovation_covariance_is_an_error(method):
    rng = np.random.default_rng(0)
    m, obs, pred, res = _scene(rng)
    bad = [PointFeature(None, o.x, -1.0 * np.eye(2)) for o in obs]   # R negative definite
    x0, C0 = m.state()
    with pytest.raises(CovarianceError, match="innovation covariance.*not positive definite"):
        estimate(m, pred, bad, res, method=method)
    assert np.array_equal(m.x, x0) and np.array_equal(m.C, C0)      # nothing half-done


def test_filterpy_update_returns_a_symmetric_covariance():
    rng = np.random.default_rng(4)
    m, obs, pred, res = _scene(rng, scale=1.0)
    estimate(m, pred, obs, res, method="filterpy")
    _assert_symmetric_psd(m.C)


def test_check_map_covariance_fast_agrees_with_the_eigenvalues():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(29, 6))
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.eye(3)))
    m.add_many([PointFeature(None, [k, 0.0], np.eye(2)) for k in range(1, 14)])
    m.set_state(m.x, A @ A.T)                               # PSD, rank 6: singular
    check_map_covariance(m, fast=True)
    check_map_covariance(m)
    B = A @ A.T - 1e-3 * np.abs(A @ A.T).max() * np.eye(29)  # clearly indefinite
    m.set_state(m.x, B)
    for fast in (False, True):
        with pytest.raises(CovarianceError, match="not positive semi-definite"):
            check_map_covariance(m, fast=fast)
    B = A @ A.T
    B[0, 1] = B[1, 0] = np.inf
    m.set_state(m.x, B)
    with pytest.raises(CovarianceError, match="NaN or inf"):
        check_map_covariance(m, fast=True)


# ------------------------------------------------------- the issue's commands (item 4)
@pytest.mark.data
def test_large_initial_robot_covariance_keeps_the_map_symmetric_psd(data_dir, tmp_path,
                                                                     capsys):
    # issue 13: `navbook slam sjursflat-lines --set 'robot.C=1e6*eye(3)' --save-map m.json`
    # exited 0 with negative variances and max|C - C^T| ~ max|C|
    mp = tmp_path / "m.json"
    assert main(["slam", "sjursflat-lines", "--set", "robot.C=1e6*eye(3)", "--quiet",
                 "--save-map", str(mp)]) == 0
    d = json.loads(mp.read_text())
    C = np.array(d["covariance"])
    _assert_symmetric_psd(C)
    assert np.abs(C).max() < 10.0            # the map converged, it did not blow up


@pytest.mark.data
@pytest.mark.parametrize("update", ["navbook", "filterpy"])
def test_unit_initial_robot_covariance_passes_the_debug_check(data_dir, update):
    # issue 13: with C = eye(3) the debug check tripped after step 33 (navbook) and
    # step 23 (--filterpy)
    res = run_slam("sjursflat-lines", overrides={"robot.C": np.eye(3)}, update=update,
                   check=True)
    assert res.n_steps == 283
    _assert_symmetric_psd(res.map.C)


@pytest.mark.data
def test_filterpy_and_default_update_agree_on_a_whole_run(data_dir):
    a = run_slam("sjursflat-lines", overrides={"robot.C": np.eye(3)})
    b = run_slam("sjursflat-lines", overrides={"robot.C": np.eye(3)}, update="filterpy")
    assert [s.row()[:4] for s in a.history] == [s.row()[:4] for s in b.history]
    np.testing.assert_allclose(a.map.C, b.map.C, rtol=0, atol=1e-10)


@pytest.mark.data
def test_compat_mode_reports_the_broken_covariance_instead_of_writing_it(data_dir,
                                                                        tmp_path, capsys):
    # the original's C - K H C loses symmetry with robot.C = 1e6*eye(3); compat keeps
    # that arithmetic, but the run must stop with a message, not write the map
    with pytest.raises(CovarianceError, match=r"step \d+ \(update\).*symmetric") as e:
        run_slam("sjursflat-lines", overrides={"robot.C": 1e6 * np.eye(3)}, compat=True)
    assert e.value.step is not None and e.value.phase == "update"
    assert "robot.C" in e.value.settings
    mp = tmp_path / "m.json"
    rc = main(["slam", "sjursflat-lines", "--compat", "--set", "robot.C=1e6*eye(3)",
               "--quiet", "--save-map", str(mp)])
    out, err = capsys.readouterr()
    assert rc == 2 and not mp.exists() and not list(tmp_path.iterdir())
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert "sjursflatlinesetup.m" in err and "step" in err and "robot.C" in err


# ------------------------------------------------- numerical failures at run time (6)
@pytest.fixture
def poisoned_lines():
    """An extractor that returns the real lines, with NaN from a given step on."""
    state = {"from": 10, "how": "nan"}

    def extract(readings, sensor, params):
        feats = extract_lines(readings, sensor, params)
        state["calls"] = state.get("calls", 0) + 1
        if state["calls"] >= state["from"] and feats:
            f = feats[0]
            C = f.C
            if state["how"] in ("nan", "inf"):
                C[0, 0] = np.nan if state["how"] == "nan" else np.inf
            else:                                        # a negative-definite R
                C = -np.eye(2)
            feats[0] = type(f)(f.id, f.x, C, endpoints=f.endpoints)
        return feats

    register_extractor("test_poisoned_lines", extract, overwrite=True)
    return state


@pytest.mark.data
@pytest.mark.parametrize("how", ["nan", "inf"])
def test_nan_observation_is_an_error_naming_the_step_and_the_setting(data_dir, how,
                                                                      poisoned_lines):
    poisoned_lines["how"] = how
    with pytest.raises(SlamNumericalError) as e:
        run_slam("sjursflat-lines",
                 overrides={"sensor2.extractionfnc": "test_poisoned_lines"})
    err = e.value
    assert isinstance(err, NavbookInputError)          # the CLI prints it in one line
    assert err.step == 10 and err.phase == "observation"
    msg = str(err)
    assert "step 10 (observation)" in msg and "NaN" in msg and "sensor2.stdrho" in msg
    assert "sensor1.kl" not in msg
    assert "sjursflatlinesetup.m" in msg and "\n" not in msg


@pytest.mark.data
def test_negative_observation_covariance_is_caught_at_integration(data_dir, poisoned_lines):
    poisoned_lines.update({"from": 1, "how": "negative"})
    with pytest.raises(CovarianceError, match=r"step 1 \(integration\).*negative variance"):
        run_slam("sjursflat-lines",
                 overrides={"sensor2.extractionfnc": "test_poisoned_lines"})


@pytest.mark.data
@pytest.mark.parametrize("compat", [False, True])
def test_indefinite_update_is_an_error_naming_the_step(data_dir, monkeypatch, compat):
    import navbook.slam as slam

    real, calls = slam.estimate, {"n": 0}

    def estimate_with_negative_R(m, pred, obs, matching, **kw):
        calls["n"] += 1
        if calls["n"] >= 20 and matching.pairings:
            obs = [type(o)(o.id, o.x, -np.eye(o.dim)) for o in obs]
        return real(m, pred, obs, matching, **kw)

    monkeypatch.setattr(slam, "estimate", estimate_with_negative_R)
    with pytest.raises(CovarianceError, match=r"step \d+ \(update\): the innovation "
                       r"covariance.*not positive definite.*likely settings: robot\.C"
                       ) as e:
        run_slam("sjursflat-lines", compat=compat)
    assert e.value.step >= 20 and e.value.phase == "update"


@pytest.mark.data
def test_nan_prediction_is_an_error_naming_the_robot_settings(data_dir, monkeypatch):
    orig = DiffDriveRobot.predict_step
    calls = {"n": 0}

    def predict_step(self, readings, sensor, compat=False):
        robot, F, path = orig(self, readings, sensor, compat=compat)
        calls["n"] += 1
        if calls["n"] == 5:
            robot = robot.copy(x=[np.nan, 0.0, 0.0])
        return robot, F, path

    monkeypatch.setattr(DiffDriveRobot, "predict_step", predict_step)
    with pytest.raises(SlamNumericalError, match=r"step 5 \(prediction\).*robot\.b") as e:
        run_slam("sjursflat-lines")
    assert "sensor1.kl" in e.value.settings


@pytest.mark.data
def test_nan_process_jacobian_is_an_error_naming_the_step(data_dir, monkeypatch):
    orig = DiffDriveRobot.predict_step
    calls = {"n": 0}

    def predict_step(self, readings, sensor, compat=False):
        robot, F, path = orig(self, readings, sensor, compat=compat)
        calls["n"] += 1
        return robot, (F * np.nan if calls["n"] == 7 else F), path

    monkeypatch.setattr(DiffDriveRobot, "predict_step", predict_step)
    with pytest.raises(SlamNumericalError, match=r"step 7 \(prediction\): NaN or inf in "
                       "the predicted robot covariance"):
        run_slam("sjursflat-lines")


@pytest.mark.data
def test_linalg_error_becomes_a_slam_error(data_dir, monkeypatch):
    import navbook.slam as slam

    def broken(*a, **k):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(slam, "match_nnsf", broken)
    with pytest.raises(SlamNumericalError, match=r"step 1 \(matching\): LinAlgError"):
        run_slam("sjursflat-lines", steps=3)


@pytest.mark.data
def test_cli_reports_a_numerical_failure_in_one_line(data_dir, poisoned_lines, tmp_path,
                                                      capsys):
    mp = tmp_path / "m.json"
    rc = main(["slam", "sjursflat-lines", "--quiet", "--set",
               "sensor2.extractionfnc='test_poisoned_lines'", "--save-map", str(mp)])
    out, err = capsys.readouterr()
    assert rc == 2 and not mp.exists()
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "step 10" in err and "NaN" in err


@pytest.mark.data
@pytest.mark.parametrize("setting", ["robot.C=1e300*eye(3)", "sensor2.stdrho=1e300",
                                     "robot.b=1e-320", "robot.rl=1e300",
                                     "robot.x=[1e300;1e300;0]"])
def test_issue_settings_that_crashed_late_are_one_line_errors(data_dir, tmp_path, capsys,
                                                              setting):
    # issue 13 item 6: these crashed with a traceback (LinAlgError, NaN pose, JSON out of
    # range) or wrote a NaN map; now a one-line error that names the setting, no output
    mp = tmp_path / "m.json"
    rc = main(["slam", "sjursflat-lines", "--quiet", "--set", setting, "--save-map", str(mp)])
    out, err = capsys.readouterr()
    assert rc == 2 and not list(tmp_path.iterdir())
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "Warning" not in err
    assert setting.split("=")[0] in err


@pytest.mark.data
@pytest.mark.parametrize("extra", [[], ["--filterpy"]])
def test_cli_unit_robot_covariance_writes_a_symmetric_psd_map(data_dir, tmp_path, extra):
    # issue 13: `navbook slam sjursflat-lines --set 'robot.C=eye(3)' [--filterpy]`
    mp = tmp_path / "m.json"
    assert main(["slam", "sjursflat-lines", "--set", "robot.C=eye(3)", "--quiet",
                 "--save-map", str(mp), *extra]) == 0
    _assert_symmetric_psd(np.array(json.loads(mp.read_text())["covariance"]))
