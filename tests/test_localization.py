"""navbook.localization: EKF localization against a fixed map, on simulated and real data,
and ``navbook localize``."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from navbook import consistency, sim
from navbook.cli import main
from navbook.io import iter_steps, read_setup
from navbook.localization import (
    load_map,
    localization_map,
    localization_step,
    predict_against_map,
    run_localization,
)
from navbook.map import MapFileError, StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import HISTORY_HEADER, run_slam


@pytest.fixture(scope="module")
def beacons_exp(tmp_path_factory):
    run = sim.simulate(sim.shipped_world("beacons"), steps=60, seed=11)
    return run, sim.write_experiment(run, tmp_path_factory.mktemp("b") / "exp", "simb")


def test_the_map_never_changes(beacons_exp):
    _, setup = beacons_exp
    world = StochasticMap.load(setup.parent / "world.json")
    x0, C0 = world.x.copy(), world.C.copy()
    res = run_localization(setup, world)
    np.testing.assert_array_equal(world.x, x0)       # the caller's map untouched
    np.testing.assert_array_equal(world.C, C0)
    np.testing.assert_array_equal(res.map.x[3:], x0[3:])   # features fixed in the run
    assert all(s.n_new == 0 for s in res.history)
    assert res.n_pairings > 200


def test_prediction_uses_the_map_feature_covariance(beacons_exp):
    """S of a prediction = H_r C_R H_rᵀ + H_m C_f H_mᵀ, no cross terms."""
    _, setup = beacons_exp
    world = StochasticMap.load(setup.parent / "world.json")
    C = world.C
    C[3:, 3:] = np.diag(np.linspace(1e-4, 3e-4, C.shape[0] - 3))
    C[0:3, 3:] = 1e-3            # cross-covariances in the file are dropped
    C[3:, 0:3] = 1e-3
    robot = DiffDriveRobot(x=[2, 1, 0.3], C=np.diag([1e-3, 2e-3, 1e-4]))
    lm = localization_map(world, robot)
    pred = predict_against_map(lm, robot)
    for j, e in enumerate(world):
        z, S, Hr, Hm, idx = pred.feature(j)
        want = Hr @ robot.C @ Hr.T + Hm @ world.C[np.ix_(idx, idx)] @ Hm.T
        np.testing.assert_allclose(S, want, rtol=1e-12, atol=1e-15)
        z2, _, _ = e.cls.predict(e.x, robot.x)
        np.testing.assert_allclose(z, z2)


def test_update_matches_a_plain_ekf(beacons_exp):
    """One step against an independent pose-only EKF written out here."""
    _, setup = beacons_exp
    exp = read_setup(setup)
    world = StochasticMap.load(setup.parent / "world.json")
    robot = DiffDriveRobot.from_settings(exp.robot)
    lm = localization_map(world, robot)
    steps = iter_steps(exp)
    for _ in range(3):
        step = next(steps)
        before = lm.robot
        pred, _, _ = before.predict_step(step.array(1), exp.sensors[1])
        res = localization_step(lm, exp, step)
        if not res.pairings:
            continue
        H, nu, R = [], [], []
        for p in res.pairings:
            obs = res.observations[p.observation]
            e = world.entity(p.feature_id)
            z, Hr, Hm = e.cls.predict(e.x, pred.x)
            H.append(Hr)
            nu.append(e.cls.innovation(obs.x, z))
            R.append(obs.C + Hm @ e.C @ Hm.T)
        H, nu = np.vstack(H), np.concatenate(nu)
        from scipy.linalg import block_diag

        S = H @ pred.C @ H.T + block_diag(*R)
        K = pred.C @ H.T @ np.linalg.inv(S)
        np.testing.assert_allclose(res.updated[0], pred.x + K @ nu, atol=1e-12)
        np.testing.assert_allclose(res.updated[1], pred.C - K @ H @ pred.C, atol=1e-14)
        np.testing.assert_allclose(res.innovation.S, S, rtol=1e-10)


def test_localization_on_simulated_data_is_consistent(beacons_exp):
    run, setup = beacons_exp
    res = run_localization(setup, setup.parent / "world.json")
    rep = consistency.check_arrays(np.arange(1, res.n_steps + 1), res.poses(),
                                   res.covariances(), run.truth[:res.n_steps, 2:5])
    assert rep.fraction_inside > 0.85
    assert 1.5 < rep.mean_nees < 4.5
    v, d = consistency.nis(res.history)
    assert 0.7 < v.sum() / d.sum() < 1.3


def test_history_csv_has_the_slam_format(beacons_exp, tmp_path):
    _, setup = beacons_exp
    res = run_localization(setup, setup.parent / "world.json", steps=8)
    p = tmp_path / "h.csv"
    res.write_history_csv(p)
    rows = list(csv.reader(p.open()))
    assert tuple(rows[0]) == HISTORY_HEADER and len(rows) == 9
    h = consistency.read_history(p)
    np.testing.assert_array_equal(h.x, res.poses())
    np.testing.assert_array_equal(h.C, res.covariances())


def test_map_without_features_is_refused(tmp_path):
    m = StochasticMap()
    m.add(DiffDriveRobot())
    p = tmp_path / "empty.json"
    m.save(p)
    with pytest.raises(MapFileError, match=r"empty.json, field entities: holds no feature"):
        load_map(p)


def test_cli_localize(beacons_exp, tmp_path, capsys):
    _, setup = beacons_exp
    h, png = tmp_path / "h.csv", tmp_path / "l.png"
    rc = main(["localize", str(setup), "--map", str(setup.parent / "world.json"),
               "--history", str(h), "--plot", str(png), "--steps", "20"])
    out = capsys.readouterr().out
    assert rc == 0 and "20 steps" in out and "unmatched" in out
    assert h.is_file() and png.stat().st_size > 1000
    rc = main(["localize", str(setup), "--map", str(tmp_path / "none.json")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------- real data
@pytest.mark.data
@pytest.mark.parametrize("name, max_dpos, max_dth", [
    ("sjursflat-lines", 0.10, 0.04),
    ("sjursflat-beacons", 0.25, 0.05),
])
def test_localization_on_the_slam_map_of_the_same_data(data_dir, tmp_path, name,
                                                       max_dpos, max_dth):
    """The map ``navbook slam NAME --save-map`` builds, then localization on the same
    data: the poses stay near SLAM's and the pose covariance is no larger (the map is
    taken as known). Measured: lines 5.8 cm / 0.019 rad, beacons 16.8 cm / 0.026 rad."""
    mp = tmp_path / "map.json"
    assert main(["slam", name, "--save-map", str(mp), "--quiet"]) == 0
    s = run_slam(name)
    loc = run_localization(name, mp)
    hs, hl = s.history_array(), loc.history_array()
    assert len(hs) == len(hl)
    dpos = np.hypot(*(hs[:, 4:6] - hl[:, 4:6]).T).max()
    dth = np.abs(np.mod(hs[:, 6] - hl[:, 6] + np.pi, 2 * np.pi) - np.pi).max()
    assert dpos < max_dpos and dth < max_dth
    ratio = hl[:, [7, 10, 12]] / hs[:, [7, 10, 12]]
    assert ratio.max() < 1.0 + 1e-9
    assert np.median(ratio) < 0.5
