"""A user who supplies atrium.scn gets a working atrium experiment, like the others.

The copy of the datasets here lacks the atrium's laser scans. This test supplies a
synthetic ``atrium.scn`` — scans of a rectangular hall ray-cast from the odometry path of
the real ``atrium.cnt``, in the toolbox's format — next to the real setup and encoder
files, in a data folder found through the same lookup as the real one (``NAVBOOK_DATA``),
and runs the whole pipeline on it: dataset loading and verification (the real file is
known by its git blob id only: the stand-in is refused against it, and verified once its
own blob id is recorded, as for a mirror's file), the master sensor's temporal
downsampling by 5, line extraction and SLAM, in the library and as ``navbook slam atrium``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from navbook import datasets
from navbook.cli import main
from navbook.io import iter_steps
from navbook.robots import DiffDriveRobot
from navbook.slam import run_slam

pytestmark = [pytest.mark.data,
              pytest.mark.filterwarnings("error::navbook.datasets.DatasetNoteWarning")]

# the hall: x in [-6, 30], y in [-20, 8] (walls as (normal angle, distance) lines)
WALLS = [(0.0, 30.0), (np.pi, 6.0), (np.pi / 2, 8.0), (-np.pi / 2, 20.0)]


def _scan(pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Cartesian points (sensor = robot frame) of a 181-ray scan of the hall from pose."""
    phi = np.radians(np.arange(-90, 91))
    world = pose[2] + phi
    d = np.stack([np.cos(world), np.sin(world)], axis=1)
    ranges = np.full(phi.size, np.inf)
    for a, r in WALLS:
        n = np.array([np.cos(a), np.sin(a)])
        denom = d @ n
        t = (r - pose[:2] @ n) / np.where(np.abs(denom) < 1e-12, np.nan, denom)
        ranges = np.where((t > 0) & (t < ranges), t, ranges)
    ranges = ranges + rng.normal(scale=0.01, size=phi.size)
    return np.stack([ranges * np.cos(phi), ranges * np.sin(phi)], axis=1)


@pytest.fixture(scope="module")
def atrium_root(data_dir, tmp_path_factory):
    src = data_dir / "atrium"
    root = tmp_path_factory.mktemp("cas")
    folder = root / "atrium"
    folder.mkdir()
    for name in ("atriumsetup.m", "atrium.cnt"):
        (folder / name).symlink_to(src / name)
    enc = np.loadtxt(src / "atrium.cnt", usecols=(1, 2, 3))
    robot = DiffDriveRobot("Scout", rl=0.10, rr=0.10, b=0.50)
    _, _, path = robot.predict(enc[:, 1:3], 1e-5, 1e-5)
    rng = np.random.default_rng(7)
    lines = []
    for i in range(3, 1500, 2):           # a scan between every other pair of encoder lines
        t = 0.5 * (enc[i, 0] + enc[i + 1, 0])
        pts = _scan(path.x[i], rng)
        vals = " ".join(f"{v:.6f}" for v in pts.ravel())
        lines.append(f"S {t:.0f} {len(pts)} {vals}")
    (folder / "atrium.scn").write_text("\n".join(lines) + "\n")
    return root, enc[:, 0], path.x


@pytest.fixture
def supplied(atrium_root, monkeypatch, record_blob_id):
    """The stand-in in the data folder the lookup finds, its blob id recorded."""
    root = atrium_root[0]
    monkeypatch.setenv("NAVBOOK_DATA", str(root))
    record_blob_id("atrium/atrium.scn", root / "atrium" / "atrium.scn")
    return atrium_root


def test_stand_in_is_refused_against_the_pinned_blob_id(atrium_root, monkeypatch):
    root = atrium_root[0]
    monkeypatch.setenv("NAVBOOK_DATA", str(root))
    with pytest.raises(datasets.DatasetChecksumError,
                       match="atrium.scn: git blob id is .*, expected be58caae"):
        datasets.load("atrium")


def test_supplied_scan_file_is_found_and_verified(supplied):
    root = supplied[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp = datasets.load("atrium")
    assert caught == [] and exp.notes == []
    assert exp.sensors[2].datafile == root / "atrium" / "atrium.scn"
    assert exp.sensors[2].tdownsample == 5
    st = {f.rel: f for f in datasets.file_status()}
    assert st["atrium/atrium.scn"].state == "verified"
    assert st["atrium/atrium.scn"].path == root / "atrium" / "atrium.scn"


def test_master_downsampling_reads_every_fifth_scan(supplied):
    atrium_root, _, _ = supplied
    exp = datasets.load("atrium")
    steps = list(iter_steps(exp, steps=6))
    scan_times = np.loadtxt(atrium_root / "atrium" / "atrium.scn", usecols=1)
    # the master skips n-1 raw lines before each line it reads, also before the first
    np.testing.assert_array_equal([s.time for s in steps], scan_times[4::5][:6])


def test_slam_on_supplied_atrium_maps_the_walls(supplied):
    _, enc_times, truth = supplied
    exp = datasets.load("atrium")
    res = run_slam(exp, steps=120)
    assert res.n_steps == 120
    assert res.n_pairings > 100
    # every map line is one of the hall's four walls (alpha, r), seen from the origin
    for e in res.map:
        a, r = e.x
        if r < 0:
            a, r = a + np.pi, -r
        a = np.mod(a, 2 * np.pi)
        err = min(abs(np.angle(np.exp(1j * (a - wa)))) + abs(r - wr) / 10 for wa, wr in WALLS)
        assert err < 0.1, (e.id, e.x)
    # the scans were simulated from the odometry path, so SLAM must stay on it
    last = res.history[-1]
    i = int(np.searchsorted(enc_times, last.time))
    assert np.linalg.norm(res.map.x[:2] - truth[i, :2]) < 0.1


def test_navbook_slam_atrium_runs_like_the_others(supplied, tmp_path, capsys):
    """``navbook slam atrium`` (the command the README and chapter 7 use) on the stand-in."""
    hist = tmp_path / "h.csv"
    assert main(["slam", "atrium", "--steps", "60", "--quiet", "--history", str(hist)]) == 0
    rows = np.loadtxt(hist, delimiter=",", skiprows=1, ndmin=2)
    assert rows.shape[0] == 60
    assert capsys.readouterr().err == ""  # no note: the file was verified
