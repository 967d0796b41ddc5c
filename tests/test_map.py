"""The stochastic map: layout, entities, growth, copies, display, JSON; a toy feature type."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from numdiff import central_jacobian  # tests/numdiff.py

from navbook.features import ArLineFeature, Feature, PointFeature, get_feature_class
from navbook.geometry import compound, diffangleunwrap, icompound, j1comp, j2comp, jinv
from navbook.map import MapEntry, MapFileError, StochasticMap
from navbook.robots import DiffDriveRobot


# --------------------------------------------------------------------------- toy feature
class OrientedPointFeature(Feature):
    """Test-only 3-D feature: a point with an orientation ``(x, y, φ)`` (e.g. a door).

    Defined here only, with no change to the library: it plugs into the map, its JSON
    files and (later) the SLAM loop through the Feature interface alone.
    """

    dim = 3
    kind = "test-oriented-point"
    typename = "oriented point feature"

    @classmethod
    def predict(cls, x_f, x_r):
        x_f, x_r = np.asarray(x_f, float), np.asarray(x_r, float)
        inv = icompound(x_r)
        z = compound(inv, x_f)
        H_r = j1comp(inv, x_f) @ jinv(x_r)
        H_m = j2comp(inv)
        return z, H_r, H_m

    @classmethod
    def integrate(cls, z, C_z, x_r, C_r):
        z, x_r = np.asarray(z, float), np.asarray(x_r, float)
        G_r = j1comp(x_r, z)
        G_z = j2comp(x_r)
        return compound(x_r, z), G_r @ C_r @ G_r.T + G_z @ C_z @ G_z.T, G_r

    @classmethod
    def innovation(cls, z_obs, z_pred):
        d = np.asarray(z_obs, float) - np.asarray(z_pred, float)
        d[..., 2] = diffangleunwrap(np.asarray(z_obs)[..., 2], np.asarray(z_pred)[..., 2])
        return d




def test_toy_feature_is_a_correct_feature(rng):
    xr = np.array([1.0, -2.0, 0.7])
    f = np.array([3.0, 1.0, 2.0])
    z, H_r, H_m = OrientedPointFeature.predict(f, xr)
    np.testing.assert_allclose(
        H_r, central_jacobian(lambda v: OrientedPointFeature.predict(f, v)[0], xr), atol=1e-8)
    np.testing.assert_allclose(
        H_m, central_jacobian(lambda v: OrientedPointFeature.predict(v, xr)[0], f), atol=1e-8)
    x_f, C_f, G_r = OrientedPointFeature.integrate(z, np.eye(3), xr, np.eye(3))
    np.testing.assert_allclose(x_f, f, atol=1e-12)
    assert get_feature_class("test-oriented-point") is OrientedPointFeature


def test_toy_feature_plugs_into_map_and_json(tmp_path):
    m = manual_map()
    toy = OrientedPointFeature(None, [1.0, 2.0, 3.0], np.diag([0.1, 0.2, 0.3]))
    cross = np.arange(3 * 7, dtype=float).reshape(3, 7) * 1e-4
    fid = m.add(toy, cross=cross)
    assert fid == 202  # one more than the largest id (101, 201): never a clash
    e = m.entity(fid)
    assert e.cls is OrientedPointFeature and e.kind == "test-oriented-point"
    assert e.slice == slice(7, 10)
    np.testing.assert_array_equal(m.C[7:10, :7], cross)
    m.save(tmp_path / "toy.json")
    back = StochasticMap.load(tmp_path / "toy.json")
    assert_maps_equal(back, m)
    assert isinstance(back.feature(fid), OrientedPointFeature)
    # vectorised prediction through the generic fallback
    ids, idx = back.groups()[OrientedPointFeature]
    Z, Hr, Hm = OrientedPointFeature.predict_many(back.x[idx], back.x[:3])
    assert ids == [fid] and Z.shape == (1, 3) and Hr.shape == (1, 3, 3)
    assert "oriented point feature id = 202" in repr(back)


# --------------------------------------------------------------------------- helpers
def manual_map():
    """The mini-tutorial of manual section 1.2.3."""
    G = StochasticMap("global map", 0)
    G.add(DiffDriveRobot("Piggy", [1, 2, np.pi / 6], 0.001 * np.eye(3), 0.2, 0.2, 0.5, 4, 0))
    G.add(PointFeature(101, [-2, 2], [[0.01, 0.002], [0.002, 0.03]]))
    G.add(ArLineFeature(201, [-np.pi / 3, 2], 0.001 * np.eye(2)))
    return G


def assert_maps_equal(a, b):
    assert a.name == b.name and a.time == b.time
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.C, b.C)
    ea, eb = a.entities(), b.entities()
    assert [(e.id, e.cls, e.slice) for e in ea] == [(e.id, e.cls, e.slice) for e in eb]
    for x, y in zip(ea, eb, strict=True):
        assert x.extras.keys() == y.extras.keys()
        for k in x.extras:
            np.testing.assert_array_equal(x.extras[k], y.extras[k])


# --------------------------------------------------------------------------- the manual
def test_manual_example_layout_and_display():
    G = manual_map()
    assert G.size == 7 and len(G) == 2 and G.n_entities == 3 and G.has_robot
    assert G.ids == [0, 101, 201]
    np.testing.assert_allclose(G.x, [1, 2, np.pi / 6, -2, 2, -np.pi / 3, 2])
    C = np.zeros((7, 7))
    C[:3, :3] = 0.001 * np.eye(3)
    C[3:5, 3:5] = [[0.01, 0.002], [0.002, 0.03]]
    C[5:, 5:] = 0.001 * np.eye(2)
    np.testing.assert_array_equal(G.C, C)
    text = repr(G)
    for part in ('Map "global map"', "Robot:", "differential drive robot id = 0",
                 "name = Piggy", "form type = 4", "Features:", "point feature id = 101",
                 "alpha,r line feature id = 201", "alpha = -1.0472"):
        assert part in text
    assert text.index("Robot:") < text.index("id = 101") < text.index("id = 201")
    assert "Robot: none" in repr(StochasticMap())


def test_iteration_yields_features_with_their_blocks():
    G = manual_map()
    es = list(G)
    assert [e.id for e in es] == [101, 201]
    assert all(isinstance(e, MapEntry) for e in es)
    p, l = es
    assert (p.kind, p.cls, p.slice, p.dim) == ("point", PointFeature, slice(3, 5), 2)
    assert (l.kind, l.cls, l.slice) == ("arline", ArLineFeature, slice(5, 7))
    np.testing.assert_array_equal(p.x, [-2, 2])
    np.testing.assert_array_equal(p.C, [[0.01, 0.002], [0.002, 0.03]])
    f = G.feature(201)
    assert isinstance(f, ArLineFeature) and f.id == 201
    np.testing.assert_array_equal(f.x, [-np.pi / 3, 2])
    f.x[0] = 5.0  # a copy
    assert G.x[5] == -np.pi / 3
    assert 101 in G and 5 not in G
    with pytest.raises(KeyError, match="no entity with id 5"):
        G.entity(5)
    with pytest.raises(TypeError, match="not a feature"):
        G.entity(0).feature()


# --------------------------------------------------------------------------- robot
def test_robot_and_set_robot_keep_cross_covariances():
    G = manual_map()
    G.C[0:3, 3:5] = 1e-4
    G.C[3:5, 0:3] = 1e-4
    r = G.robot
    assert isinstance(r, DiffDriveRobot) and r.name == "Piggy" and r.b == 0.5
    np.testing.assert_array_equal(r.x, [1, 2, np.pi / 6])
    r2 = r.copy(x=[5, 6, 0.1], C=0.5 * np.eye(3), name="Pluto")
    G.set_robot(r2)
    assert G.robot == r2
    np.testing.assert_array_equal(G.C[0:3, 3:5], 1e-4)
    np.testing.assert_array_equal(G.x[3:5], [-2, 2])
    with pytest.raises(ValueError, match="read-only"):
        r.x[0] = 99.0  # G.robot is a snapshot: a write would be lost, so it raises
    with pytest.raises(ValueError, match="read-only"):
        G.robot.C[0, 0] = 99.0
    assert G.x[0] == 5.0 and G.C[0, 0] == 0.5
    assert G.robot.copy().x.flags.writeable  # a copy of the snapshot is the user's
    with pytest.raises(ValueError, match="already holds a robot"):
        G.add(r2)
    with pytest.raises(ValueError, match="no robot"):
        StochasticMap().set_robot(r2)
    assert StochasticMap().robot is None


def test_robot_added_last_goes_first():
    m = StochasticMap("a priori")
    m.add(PointFeature(1, [1, 2], np.eye(2)))
    m.add(ArLineFeature(2, [0.5, 3], 2 * np.eye(2)), cross=[[0.1, 0.2], [0.3, 0.4]])
    before = m.C.copy()
    m.add(DiffDriveRobot("r", [7, 8, 0.5], 3 * np.eye(3)))
    assert m.ids == [0, 1, 2] and [e.slice for e in m] == [slice(3, 5), slice(5, 7)]
    np.testing.assert_array_equal(m.x, [7, 8, 0.5, 1, 2, 0.5, 3])
    np.testing.assert_array_equal(m.C[3:, 3:], before)
    np.testing.assert_array_equal(m.C[:3, 3:], 0)


# --------------------------------------------------------------------------- add
def test_ids_explicit_default_and_slam_numbering():
    m = StochasticMap()
    m.add(DiffDriveRobot("r"))
    assert m.next_id() == 1
    # SLAM numbering (spec §8): a new feature's id is the number of entities before it
    got = [m.add(PointFeature(None, [k, 0.0])) for k in range(3)]
    assert got == [1, 2, 3]
    assert m.add(PointFeature(7, [0, 0]), id=42) == 42
    assert m.add(PointFeature(8, [0, 0])) == 8
    with pytest.raises(ValueError, match="already holds an entity with id 8"):
        m.add(PointFeature(8, [0, 0]))
    with pytest.raises(ValueError, match="already holds an entity with id 1"):
        m.add_many([PointFeature(None, [0, 0]), PointFeature(1, [0, 0])])
    assert m.size == 3 + 2 * 5  # failed adds change nothing
    with pytest.raises(TypeError):
        m.add("feature")  # type: ignore[arg-type]


def test_add_with_cross_covariance_and_shapes():
    G = manual_map()
    n = G.size
    cross = np.arange(2 * n, dtype=float).reshape(2, n) * 1e-5
    G.add(PointFeature(301, [4, 4], 0.02 * np.eye(2)), cross=cross)
    np.testing.assert_array_equal(G.C[n:, :n], cross)
    np.testing.assert_array_equal(G.C[:n, n:], cross.T)
    np.testing.assert_array_equal(G.C, G.C.T)
    with pytest.raises(ValueError, match=r"\(2, 9\)"):
        G.add(PointFeature(302, [0, 0]), cross=np.zeros((2, 3)))


def slam_augment_one_by_one(m, feats, G_rs):
    """Spec §8 step 6: cross-covariance G_r C_Rj with every entity j so far."""
    for f, G_r in zip(feats, G_rs, strict=True):
        m.add(f, cross=G_r @ m.C[0:3, :], id=m.next_id())


def test_add_many_equals_adding_one_by_one(rng):
    base = manual_map()
    feats, G_rs = [], []
    for k in range(6):
        cls = PointFeature if k % 2 else ArLineFeature
        A = rng.normal(size=(2, 2))
        feats.append(cls(None, rng.normal(size=2), A @ A.T))
        G_rs.append(rng.normal(size=(2, 3)))
    a = base.copy()
    slam_augment_one_by_one(a, feats, G_rs)
    # the same in one call: stacked cross-covariances and the joint new block
    b = base.copy()
    n = b.size
    Gs = np.vstack(G_rs)                                   # (D, 3)
    cross = Gs @ b.C[0:3, :]                               # (D, n)
    C_new = Gs @ b.C[0:3, 0:3] @ Gs.T                      # among the new ones
    for k, f in enumerate(feats):                          # own blocks: as given (the
        s = slice(2 * k, 2 * k + 2)                        # SLAM loop puts integrate's C_f)
        C_new[s, s] = f.C
    ids = b.add_many(feats, C_new=C_new, cross=cross, ids=range(b.next_id(), b.next_id() + 6))
    assert ids == [202, 203, 204, 205, 206, 207] == a.ids[3:]
    np.testing.assert_allclose(b.C, a.C, rtol=1e-13, atol=1e-18)
    np.testing.assert_array_equal(b.x, a.x)
    assert b.size == n + 12


def test_add_many_default_is_block_diagonal():
    m = StochasticMap()
    m.add_many([PointFeature(1, [1, 2], np.eye(2)), ArLineFeature(2, [3, 4], 2 * np.eye(2))])
    np.testing.assert_array_equal(m.C, np.diag([1.0, 1, 2, 2]))
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        StochasticMap().add_many([PointFeature(1, [0, 0]), PointFeature(2, [0, 0])],
                                 C_new=np.eye(3))


def test_growth_is_amortised_and_views_stay_correct(rng):
    m = StochasticMap()
    m.add(DiffDriveRobot("r", [0, 0, 0], np.eye(3)))
    reallocs, cap = 0, m.capacity
    X = [np.zeros(3)]
    for k in range(1000):
        f = PointFeature(None, rng.normal(size=2), (k + 1) * np.eye(2))
        m.add(f, cross=np.full((2, m.size), 1e-6 * k))
        X.append(f.x)
        if m.capacity != cap:
            reallocs, cap = reallocs + 1, m.capacity
    assert m.size == 2003 and len(m) == 1000
    assert reallocs <= 25 and m.capacity < 2 * m.size + 16
    np.testing.assert_array_equal(m.x, np.concatenate(X))
    np.testing.assert_array_equal(m.C, m.C.T)
    np.testing.assert_array_equal(np.diag(m.C)[3:], np.repeat(np.arange(1, 1001), 2))
    np.testing.assert_array_equal(m.C[2001:, 0:2001], 1e-6 * 999)
    assert m.x.base is not None and m.C.shape == (2003, 2003)
    m.reserve(3000)
    assert m.capacity == 3000 and m.size == 2003
    np.testing.assert_array_equal(np.diag(m.C)[3:], np.repeat(np.arange(1, 1001), 2))


# --------------------------------------------------------------------------- state
def test_state_and_set_state():
    G = manual_map()
    x, C = G.state()
    x[0] = 100.0
    C[0, 0] = 100.0
    assert G.x[0] == 1.0 and G.C[0, 0] == 0.001  # copies
    G.set_state(x, C)
    assert G.x[0] == 100.0 and G.C[0, 0] == 100.0 and G.robot.x[0] == 100.0
    with pytest.raises(ValueError, match=r"\(7,\)"):
        G.set_state(x[:-1], C)
    with pytest.raises(ValueError, match="NaN"):
        G.set_state(np.full(7, np.nan), C)
    G.x[3] = -7.0  # the views are writable
    assert G.entity(101).x[0] == -7.0


def test_copy_is_independent():
    G = manual_map()
    G.entity(201).extras["endpoints"] = np.zeros((1, 2, 2))
    H = G.copy()
    assert_maps_equal(H, G)
    H.x[0] = 50.0
    H.C[3, 3] = 50.0
    H.entity(201).extras["endpoints"][0, 0, 0] = 1.0
    H.add(PointFeature(999, [0, 0]))
    assert G.x[0] == 1.0 and G.C[3, 3] == 0.01 and G.size == 7 and 999 not in G
    assert G.entity(201).extras["endpoints"][0, 0, 0] == 0.0


def test_groups_for_vectorised_prediction():
    G = manual_map()
    G.add(PointFeature(102, [3, 1], np.eye(2)))
    g = G.groups()
    ids, idx = g[PointFeature]
    assert ids == [101, 102]
    np.testing.assert_array_equal(idx, [[3, 4], [7, 8]])
    Z, _, _ = PointFeature.predict_many(G.x[idx], G.x[:3])
    np.testing.assert_allclose(Z[1], PointFeature.predict([3, 1], G.x[:3])[0])
    assert g[ArLineFeature][0] == [201]


# --------------------------------------------------------------------------- JSON
def test_json_round_trip_is_exact(tmp_path, rng):
    G = manual_map()
    G.add(ArLineFeature(202, [-0.3, -1.5], 0.01 * np.eye(2),
                        endpoints=rng.normal(size=(2, 2, 2))))  # alpha < 0 and r < 0 kept
    A = rng.normal(size=(G.size, G.size))
    G.set_state(G.x + rng.normal(size=G.size) * 1e-3, A @ A.T / 3)
    G.time = 731125.5
    path = tmp_path / "map.json"
    G.save(path)
    d = json.loads(path.read_text())
    assert set(d) >= {"state", "covariance", "entities"}
    assert d["entities"][1] == {"type": "point", "id": 101, "index": [3, 4], "extras": {}}
    assert d["entities"][0]["type"] == "robotdd" and d["entities"][0]["extras"]["name"] == "Piggy"
    assert len(d["covariance"]) == G.size and len(d["covariance"][0]) == G.size
    H = StochasticMap.load(path)
    assert_maps_equal(H, G)
    assert H.robot == G.robot
    np.testing.assert_array_equal(H.feature(202).endpoints, G.feature(202).endpoints)
    assert H.x[7] < 0 and H.x[8] < 0


def test_json_hand_written_a_priori_map(tmp_path):
    text = """{"state": [1.0, 2.0, 0.5, 3.0],
      "covariance": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, 0], [0, 0, 0, 2]],
      "entities": [{"type": "point", "id": 5, "index": [0, 1]},
                   {"type": "arline", "id": 6, "index": [2, 3], "extras": {}}]}"""
    (tmp_path / "prior.json").write_text(text)
    m = StochasticMap.load(tmp_path / "prior.json")
    assert not m.has_robot and m.ids == [5, 6] and m.name == "global map"
    np.testing.assert_array_equal(m.entity(6).C, 2 * np.eye(2))


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d["entities"][1].update(type="triangle"), "entities[1].type"),
    (lambda d: d["entities"][1].update(index=[4, 5]), "entities[1].index"),
    (lambda d: d["entities"][2].update(id=101), "entities[2].id"),
    (lambda d: d["entities"][2].update(id="x"), "entities[2].id"),
    (lambda d: d["covariance"].pop(), "covariance"),
    (lambda d: d.pop("state"), "state"),
    (lambda d: d["entities"].pop(), "entities"),
    (lambda d: d["entities"].insert(0, d["entities"].pop(1)), "entities[0].index"),
    (lambda d: d["entities"][0]["extras"].update(b=-1), "entities[0].extras"),
    (lambda d: d["entities"][2]["extras"].update(endpoints=[1, 2, 3]), "entities[2].extras"),
    (lambda d: d["entities"][2]["extras"].update(colour="red"), "entities[2].extras"),
])
def test_json_errors_name_the_file_and_field(tmp_path, mutate, field):
    d = manual_map().to_dict()
    mutate(d)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(MapFileError) as info:
        StochasticMap.load(path)
    msg = str(info.value)
    assert "bad.json" in msg and f"field {field}" in msg, msg
    assert isinstance(info.value, ValueError)


def test_json_syntax_error_names_the_line(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n "state": [1, 2,\n ]\n}\n')
    with pytest.raises(MapFileError, match=r"broken\.json, line 3"):
        StochasticMap.load(path)


def test_map_file_error_is_an_input_error():
    io = pytest.importorskip("navbook.io")
    assert issubclass(MapFileError, io.NavbookInputError)


def test_draw_delegates_to_plotting(monkeypatch):
    import sys
    import types

    fake = types.ModuleType("navbook.plotting")
    fake.draw_map = lambda m, ax=None, **kw: [("map", m.name, ax, kw)]
    monkeypatch.setitem(sys.modules, "navbook.plotting", fake)
    assert manual_map().draw(ax="AX", ids=True) == [("map", "global map", "AX", {"ids": True})]


# --------------------------------------------------------------------------- identity
def test_next_id_never_clashes_with_gaps_in_the_ids():
    # issue 14: robot 0 with features 3 and 7 used to get 3 (the number of entities),
    # which the map then refused
    m = StochasticMap()
    assert m.next_id() == 0
    m.add(DiffDriveRobot("r"))
    assert m.next_id() == 1
    m.add(PointFeature(3, [0.0, 0.0]))
    m.add(PointFeature(7, [1.0, 0.0]))
    assert m.next_id() == 8
    assert m.add(PointFeature(None, [2.0, 0.0])) == 8
    assert m.add(PointFeature(None, [3.0, 0.0]), id=m.next_id()) == 9
    assert m.add_many([PointFeature(None, [0, 0]), PointFeature(20, [0, 0]),
                       PointFeature(None, [0, 0])]) == [10, 20, 21]
    assert m.ids == [0, 3, 7, 8, 9, 10, 20, 21]


def test_next_id_is_the_originals_count_in_maps_slam_builds():
    # spec §8: id = number of entities before it; with ids 0, 1, 2, ... max + 1 is that
    m = StochasticMap()
    m.add(DiffDriveRobot("r"))
    for k in range(5):
        assert m.next_id() == m.n_entities == k + 1
        m.add(PointFeature(None, [k, 0.0]), id=m.next_id())
    assert m.ids == list(range(6))


def test_feature_copies_x_and_C_alike():
    x, C = np.array([1.0, 2.0]), np.eye(2)
    f = PointFeature(1, x, C)
    x[0] = 9.0
    C[0, 0] = 9.0
    assert f.x[0] == 1.0 and f.C[0, 0] == 1.0
    f.x[1] = 5.0  # the feature's own array is writable
    assert x[1] == 2.0


def test_map_snapshots_raise_on_write_and_extras_are_not_shared():
    m = manual_map()
    e = m.entity(101)
    with pytest.raises(ValueError, match="read-only"):
        e.x[0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        e.C[0, 0] = 5.0
    m.x[e.slice][0] = 5.0  # writing the map itself works
    assert m.entity(101).x[0] == 5.0
    ends = np.zeros((1, 2, 2))
    line = ArLineFeature(None, [0.1, 1.0], np.eye(2), endpoints=ends)
    fid = m.add(line)
    line.endpoints[0, 0, 0] = 7.0
    assert m.entity(fid).extras["endpoints"][0, 0, 0] == 0.0


@pytest.mark.parametrize("where, field", [("state", "state[3]"), ("cov", "covariance[3][4]"),
                                          ("extras", "entities[1].extras")])
def test_saving_a_non_finite_map_is_an_error_and_writes_nothing(tmp_path, where, field):
    # issue 13: `--set robot.x=[1e300;1e300;0] --save-map` died with "Out of range float
    # values are not JSON compliant" and left an empty file
    G = StochasticMap()
    G.add(DiffDriveRobot("r", [0, 0, 0], 0.01 * np.eye(3)))
    G.add(PointFeature(101, [1, 2], 0.01 * np.eye(2)))
    x, C = G.state()
    if where == "state":
        x[3] = np.inf
    elif where == "cov":
        C[3, 4] = C[4, 3] = -np.inf
    else:
        G.entity(101).extras["seen"] = [1.0, float("inf")]
    G.set_state(x, C)
    path = tmp_path / "m.json"
    with pytest.raises(MapFileError, match=r"m\.json.*" + re.escape(field) + ".*finite"):
        G.save(path)
    assert not path.exists()
