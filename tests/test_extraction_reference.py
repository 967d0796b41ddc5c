"""Extraction against the original toolbox, step by step, for all four experiments.

Every step's readings come from the importer (``navbook.io.iter_steps`` over
``navbook.datasets.load``); the sensor with an extraction function (the scan sensor 2 for
lines, the beacon sensor 3 in sjursflat-beacons) is fed to the extractor the setup file
names. The local map must have the same number of features as ``<exp>_steps.txt`` and
``<exp>_observations.txt`` (steps without observations included, e.g. bakery1 step 1), in
the same order, with (α, r) or (x, y) and the covariance within 1e-9 relative or 1e-12
absolute of ``<exp>_observations.txt``.
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = [pytest.mark.data, pytest.mark.reference]

EXPERIMENTS = {
    "sjursflat-beacons": ("extractbeacons", 3, "PointFeature"),
    "sjursflat-lines": ("extractlines", 2, "ArLineFeature"),
    "bakery1": ("extractlines", 2, "ArLineFeature"),
    "bakery3": ("extractlines", 2, "ArLineFeature"),
}
RTOL, ATOL = 1e-9, 1e-12


@pytest.mark.parametrize("exp_name", sorted(EXPERIMENTS))
def test_extraction_matches_original_every_step(exp_name, data_dir, reference_dir):
    import navbook.datasets
    import navbook.io
    from navbook.extraction import get_extractor

    fname, sid, cls = EXPERIMENTS[exp_name]
    exp = navbook.datasets.load(exp_name, root=data_dir)
    users = [i for i, s in exp.sensors.items() if s.extractionfnc]
    assert users == [sid] and exp.sensors[sid].extractionfnc == fname
    sensor = exp.sensors[sid]
    extractor = get_extractor(sensor.extractionfnc)

    obs = np.loadtxt(reference_dir / f"{exp_name}_observations.txt", ndmin=2)
    counts = np.loadtxt(reference_dir / f"{exp_name}_steps.txt", ndmin=2)[:, 1].astype(int)
    steps = list(navbook.io.iter_steps(exp, start=1, steps=len(counts)))
    assert len(steps) == len(counts), "the importer must deliver every reference step"

    wrong_count, wrong_value, nfeat = [], [], 0
    for step in steps:
        feats = extractor(step.sensors.get(sid, []), sensor, exp.params)
        want = obs[obs[:, 0] == step.k]
        assert len(want) == counts[step.k - 1]
        if len(feats) != len(want):
            wrong_count.append((step.k, len(feats), len(want)))
            continue
        assert all(type(f).__name__ == cls for f in feats)
        assert [int(i) for i in want[:, 1]] == list(range(1, len(want) + 1))
        nfeat += len(feats)
        for f, row in zip(feats, want, strict=True):
            got = np.array([f.x[0], f.x[1], f.C[0, 0], f.C[0, 1], f.C[1, 1]])
            assert f.C[0, 1] == f.C[1, 0]
            if not np.allclose(got, row[2:], rtol=RTOL, atol=ATOL):
                wrong_value.append((step.k, int(row[1]), float(np.max(np.abs(got - row[2:])))))
    assert not wrong_count, f"{len(wrong_count)} steps with another number of features " \
                            f"(step, got, want): {wrong_count[:5]}"
    assert not wrong_value, f"{len(wrong_value)} features differ (step, index, max abs " \
                            f"error): {wrong_value[:5]}"
    assert nfeat == len(obs)


def test_bakery1_step1_has_no_observations_and_a_cyclic_scan(data_dir):
    import navbook.datasets
    import navbook.io
    from navbook.extraction import extract_line_tables

    exp = navbook.datasets.load("bakery1", root=data_dir)
    step = next(iter(navbook.io.iter_steps(exp, start=1, steps=1)))
    readings = step.sensors[2]
    assert len(readings) == 1 and readings[0]["data2"].size == 46
    res = extract_line_tables(readings, exp.sensors[2], exp.params)
    feats, lines = res.features, res.lines
    assert feats == []
    assert all(not rec.accepted for rec in lines)  # lines found, all shorter than minlength


def test_line_tables_and_endpoints_on_a_real_scan(data_dir):
    """Tables are consistent with the local map on sjursflat-lines step 10."""
    import navbook.datasets
    import navbook.io
    from navbook.extraction import extract_line_tables

    exp = navbook.datasets.load("sjursflat-lines", root=data_dir)
    step = list(navbook.io.iter_steps(exp, start=1, steps=10))[-1]
    res = extract_line_tables(step.sensors[2], exp.sensors[2], exp.params)
    feats, segs, lines = res.features, res.segments, res.lines
    assert feats
    acc = [rec for rec in lines if rec.accepted]
    assert [rec.id for rec in acc] == [f.id for f in feats]
    for f, rec in zip(feats, acc, strict=True):
        np.testing.assert_array_equal(f.x, rec.x)
        np.testing.assert_array_equal(f.C, rec.C)
        assert f.endpoints.shape == (rec.nsegments, 2, 2)
        assert rec.length >= exp.params.minlength
        # endpoints lie on the line
        n = np.array([np.cos(f.x[0]), np.sin(f.x[0])])
        np.testing.assert_allclose(f.endpoints @ n, f.x[1], atol=1e-9)
        for sid, e in zip(rec.segments, f.endpoints, strict=True):
            seg = segs[sid - 1]
            assert seg.line == rec.id
            np.testing.assert_array_equal(e, [seg.start, seg.stop])
