"""navbook.datasets: names, locations, SHA-256 verification, missing files, atrium.scn."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import pytest

from navbook import datasets
from navbook.io import Experiment, iter_steps


def test_names():
    assert datasets.names() == ["atrium", "bakery1", "bakery3", "sjursflat-beacons",
                                "sjursflat-lines", "testdata"]
    with pytest.raises(datasets.DatasetNotFoundError, match="known: atrium, bakery1"):
        datasets.load("kitchen")


def test_checksum_file_is_the_toolbox_list():
    sums = datasets.checksums()
    assert len(sums) == 21
    assert sums["sjursflat/sjursflat.scn"] == sums["sjursflat/sjursflat.bcn"]  # identical copy
    assert "atrium/atrium.scn" not in sums
    assert all(len(v) == 64 for v in sums.values())


@pytest.mark.data
def test_checksums_match_the_shared_copy(data_dir):
    text = (data_dir / "SHA256SUMS").read_text()
    assert datasets.CHECKSUM_FILE.read_text() == text


@pytest.mark.data
@pytest.mark.parametrize("name", ["bakery1", "bakery3", "sjursflat-beacons", "sjursflat-lines",
                                  "testdata"])
def test_load_verifies_every_file(data_dir, name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a verified dataset gives no note
        exp = datasets.load(name, root=data_dir)
    assert isinstance(exp, Experiment) and exp.name == name and exp.notes == []
    ds = datasets.DATASETS[name]
    assert {s.datafile.name for s in exp.sensors.values()} == set(ds.files)


@pytest.mark.data
def test_data_root_from_environment(data_dir, monkeypatch):
    monkeypatch.setenv("NAVBOOK_DATA", str(data_dir))
    assert datasets.data_root() == data_dir
    assert datasets.load("testdata").sensors[1].datafile.parent == data_dir / "testdata"


def test_no_data_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("NAVBOOK_DATA", str(tmp_path / "nowhere"))
    monkeypatch.setattr(datasets, "_REPO", tmp_path / "repo")
    with pytest.raises(datasets.DatasetNotFoundError) as e:
        datasets.load("bakery1")
    msg = str(e.value)
    assert "nowhere (NAVBOOK_DATA)" in msg and "MichaelBeechan/SLAM-for-Matlab" in msg


@pytest.mark.data
def test_missing_atrium_scan_says_which_where_and_how(data_dir):
    if (data_dir / "atrium" / "atrium.scn").exists():
        pytest.skip("this copy has atrium.scn")
    with pytest.raises(datasets.DatasetNotFoundError) as e:
        datasets.load("atrium", root=data_dir)
    msg = str(e.value)
    assert "atrium.scn" in msg
    assert str(data_dir / "atrium" / "atrium.scn") in msg
    assert "NAVBOOK_DATA" in msg and "data/cas/" in msg and "SLAM-for-Matlab" in msg


def _copy_dataset(src: Path, dst: Path, folder: str) -> Path:
    (dst / folder).mkdir(parents=True)
    for f in (src / folder).iterdir():
        if f.suffix != ".tif":
            (dst / folder / f.name).symlink_to(f)
    return dst / folder


@pytest.mark.data
def test_user_supplied_atrium_scan_is_accepted_with_a_note(data_dir, tmp_path):
    folder = _copy_dataset(data_dir, tmp_path, "atrium")
    if not (folder / "atrium.scn").exists():
        # a synthetic scan file: one scan every 3 encoder lines, 4 points each
        enc_t = [float(line.split()[1]) for line in (folder / "atrium.cnt").read_text().split(
            "\n") if line.strip()]
        lines = [f"S {t:.0f} 4 1 1 2 2 3 3 4 4" for t in enc_t[1:-5:3]]
        (folder / "atrium.scn").write_text("\n".join(lines) + "\n")
    with pytest.warns(datasets.DatasetNoteWarning, match="atrium.scn: accepted without"):
        exp = datasets.load("atrium", root=tmp_path)
    assert any("atrium.scn" in n for n in exp.notes)
    assert exp.sensors[2].tdownsample == 5
    steps = list(iter_steps(exp, steps=10))
    assert len(steps) == 10
    assert all(s.count(1) >= 2 for s in steps[1:])  # odometry between scans


@pytest.mark.data
def test_modified_file_is_refused(data_dir, tmp_path):
    folder = _copy_dataset(data_dir, tmp_path, "testdata")
    (folder / "testdata.enc").unlink()
    (folder / "testdata.enc").write_bytes((data_dir / "testdata" / "testdata.enc").read_bytes()
                                          + b"\nENC 21 0 0")
    with pytest.raises(datasets.DatasetChecksumError) as e:
        datasets.load("testdata", root=tmp_path)
    assert "testdata.enc" in str(e.value) and "expected" in str(e.value)
    assert datasets.load("testdata", root=tmp_path, verify=False).name == "testdata"
    st = {s.dataset.name: s for s in datasets.status(tmp_path, count=False)}
    assert st["testdata"].bad == ["testdata.enc"]
    assert st["bakery1"].missing == ["bakery1setup.m", "bakery1.cnt", "bakery1.scn"]


@pytest.mark.data
def test_status_inventory(data_dir):
    st = {s.dataset.name: s for s in datasets.status(data_dir)}
    assert st["bakery1"].steps == 156 and st["bakery3"].steps == 72
    assert st["sjursflat-lines"].steps == 283  # the reference runs use 280 of them
    assert st["testdata"].steps == 4
    assert len(st["sjursflat-beacons"].verified) == 4
    if not (data_dir / "atrium" / "atrium.scn").exists():
        assert st["atrium"].missing == ["atrium.scn"] and st["atrium"].steps is None


def test_sha256_helper(tmp_path):
    p = tmp_path / "f"
    p.write_bytes(b"abc")
    assert datasets.sha256(p) == hashlib.sha256(b"abc").hexdigest()


@pytest.mark.data
def test_unreadable_dataset_file_is_an_input_error(data_dir, monkeypatch):
    """Review A9: an OSError while hashing a dataset file was a traceback."""
    real = datasets.sha256

    def denied(path):
        if Path(path).name == "bakery3.cnt":
            raise PermissionError(13, "Permission denied", str(path))
        return real(path)

    monkeypatch.setattr(datasets, "sha256", denied)
    with pytest.raises(datasets.DatasetNotFoundError) as e:
        datasets.load("bakery3", root=data_dir)
    assert str(e.value).endswith("bakery3.cnt: cannot be read (Permission denied)")
    st = {s.dataset.name: s for s in datasets.status(data_dir, count=False)}["bakery3"]
    assert "bakery3.cnt" in st.missing and "bakery3.cnt" not in st.present + st.bad
    assert st.error.endswith("bakery3.cnt: cannot be read (Permission denied)")
