"""navbook.datasets: names, lookup order, verification (SHA-256 and git blob ids), missing
files, atrium.scn."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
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
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(datasets, "_REPO", tmp_path / "repo")
    with pytest.raises(datasets.DatasetNotFoundError) as e:
        datasets.load("bakery1")
    msg = str(e.value)
    assert "nowhere (NAVBOOK_DATA)" in msg and "MichaelBeechan/SLAM-for-Matlab" in msg
    assert str(tmp_path / "xdg" / "navbook" / "cas") + " (the user data folder)" in msg
    assert "navbook datasets fetch" in msg and "--from DIR" in msg


def _checkout(folder: Path) -> Path:
    """A stand-in for a checkout of the repository: ``pyproject.toml`` beside the package."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pyproject.toml").write_text('[project]\nname = "navbook"\n')
    return folder


def test_lookup_order_ends_with_the_user_data_folder(tmp_path, monkeypatch):
    """NAVBOOK_DATA, then the repository's data/cas/, then the user data folder."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(datasets, "_REPO", _checkout(tmp_path / "repo"))
    env, repo, user = tmp_path / "env", tmp_path / "repo" / "data" / "cas", tmp_path / "xdg"
    user = user / "navbook" / "cas"
    monkeypatch.setenv("NAVBOOK_DATA", str(env))
    assert [p for p, _ in datasets.lookup_order()] == [env, repo, user]
    for p in (user, repo, env):
        p.mkdir(parents=True)
        assert datasets.data_root() == p  # the first existing one wins
    monkeypatch.delenv("NAVBOOK_DATA")
    assert datasets.data_root() == repo
    assert datasets.data_root(user) == user


def test_outside_a_checkout_only_navbook_data_and_the_user_data_folder(tmp_path, monkeypatch):
    """Installed from a wheel (no pyproject.toml beside the package, as in site-packages),
    the lookup is $NAVBOOK_DATA and the user data folder, never site-packages/data/cas."""
    site = tmp_path / "site-packages"
    (site / "data" / "cas").mkdir(parents=True)  # even if something made such a folder
    monkeypatch.setattr(datasets, "_REPO", site)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("NAVBOOK_DATA", str(tmp_path / "env"))
    user = tmp_path / "xdg" / "navbook" / "cas"
    assert datasets.checkout_data_folder() is None
    assert datasets.lookup_order() == [(tmp_path / "env", "NAVBOOK_DATA"),
                                       (user, "the user data folder")]
    monkeypatch.delenv("NAVBOOK_DATA")
    assert [p for p, _ in datasets.lookup_order()] == [user]
    with pytest.raises(datasets.DatasetNotFoundError, match="no dataset folder found"):
        datasets.data_root()


def test_the_hash_lists_are_package_data():
    """Read through importlib.resources from navbook/data/, so a wheel carries them."""
    from importlib import resources

    pkg = resources.files("navbook") / "data"
    assert datasets.CHECKSUM_FILE == pkg / "SHA256SUMS"
    assert datasets.BLOB_FILE == pkg / "GITBLOBSUMS"
    assert datasets.CHECKSUM_FILE.is_file() and datasets.BLOB_FILE.is_file()


def test_checksum_lists_cover_every_file_both_ways():
    """Every file has a git blob id; every file but atrium.scn has a SHA-256 as well."""
    sums, blobs = datasets.checksums(), datasets.blob_ids()
    assert set(blobs) == set(sums) | {"atrium/atrium.scn"}
    assert blobs["atrium/atrium.scn"] == "be58caaec0d60211ca053b8b0582e195cd6ae70a"
    assert blobs["sjursflat/sjursflat.scn"] == blobs["sjursflat/sjursflat.bcn"]
    assert all(len(v) == 40 and int(v, 16) >= 0 for v in blobs.values())
    assert datasets.known_files() == sorted(blobs)
    for ds in datasets.DATASETS.values():
        assert {f"{ds.folder}/{f}" for f in ds.all_files} <= set(blobs), ds.name


@pytest.mark.data
def test_recorded_blob_ids_are_those_of_the_shared_copy(data_dir):
    """The blob ids of navbook/data/GITBLOBSUMS are git's own (``git hash-object``) of the files
    whose SHA-256 navbook/data/SHA256SUMS records."""
    blobs = datasets.blob_ids()
    for rel, want in datasets.checksums().items():
        assert datasets.sha256(data_dir / rel) == want
        assert datasets.git_blob_sha1(data_dir / rel) == blobs[rel], rel
    git = shutil.which("git")
    if git:
        rel = "testdata/testdata.scn"
        out = subprocess.run([git, "hash-object", "--no-filters", str(data_dir / rel)],
                             capture_output=True, text=True, check=True).stdout.strip()
        assert out == blobs[rel]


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


def _standin_atrium_scan(folder: Path) -> Path:
    """A synthetic scan file: one scan every 3 encoder lines, 4 points each."""
    enc_t = [float(line.split()[1]) for line in (folder / "atrium.cnt").read_text().split(
        "\n") if line.strip()]
    lines = [f"S {t:.0f} 4 1 1 2 2 3 3 4 4" for t in enc_t[1:-5:3]]
    path = folder / "atrium.scn"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.data
def test_supplied_atrium_scan_is_checked_by_its_git_blob_id(data_dir, tmp_path,
                                                            record_blob_id):
    folder = _copy_dataset(data_dir, tmp_path, "atrium")
    scn = _standin_atrium_scan(folder)
    # the pinned toolbox's atrium.scn is known by its blob id only: a stand-in is refused
    with pytest.raises(datasets.DatasetChecksumError) as e:
        datasets.load("atrium", root=tmp_path)
    msg = str(e.value)
    assert str(scn) in msg and "be58caaec0d60211ca053b8b0582e195cd6ae70a" in msg
    assert "navbook/data/GITBLOBSUMS" in msg and datasets.git_blob_sha1(scn) in msg
    # recorded as a mirror's file, it is verified (no note) and read like the others
    record_blob_id("atrium/atrium.scn", scn)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        exp = datasets.load("atrium", root=tmp_path)
    assert exp.notes == [] and exp.sensors[2].tdownsample == 5
    steps = list(iter_steps(exp, steps=10))
    assert len(steps) == 10
    assert all(s.count(1) >= 2 for s in steps[1:])  # odometry between scans


@pytest.mark.data
def test_file_without_any_recorded_hash_is_accepted_with_a_note(data_dir, tmp_path,
                                                                 monkeypatch):
    folder = _copy_dataset(data_dir, tmp_path, "atrium")
    _standin_atrium_scan(folder)
    blobs = tmp_path / "GITBLOBSUMS"
    blobs.write_text("".join(ln for ln in datasets.BLOB_FILE.read_text().splitlines(True)
                             if "atrium.scn" not in ln))
    monkeypatch.setattr(datasets, "BLOB_FILE", blobs)
    with pytest.warns(datasets.DatasetNoteWarning, match="atrium.scn: accepted without"):
        exp = datasets.load("atrium", root=tmp_path)
    assert any("atrium.scn" in n for n in exp.notes)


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


def test_git_blob_helper(tmp_path):
    p = tmp_path / "f"
    p.write_bytes(b"")
    assert datasets.git_blob_sha1(p) == "e69de29bb2d1d6434b8b29ae775ad8c2e48c5391"  # git's
    p.write_bytes(b"hello world\n")  # `echo 'hello world' | git hash-object --stdin`
    assert datasets.git_blob_sha1(p) == "3b18e512dba79e4c8300dd08aeb37f8e728b8dad"
    assert datasets.git_blob_sha1(p) == hashlib.sha1(b"blob 12\0hello world\n").hexdigest()


def test_mismatch_names_the_list_that_differs(tmp_path):
    p = tmp_path / "f"
    p.write_bytes(b"abc")
    h, b = datasets.sha256(p), datasets.git_blob_sha1(p)
    assert datasets.mismatch(p, "x/f", sums={"x/f": h}, blobs={"x/f": b}) is None
    assert datasets.mismatch(p, "x/f", sums={}, blobs={"x/f": b}) is None
    bad = datasets.mismatch(p, "x/f", sums={"x/f": "0" * 64}, blobs={"x/f": b})
    assert bad == f"SHA-256 is {h}, expected {'0' * 64} (navbook/data/SHA256SUMS)"
    bad = datasets.mismatch(p, "x/f", sums={"x/f": h}, blobs={"x/f": "1" * 40})
    assert bad == f"git blob id is {b}, expected {'1' * 40} (navbook/data/GITBLOBSUMS)"
    with pytest.raises(KeyError):
        datasets.mismatch(p, "x/g", sums={"x/f": h}, blobs={})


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
