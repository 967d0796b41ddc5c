"""Issue 13, item 11: long runs keep per-step summaries and merged line segments."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from navbook.features import _to_world
from navbook.slam import merge_segments, run_slam


# ------------------------------------------------------------------ merge_segments
def _seg(*pts):
    return np.array(pts, dtype=float).reshape(-1, 2, 2)


def test_merge_segments_joins_overlaps_and_keeps_gaps():
    # the line y = 1 (alpha = pi/2, r = 1): direction (-1, 0), positions -x
    a = np.pi / 2
    segs = _seg([[0, 1], [2, 1]], [[1.5, 1], [3, 1]],          # overlap -> [0, 3]
                [[5, 1], [4, 1]],                              # reversed, disjoint
                [[0.5, 1], [1, 1]],                            # inside the first
                [[3, 1], [3.5, 1]])                            # touches [0, 3]
    got = merge_segments(segs, a)
    assert got.shape == (2, 2, 2)
    spans = sorted(sorted(s[:, 0].tolist()) for s in got)
    assert spans == [[0.0, 3.5], [4.0, 5.0]]
    u = np.array([-np.sin(a), np.cos(a)])
    t = got @ u
    assert (t[:, 0] <= t[:, 1]).all() and (t[:-1, 1] < t[1:, 0]).all()  # along the line


def test_merge_segments_keeps_the_observed_endpoints():
    segs = _seg([[0, 0.01], [2, 0.0]], [[1, -0.02], [4, 0.03]])    # near the line y = 0
    got = merge_segments(segs, np.pi / 2)
    assert got.shape == (1, 2, 2)
    ends = {tuple(p) for p in got[0].tolist()}
    assert ends == {(0.0, 0.01), (4.0, 0.03)}
    one = _seg([[1, 2], [3, 4]])
    np.testing.assert_array_equal(merge_segments(one, 0.3), one)
    assert merge_segments(np.zeros((0, 2, 2)), 0.0).shape == (0, 2, 2)


@pytest.mark.parametrize("seed", range(3))
def test_merge_segments_preserves_the_covered_set(seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi)
    u, nrm = np.array([-np.sin(a), np.cos(a)]), np.array([np.cos(a), np.sin(a)])
    lo = rng.uniform(-10, 10, 40)
    hi = lo + rng.uniform(0, 2, 40)
    segs = np.stack([lo[:, None] * u + 3 * nrm, hi[:, None] * u + 3 * nrm], axis=1)
    got = merge_segments(segs, a)
    grid = np.linspace(-11, 13, 5001)
    covered = ((grid[:, None] >= lo) & (grid[:, None] <= hi)).any(axis=1)
    t = got @ u
    covered2 = ((grid[:, None] >= t[:, 0]) & (grid[:, None] <= t[:, 1])).any(axis=1)
    np.testing.assert_array_equal(covered, covered2)


# ---------------------------------------------------------------- keep = "summary"
@pytest.fixture(scope="module")
def lines_runs(data_dir):
    seen = []
    summ = run_slam("sjursflat-lines", on_step=lambda r, m: seen.append(r))
    full = run_slam("sjursflat-lines", keep="full")
    return summ, full, seen


@pytest.mark.data
def test_summary_history_keeps_what_the_book_uses(lines_runs):
    summ, full, _ = lines_runs
    assert summ.n_steps == full.n_steps == 283
    np.testing.assert_array_equal(summ.history_array(), full.history_array())
    assert summ.n_pairings == full.n_pairings
    for s, f in zip(summ.history, full.history, strict=True):
        assert s.is_summary and not f.is_summary
        assert s.observations is None and s.matching.distances is None
        assert s.matching.candidates is None
        assert (s.k, s.time, s.n_readings, s.n_obs, s.n_matched, s.n_new) == \
               (f.k, f.time, f.n_readings, f.n_obs, f.n_matched, f.n_new)
        assert s.pairings == f.pairings and s.new_ids == f.new_ids
        assert s.matching.ambiguous == f.matching.ambiguous
        assert s.matching.new == f.matching.new and s.matching.gates == f.matching.gates
        for a, b in zip(s.predicted + s.updated, f.predicted + f.updated, strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(summ.map.C, full.map.C)
    # the identity chapter 5 prints: every observation is paired, new or ambiguous
    assert sum(s.n_obs for s in summ.history) == summ.n_pairings + sum(
        s.n_new for s in summ.history) + sum(len(s.matching.ambiguous) for s in summ.history)


@pytest.mark.data
def test_on_step_sees_the_full_detail(lines_runs):
    summ, full, seen = lines_runs
    assert len(seen) == summ.n_steps
    assert all(not r.is_summary for r in seen)
    np.testing.assert_array_equal(seen[-1].matching.distances,
                                  full.history[-1].matching.distances)
    assert seen[-1].summary().n_obs == seen[-1].n_obs


@pytest.mark.data
def test_summary_history_does_not_grow_with_the_map(lines_runs):
    summ, full, _ = lines_runs

    def size(h):
        return len(pickle.dumps(h))

    # full detail grows with the map (distance matrices, local maps) ...
    assert size(full.history[-40:]) > 1.3 * size(full.history[:40])
    assert size(full.history) > 2 * size(summ.history)
    # ... a summary does not (counts, pairings, the robot: ~500 bytes a step here)
    per_step = size(summ.history) / summ.n_steps
    assert per_step < 1000, per_step

    # the step's innovation (for NIS) is sized by its pairings (p rows), never by the map
    for r in summ.history:
        inn = r.innovation
        assert [pr.observation for pr in inn.pairings] == [pr.observation for pr in r.pairings]
        p = sum(inn.dims)
        assert inn.nu.shape == (p,) and inn.S.shape == (p, p)

    def without_innovation(h):
        return [dataclasses.replace(r, innovation=None) for r in h]

    assert (size(without_innovation(summ.history[-40:]))
            < 1.1 * size(without_innovation(summ.history[:40])))


def test_keep_must_be_summary_or_full():
    with pytest.raises(ValueError, match="keep"):
        run_slam("sjursflat-lines", keep="everything")


@pytest.mark.data
def test_line_segments_are_merged_not_appended(lines_runs):
    summ, full, _ = lines_runs
    # every segment the run observed, in the world frame of the updated robot
    observed: dict[int, list] = {}
    for r in full.history:
        x_r = r.updated[0]
        for p in r.pairings:
            o = r.observations[p.observation]
            observed.setdefault(p.feature_id, []).append(_to_world(o.endpoints, x_r))
        for i, fid in zip(r.matching.new, r.new_ids, strict=True):
            observed.setdefault(fid, []).append(_to_world(r.observations[i].endpoints, x_r))
    n_observed = sum(len(np.concatenate(v)) for v in observed.values())
    n_kept = 0
    for e in summ.map:
        segs = e.extras["endpoints"]
        n_kept += len(segs)
        u = np.array([-np.sin(e.x[0]), np.cos(e.x[0])])
        t = np.sort(segs @ u, axis=1)
        t = t[np.argsort(t[:, 0])]
        # disjoint along the line they were merged on; the final line differs a little
        assert (t[1:, 0] > t[:-1, 1] - 0.05).all(), (e.id, t)
        allp = np.concatenate(observed[e.id]).reshape(-1, 2) @ u
        # the kept segments span what was observed (projected on the final line)
        assert abs(t.min() - allp.min()) < 0.05 and abs(t.max() - allp.max()) < 0.05
    assert n_kept < n_observed / 3, (n_kept, n_observed)


def test_the_long_run_benchmark_data_is_a_sane_slam_run(tmp_path):
    # benchmarks/bench_slam.py writes a 10 000-step synthetic run; a short one here
    from benchmarks.bench_slam import write_long_run
    from navbook.io import read_setup
    from navbook.slam import check_map_covariance

    write_long_run(str(tmp_path), steps=200, n_beacons=200, laps=3 * 200 / 10_000)
    res = run_slam(read_setup(tmp_path / "long.toml"), check=True)
    assert res.n_steps == 200
    assert res.n_pairings > 3 * 200 and len(res.map) < 40
    assert all(s.is_summary for s in res.history)
    check_map_covariance(res.map)
