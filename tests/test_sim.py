"""navbook.sim: worlds, the simulated sensors against the filter's models, the written
experiment, known data association, the sim-* datasets and ``navbook simulate``."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

import navbook
from navbook import sim
from navbook.cli import main
from navbook.extraction import extract_beacons, extract_lines
from navbook.features import ArLineFeature
from navbook.io import iter_steps, read_setup
from navbook.map import StochasticMap
from navbook.robots import DiffDriveRobot
from navbook.slam import HISTORY_HEADER, run_slam


@pytest.fixture(scope="module")
def beacons_exp(tmp_path_factory):
    run = sim.simulate(sim.shipped_world("beacons"), steps=40, seed=5)
    return run, sim.write_experiment(run, tmp_path_factory.mktemp("b") / "exp", "simb")


@pytest.fixture(scope="module")
def corridor_exp(tmp_path_factory):
    run = sim.simulate(sim.shipped_world("corridor"), steps=60, seed=2)
    return run, sim.write_experiment(run, tmp_path_factory.mktemp("c") / "exp", "simc")


# ---------------------------------------------------------------------------- worlds
def test_shipped_worlds_are_what_navbooks_code_makes():
    for name, make in sim.SHIPPED_WORLDS.items():
        shipped = sim.shipped_world(name)
        made = make()
        assert shipped.to_dict() == made.to_dict()


def test_world_round_trip_and_start_default(tmp_path):
    p = tmp_path / "w.json"
    p.write_text(json.dumps({"walls": [[0, 0, 4, 0]], "path": [[1, 1], [1, 3]]}))
    w = sim.read_world(p)
    assert w.name == "w"
    np.testing.assert_allclose(w.start, [1, 1, math.pi / 2])
    w.save(tmp_path / "w2.json")
    assert sim.read_world(tmp_path / "w2.json").to_dict()["walls"] == [[0, 0, 4, 0]]


@pytest.mark.parametrize("doc, field, words", [
    ({"walls": [[0, 0, 1]], "path": [[0, 0], [1, 1]]}, "walls[0]", "4 finite numbers"),
    ({"walls": [[0, 0, 1, "x"]], "path": [[0, 0], [1, 1]]}, "walls[0]", "4 finite"),
    ({"walls": [[0, 0, 0, 0]], "path": [[0, 0], [1, 1]]}, "walls[0]", "zero length"),
    ({"path": [[0, 0]]}, "path", "at least 2 points"),
    ({"walls": []}, "path", "missing"),
    ({"path": [[0, 0], [1, 1]], "start": [0, 0]}, "start[0]", "3 finite"),
    ({"path": [[0, 0], [1, 1]], "wals": []}, "wals", "unknown field"),
    ([1, 2], "<top>", "JSON object"),
])
def test_bad_world_names_file_and_field(tmp_path, doc, field, words):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(sim.WorldFileError) as e:
        sim.read_world(p)
    msg = str(e.value)
    assert "bad.json" in msg and f"field {field}" in msg and words in msg


def test_invalid_json_names_line(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"path": [[0, 0],\n [1, 1]')
    with pytest.raises(sim.WorldFileError, match=r"bad.json, line 2"):
        sim.read_world(p)


def test_wall_lines_are_seen_with_positive_r_from_the_path():
    w = sim.corridor_world()
    lines = w.wall_lines()
    for (a, r), wall in zip(lines, w.walls, strict=True):
        x1, y1, x2, y2 = wall                     # both end points lie on the line
        for x, y in ((x1, y1), (x2, y2)):
            assert x * math.cos(a) + y * math.sin(a) == pytest.approx(r, abs=1e-12)
        mid = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
        near = w.path[np.argmin(np.hypot(*(w.path - mid).T))]
        z, _, _ = ArLineFeature.predict(np.array([a, r]), np.array([*near, 0.0]))
        assert z[1] > 0


# ---------------------------------------------------------------------------- sensors
def test_ray_cast_hits_the_nearest_wall():
    walls = np.array([[2.0, -1, 2, 1], [3.0, -5, 3, 5]])
    d, lab = sim._ray_cast(np.zeros(2), np.array([0.0, math.pi, math.atan2(2, 2.0)]), walls)
    assert d[0] == pytest.approx(2.0) and lab[0] == 1
    assert math.isinf(d[1]) and lab[1] == 0
    assert d[2] == pytest.approx(3 * math.sqrt(2)) and lab[2] == 2   # passes wall 1's end


def test_odometry_noise_is_the_filters_chong_kleeman_model():
    """Two steps of driving, many seeds: the true pose's error against the pose dead
    reckoned from that run's own encoders has the covariance DiffDriveRobot.predict
    computes (variances kl|s_l|, kr|s_r| in m²)."""
    cfg = sim.SimConfig(kl=4e-4, kr=1e-4, C0=1e-12)
    world = sim.World(np.zeros((0, 4)), np.zeros((0, 2)), np.array([[0, 0], [3, 2.0]]),
                      np.zeros(3), "line")
    errs, covs = [], []
    for seed in range(500):
        run = sim.simulate(world, steps=3, seed=seed, config=cfg)
        r = DiffDriveRobot(x=run.truth[0, 2:5], C=np.zeros((3, 3)), rl=cfg.rl, rr=cfg.rr,
                           b=cfg.b)
        pred, _, _ = r.predict(run.enc[:, 1:3], cfg.kl, cfg.kr)
        e = run.truth[-1, 2:5] - pred.x
        e[2] = (e[2] + math.pi) % (2 * math.pi) - math.pi
        errs.append(e)
        covs.append(pred.C)
    E, C = np.array(errs), np.mean(covs, axis=0)
    np.testing.assert_allclose(E.mean(axis=0), 0, atol=4 * math.sqrt(C.diagonal().max() / 500))
    C_emp = np.cov(E.T)
    # 500 samples: a variance has ~6 % sampling error, a correlation ~0.05
    np.testing.assert_allclose(np.diag(C_emp), np.diag(C), rtol=0.2)
    corr = C / np.sqrt(np.outer(C.diagonal(), C.diagonal()))
    corr_emp = C_emp / np.sqrt(np.outer(C_emp.diagonal(), C_emp.diagonal()))
    np.testing.assert_allclose(corr_emp, corr, atol=0.12)
    # the NEES of these errors is chi2(3): mean 3
    nees = np.einsum("ki,ij,kj->k", E, np.linalg.inv(C), E)
    assert 2.6 < nees.mean() < 3.4


def test_scan_lines_within_their_uncertainty_of_the_true_walls(corridor_exp):
    run, setup = corridor_exp
    exp = read_setup(setup)
    world = StochasticMap.load(setup.parent / "world.json")
    ds = []
    for step in iter_steps(exp):
        pose = run.truth[step.k - 1, 2:5]
        for f in extract_lines(step.sensors[2], exp.sensors[2], exp.params):
            best = math.inf
            for e in world:
                if e.cls is not ArLineFeature:
                    continue
                z, _, _ = ArLineFeature.predict(e.x, pose)
                if z[1] < 0:
                    z = np.array([z[0] + math.pi, -z[1]])
                nu = ArLineFeature.innovation(f.x, z)
                best = min(best, float(nu @ np.linalg.solve(f.C, nu)))
            ds.append(best)
    ds = np.array(ds)
    assert len(ds) > 60
    # chi2(2): median 1.386 (sampling sd ~0.2 for ~90 lines), 95 % below 5.99 (a few
    # corner-cut segments are allowed)
    assert 0.8 < np.median(ds) < 2.0
    assert np.mean(ds < 5.99) > 0.85


def test_beacons_are_found_where_they_are(beacons_exp):
    run, setup = beacons_exp
    exp = read_setup(setup)
    w = sim.shipped_world("beacons")
    n = 0
    for step in iter_steps(exp):
        pose = run.truth[step.k - 1, 2:5]
        feats = extract_beacons(step.sensors[3], exp.sensors[3], exp.params)
        assert len(feats) == len(set(run.beacon_labels[step.k - 1].tolist()))
        for f in feats:
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pw = pose[:2] + np.array([[c, -s], [s, c]]) @ f.x
            d = np.hypot(*(w.beacons - pw).T).min()
            np.testing.assert_allclose(f.C, np.eye(2) * run.config.Cb / run.config.beacon_hits)
            assert d < 5 * math.sqrt(run.config.Cb / run.config.beacon_hits)
            n += 1
    assert n > 100


def test_one_generator_makes_runs_reproducible():
    w = sim.shipped_world("beacons")
    a = sim.simulate(w, steps=5, seed=3)
    b = sim.simulate(w, steps=5, rng=np.random.default_rng(3))
    c = sim.simulate(w, steps=5, seed=4)
    np.testing.assert_array_equal(a.enc, b.enc)
    np.testing.assert_array_equal(a.scans[4], b.scans[4])
    assert not np.array_equal(a.truth, c.truth)


# ---------------------------------------------------------------------------- files
def test_written_experiment_loads_and_matches_the_truth_steps(beacons_exp, tmp_path):
    run, setup = beacons_exp
    folder = setup.parent
    assert {p.name for p in folder.iterdir()} >= {
        "simbsetup.m", "simb.enc", "simb.scn", "simb.bcn", "truth.csv", "world.json",
        "labels.csv"}
    exp = read_setup(setup)
    assert exp.params.compensa == 0 and exp.params.compensr == 0
    assert exp.sensors[1].kl == run.config.kl and exp.sensors[2].stdrho == run.config.stdrho
    np.testing.assert_array_equal(exp.sensors[2].xs, run.config.xs)
    res = run_slam(setup)
    hist = tmp_path / "h.csv"
    res.write_history_csv(hist)
    truth = list(csv.reader((folder / "truth.csv").open()))
    assert tuple(truth[0]) == sim.TRUTH_HEADER
    h = list(csv.reader(hist.open()))
    assert tuple(h[0]) == HISTORY_HEADER
    assert [r[0] for r in h[1:]] == [r[0] for r in truth[1:]]     # the same steps
    tt = sim.read_truth(folder / "truth.csv")
    np.testing.assert_array_equal(tt[:, 1], [s.time for s in res.history])
    world = StochasticMap.load(folder / "world.json")
    assert len(world) == 12 and not world.C.any()
    w = sim.shipped_world("beacons")
    np.testing.assert_array_equal(world.x[-16:].reshape(-1, 2), w.beacons)


def test_write_refuses_a_non_empty_folder(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "f").write_text("")
    run = sim.simulate(sim.shipped_world("beacons"), steps=2, seed=0)
    with pytest.raises(navbook.io.NavbookInputError, match="not an empty folder"):
        sim.write_experiment(run, tmp_path / "x")
    assert [p.name for p in tmp_path.iterdir()] == ["x"]            # nothing half-written


def test_known_association_pairs_by_labels(beacons_exp):
    _, setup = beacons_exp
    assoc = sim.known_association(setup)
    res = run_slam(setup, associate=assoc)
    # one map feature per world feature seen, no duplicates, each near its world feature
    assert len(res.map) == len(assoc.to_map) == len(set(assoc.to_map.values()))
    assert len(res.map) >= 8
    for wid, mid in assoc.to_map.items():
        e, w = res.map.entity(mid), assoc.world.entity(wid)
        assert e.cls is w.cls
        d = e.cls.innovation(e.x, w.x)
        assert np.abs(d).max() < 0.1
    assert len(run_slam(setup, associate="labels").map) == len(res.map)
    res_nn = run_slam(setup)
    assert len(res_nn.map) >= len(res.map)
    assert res.n_pairings > res_nn.n_pairings * 0.9


def test_innovation_is_what_the_update_uses(beacons_exp):
    _, setup = beacons_exp
    res = run_slam(setup, steps=10, keep="full")  # the local maps are inspected
    for s in res.history:
        inn = s.innovation
        assert inn.dof == sum(inn.dims) == inn.nu.shape[0]
        assert inn.dims == [type(s.observations[p.observation]).dim for p in s.pairings]
        assert inn.pairings == s.pairings
        if inn.dof:
            np.testing.assert_allclose(inn.S, inn.S.T)
            assert np.linalg.eigvalsh(inn.S).min() > 0
            assert inn.nis() >= 0


# ---------------------------------------------------------------------------- datasets, CLI
def test_sim_datasets_generate_once_and_run(tmp_path, monkeypatch):
    monkeypatch.setenv("NAVBOOK_CACHE", str(tmp_path / "cache"))
    exp = navbook.datasets.load("sim-beacons")
    assert exp.name == "sim-beacons"
    first = exp.path.stat().st_mtime_ns
    again = navbook.datasets.load("sim-beacons")
    assert again.path == exp.path and again.path.stat().st_mtime_ns == first
    res = navbook.run_slam("sim-beacons", steps=5)
    assert res.n_steps == 5
    assert "sim-corridor" in navbook.datasets.sim_names()


def test_cli_simulate_writes_an_experiment(tmp_path, capsys):
    out = tmp_path / "o"
    rc = main(["simulate", str(out), "--world", "corridor", "--steps", "12", "--seed", "3",
               "--set", "stdrho=0.02", "--set", "xs=[0.1;0;0]"])
    assert rc == 0
    exp = read_setup(out / "simcorridorsetup.m")
    assert exp.sensors[2].stdrho == 0.02
    np.testing.assert_array_equal(exp.sensors[2].xs, [0.1, 0, 0])
    assert len(sim.read_truth(out / "truth.csv")) == 12
    assert not (out / "simcorridor.bcn").exists()      # no beacons in the corridor
    rc = main(["slam", str(out / "simcorridorsetup.m"), "--quiet"])
    assert rc == 0


@pytest.mark.parametrize("args, words", [
    (["--world", "nowhere"], "unknown world"),
    (["--world", "beacons", "--steps", "0"], "--steps must be >= 1"),
    (["--world", "beacons", "--set", "stdrho=-1"], "positive"),
    (["--world", "beacons", "--set", "nofield=1"], "unknown simulation field"),
])
def test_cli_simulate_bad_input(tmp_path, capsys, args, words):
    rc = main(["simulate", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_slam_and_datasets_know_the_sim_names(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NAVBOOK_CACHE", str(tmp_path / "cache"))
    png = tmp_path / "map.png"
    assert main(["slam", "sim-corridor", "--steps", "6", "--plot", str(png), "--quiet"]) == 0
    assert png.stat().st_size > 1000
    assert main(["datasets", "--no-steps"]) == 0
    out = capsys.readouterr().out
    assert "sim-corridor" in out and "sim-beacons" in out


def test_runs_are_bounded(tmp_path):
    tiny = sim.World(np.zeros((0, 4)), np.zeros((0, 2)), np.array([[0, 0], [0.01, 0], [0, 0.0]]),
                     np.zeros(3), "tiny")
    run = sim.simulate(tiny, seed=0)              # every waypoint within reach: ends at once
    assert run.n_steps <= 2
    with pytest.raises(navbook.io.NavbookInputError, match="at most"):
        sim.simulate(sim.shipped_world("beacons"), steps=sim.MAX_STEPS + 1)
