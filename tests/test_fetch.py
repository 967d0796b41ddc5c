"""``navbook datasets fetch`` (issue 18): download, verify, keep nothing unverified.

No network: each test that downloads starts its own HTTP server on 127.0.0.1, serving the
shared copy of the data (``NAVBOOK_DATA``) in the layout ``<folder>/<file>``, and stops it.
That copy lacks ``atrium.scn``; the server offers a stand-in whose git blob id the test
records for itself (a mirror's file), so that every file of the lists is fetched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from navbook import datasets, fetch
from navbook.cli import main

ROOT = Path(__file__).resolve().parent.parent
BAD = "bakery/bakery1.scn"          # the file a faulty server spoils
SUBSET = ["bakery1", "testdata"]    # experiments of the fault tests (7 files, 1.4 MB)
SUBSET_FILES = {"bakery/bakery1setup.m", "bakery/bakery1.cnt", BAD, "bakery/bakery1map.tif",
                "testdata/testdata.enc", "testdata/testdata.scn", "testdata/testdata.imu"}
HTML = b"<!DOCTYPE html>\n<html><head><title>Rate limit</title></head><body>Try later</body>"


@pytest.fixture(autouse=True)
def _isolated(tmp_path, monkeypatch):
    """No test writes into the real NAVBOOK_DATA or user data folder, or uses the real
    default URL (``data_dir``, session-scoped, has read NAVBOOK_DATA before)."""
    monkeypatch.delenv("NAVBOOK_DATA", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv(fetch.URL_ENV, "http://127.0.0.1:9/not-used/")


# ------------------------------------------------------------------ the loopback server


class _Handler(BaseHTTPRequestHandler):
    """Serves ``server.files`` (``rel -> Path``), spoiling those in ``server.faults``."""

    def do_GET(self):  # noqa: N802 (http.server's name)
        srv = self.server
        rel = unquote(urlsplit(self.path).path).lstrip("/")
        srv.requests.append(rel)
        fault = srv.faults.get(rel)
        if fault == "corrupt-once":
            del srv.faults[rel]
            fault = "corrupt"
        path = srv.files.get(rel)
        if fault == "404" or path is None:
            self.send_error(404, "File not found")
            return
        body = path.read_bytes()
        if fault == "html":  # a proxy's or a rate limiter's page, with status 200
            body = HTML
        elif fault == "corrupt":
            i = len(body) // 2
            body = body[:i] + bytes([body[i] ^ 0x01]) + body[i + 1:]
        self.send_response(200)
        self.send_header("Content-Type", "text/html" if fault == "html" else
                         "application/octet-stream")
        if fault != "truncated-nolength":
            self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if fault in ("truncated", "truncated-nolength"):
            body = body[: len(body) // 2]  # then the connection closes (HTTP/1.0)
        self.wfile.write(body)

    def log_message(self, *args):  # quiet
        pass


@contextlib.contextmanager
def serve(files: dict[str, Path], faults: dict[str, str] | None = None):
    """An HTTP server on 127.0.0.1 for the duration of the block: ``(server, base_url)``."""
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.files, srv.faults, srv.requests = files, dict(faults or {}), []
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    try:
        yield srv, f"http://127.0.0.1:{srv.server_port}/"
    finally:
        srv.shutdown()
        srv.server_close()
        thread.join()


@contextlib.contextmanager
def closed_port():
    """A loopback port where nothing listens (bound, so nobody else takes it)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    try:
        yield s.getsockname()[1]
    finally:
        s.close()


@pytest.fixture
def mirror(data_dir, tmp_path, record_blob_id) -> dict[str, Path]:
    """Every recorded file: the shared copy's, and a stand-in atrium.scn (blob recorded)."""
    files = {rel: data_dir / rel for rel in datasets.known_files()
             if (data_dir / rel).is_file()}
    if "atrium/atrium.scn" not in files:
        scn = tmp_path / "standin" / "atrium" / "atrium.scn"
        scn.parent.mkdir(parents=True)
        scn.write_text("S 100 2 1.0 0.0 2.0 0.5\nS 200 2 1.1 0.0 2.1 0.5\n")
        record_blob_id("atrium/atrium.scn", scn)
        files["atrium/atrium.scn"] = scn
    assert set(files) == set(datasets.known_files())
    return files


def _tree(folder: Path) -> set[str]:
    """Every file under ``folder`` (hidden ones included), relative, with ``/``."""
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def _run(argv, capsys) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


# ----------------------------------------------------------------------------- checks


@pytest.mark.data
def test_fetch_gets_every_file_and_a_second_fetch_downloads_nothing(mirror, tmp_path,
                                                                    capsys, monkeypatch):
    dest = tmp_path / "cas"
    with serve(mirror) as (srv, url):
        rc, out, _ = _run(["datasets", "fetch", "--from", url, "--to", str(dest)], capsys)
        assert rc == 0, out
        assert sorted(srv.requests) == sorted(mirror)
        assert _tree(dest) == set(mirror)  # and nothing else: no temporary files
        for rel, src in mirror.items():
            assert (dest / rel).read_bytes() == src.read_bytes(), rel
        assert f"{len(mirror)} fetched, 0 already present" in out

        # `navbook datasets`, pointed at the destination: every file verified, found there
        for argv, env in ((["datasets", "--root", str(dest), "--no-steps"], None),
                          (["datasets", "--no-steps"], str(dest))):
            if env:
                monkeypatch.setenv("NAVBOOK_DATA", env)
            rc, out, _ = _run(argv, capsys)
            assert rc == 0
            rows = [ln.split() for ln in out.splitlines() if ln.split()[:1]
                    and ln.split()[0] in mirror]
            assert {r[0] for r in rows} == set(mirror)
            assert all(r[1] == "verified" and r[2] == str(dest / r[0]) for r in rows), rows
            assert f"{len(mirror)} files: {len(mirror)} verified, 0 missing" in out

        n = len(srv.requests)
        rc, out, _ = _run(["datasets", "fetch", "--from", url, "--to", str(dest)], capsys)
        assert rc == 0 and len(srv.requests) == n  # nothing downloaded
        assert f"0 fetched, {len(mirror)} already present" in out


@pytest.mark.data
@pytest.mark.parametrize("fault", ["corrupt", "truncated", "truncated-nolength", "404", "html"])
def test_a_bad_file_is_rejected_the_others_kept(mirror, tmp_path, capsys, fault):
    dest = tmp_path / "cas"
    want = datasets.checksums()[BAD]
    argv = ["datasets", "fetch", *SUBSET, "--to", str(dest), "--retries", "0", "--from"]
    with serve(mirror, {BAD: fault}) as (_, url):
        rc, out, err = _run([*argv, url], capsys)
    assert rc == 2
    msg = err.strip()
    assert msg.startswith("navbook: error: 1 of 7 files could not be fetched") and "\n" not in msg
    assert f"{BAD} from {url}{BAD}: " in msg
    assert f"expected {want}" in msg or f"expected SHA-256 {want}" in msg
    assert {"404": "HTTP 404", "html": "an HTML page", "truncated": "cut short",
            "truncated-nolength": "got 525843 bytes", "corrupt": "got 1051687 bytes"}[fault] in msg
    assert f"FAILED   {BAD}" in out
    assert _tree(dest) == SUBSET_FILES - {BAD}  # the others kept, nothing unverified
    for rel in SUBSET_FILES - {BAD}:
        assert datasets.mismatch(dest / rel, rel) is None

    with serve(mirror) as (srv, url):        # a rerun against a good server completes
        rc, out, _ = _run([*argv, url], capsys)
    assert rc == 0 and srv.requests == [BAD]
    assert "1 fetched, 6 already present" in out
    assert _tree(dest) == SUBSET_FILES


@pytest.mark.data
def test_from_dir_rejects_an_altered_copy(data_dir, tmp_path, capsys):
    src, dest = tmp_path / "src", tmp_path / "cas"
    for rel in SUBSET_FILES:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).symlink_to(data_dir / rel)
    altered = "bakery/bakery1.cnt"
    (src / altered).unlink()
    text = (data_dir / altered).read_bytes()
    (src / altered).write_bytes(text.replace(b"1", b"2", 1))
    argv = ["datasets", "fetch", *SUBSET, "--from", str(src), "--to", str(dest)]
    rc, out, err = _run([*argv, "--retries", "0"], capsys)
    assert rc == 2
    want = datasets.checksums()[altered]
    got = datasets.sha256(src / altered)
    assert f"{altered} from {src / altered}: SHA-256 is {got}, expected {want}" in err
    assert _tree(dest) == SUBSET_FILES - {altered}

    (src / altered).unlink()
    (src / altered).symlink_to(data_dir / altered)
    rc, out, _ = _run(argv, capsys)
    assert rc == 0 and "1 fetched, 6 already present" in out
    assert _tree(dest) == SUBSET_FILES


@pytest.mark.data
def test_a_modified_file_in_place_is_replaced_by_a_verified_one(data_dir, tmp_path):
    dest = tmp_path / "cas"
    (dest / "testdata").mkdir(parents=True)
    (dest / "testdata" / "testdata.enc").write_text("ENC 1 0 0\n")
    report = fetch.fetch(["testdata"], source=data_dir, dest=dest)
    assert report.replaced == ["testdata/testdata.enc"]
    assert sorted(report.fetched) == sorted(f"testdata/testdata.{e}" for e in
                                            ("enc", "scn", "imu"))
    assert datasets.load("testdata", root=dest).name == "testdata"  # verifies every file


@pytest.mark.data
def test_a_failed_transfer_is_retried(mirror, tmp_path):
    lines = []
    with serve(mirror, {"testdata/testdata.enc": "corrupt-once"}) as (srv, url):
        report = fetch.fetch(["testdata"], source=url, dest=tmp_path / "cas", retries=1,
                             log=lines.append)
    assert srv.requests.count("testdata/testdata.enc") == 2
    assert len(report.fetched) == 3 and not report.failed
    with serve(mirror, {"testdata/testdata.enc": "404"}) as (srv, url):  # a 404 is final
        with pytest.raises(fetch.DatasetFetchError, match="HTTP 404"):
            fetch.fetch(["testdata/testdata.enc"], source=url, dest=tmp_path / "c2", retries=3)
    assert srv.requests == ["testdata/testdata.enc"]


def test_a_git_lfs_pointer_is_never_kept(tmp_path, record_blob_id):
    """A raw URL serves a pointer for a file kept in Git LFS: refused even when a list
    records the pointer's own hash."""
    src = tmp_path / "src" / "atrium" / "atrium.scn"
    src.parent.mkdir(parents=True)
    src.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:4d7a\n"
                   "size 4500000\n")
    record_blob_id("atrium/atrium.scn", src)
    with pytest.raises(fetch.DatasetFetchError, match="a Git LFS pointer, not the file"):
        fetch.fetch(["atrium/atrium.scn"], source=tmp_path / "src", dest=tmp_path / "cas")
    assert not (tmp_path / "cas").exists()


def test_unreachable_source_says_what_failed_and_the_two_ways_out(tmp_path, capsys,
                                                                   monkeypatch):
    dest = tmp_path / "new" / "cas"
    with closed_port() as port:
        monkeypatch.setenv(fetch.URL_ENV, f"http://127.0.0.1:{port}/data/")
        rc, out, err = _run(["datasets", "fetch", "--to", str(dest)], capsys)
    assert rc == 2
    msg = err.strip()
    assert "\n" not in msg
    assert msg.startswith(f"navbook: error: cannot reach http://127.0.0.1:{port}/data/ "
                          "(Connection refused; while fetching ")
    assert "'navbook datasets fetch --from DIR'" in msg and "set NAVBOOK_DATA" in msg
    assert not (tmp_path / "new").exists()  # no empty folders left behind


def test_bad_arguments_are_one_line_errors(tmp_path, capsys):
    rc, _, err = _run(["datasets", "fetch", "kitchen", "--from", str(tmp_path)], capsys)
    assert rc == 2 and "unknown experiment 'kitchen'" in err
    rc, _, err = _run(["datasets", "fetch", "--from", str(tmp_path / "nowhere")], capsys)
    assert rc == 2 and "nowhere: not a folder" in err
    rc, _, err = _run(["datasets", "fetch", "--from", "ftp://example.org/x"], capsys)
    assert rc == 2 and "only http://, https:// and file://" in err
    assert not (tmp_path / "xdg").exists()


@pytest.mark.data
def test_a_destination_that_cannot_be_written_is_a_one_line_error(data_dir, tmp_path,
                                                                   capsys):
    (tmp_path / "cas").mkdir()
    (tmp_path / "cas" / "testdata").write_text("a file where a folder should be")
    rc, _, err = _run(["datasets", "fetch", "testdata", "--from", str(data_dir),
                       "--to", str(tmp_path / "cas")], capsys)
    assert rc == 2
    assert err.startswith(f"navbook: error: cannot write {tmp_path / 'cas' / 'testdata'}")
    assert "--to DIR" in err and err.count("\n") == 1


def test_default_source_and_destination(tmp_path, monkeypatch):
    monkeypatch.delenv(fetch.URL_ENV)
    assert fetch.default_source() == fetch.DEFAULT_URL == (
        "https://raw.githubusercontent.com/MichaelBeechan/SLAM-for-Matlab/"
        "4269e66f20933137e8a222d3d01179ee1e5b3127/toolbox/data/")
    monkeypatch.setenv(fetch.URL_ENV, "http://mirror.example/cas/")
    assert fetch.default_source() == "http://mirror.example/cas/"
    monkeypatch.setattr(datasets, "_REPO", tmp_path / "repo")
    (tmp_path / "repo").mkdir()
    (tmp_path / "repo" / "pyproject.toml").write_text("")  # a checkout of the repository
    monkeypatch.setenv("NAVBOOK_DATA", str(tmp_path / "env"))
    assert fetch.default_destination() == (tmp_path / "env", "NAVBOOK_DATA")
    monkeypatch.delenv("NAVBOOK_DATA")
    user = tmp_path / "xdg" / "navbook" / "cas"
    assert fetch.default_destination() == (user, "the user data folder")
    (tmp_path / "repo" / "data" / "cas").mkdir(parents=True)  # the lookup would find it first
    assert fetch.default_destination()[0] == tmp_path / "repo" / "data" / "cas"


@pytest.mark.data
def test_fetched_into_the_user_data_folder_the_lookup_finds_it(data_dir, tmp_path,
                                                               monkeypatch):
    monkeypatch.setattr(datasets, "_REPO", tmp_path / "repo")
    report = fetch.fetch(["testdata"], source=f"file://{data_dir}")
    user = tmp_path / "xdg" / "navbook" / "cas"
    assert report.destination == user and len(report.fetched) == 3
    assert datasets.data_root() == user
    exp = datasets.load("testdata")
    assert exp.sensors[1].datafile == user / "testdata" / "testdata.enc"


# ----------------------------------------------- make book / make test on a fresh clone

_VENV = Path(sys.prefix)
_MAKE_VARS = ("MAKEFLAGS", "MAKELEVEL", "MFLAGS")  # when the suite itself runs under make


@pytest.mark.skipif(shutil.which("make") is None or not (_VENV / "bin" / "navbook").exists(),
                    reason="needs make and the navbook command in this environment")
@pytest.mark.parametrize("target", ["book", "test"])  # the README's two commands
def test_fresh_clone_without_data_stops_early_with_the_message(tmp_path, target):
    """A clone without data/cas/, no NAVBOOK_DATA, the default URL unreachable: the target
    stops at the fetch step, before building anything (only the Makefile is copied: the
    targets' other prerequisites are marked up to date with ``-o``)."""
    clone = tmp_path / "clone"
    clone.mkdir()
    shutil.copy(ROOT / "Makefile", clone / "Makefile")
    env = {k: v for k, v in os.environ.items() if k not in ("NAVBOOK_DATA", *_MAKE_VARS)}
    env.update(HOME=str(tmp_path / "home"), XDG_DATA_HOME=str(tmp_path / "xdg"))
    with closed_port() as port:
        env[fetch.URL_ENV] = f"http://127.0.0.1:{port}/"
        r = subprocess.run(
            ["make", "--no-print-directory", f"VENV={_VENV}", "-o", f"{_VENV}/.installed",
             "-o", "node_modules/.navbook-installed", target],
            cwd=clone, env=env, capture_output=True, text=True, timeout=120)
    out = r.stdout + r.stderr
    assert r.returncode != 0, out
    assert f"navbook: error: cannot reach http://127.0.0.1:{port}/ (Connection refused" in out
    assert "--from DIR" in out and "NAVBOOK_DATA" in out
    assert "make: stopped: the CAS datasets are not here and could not be fetched" in out
    assert "Traceback" not in out
    for later in ("jupyter-book build", "-m pytest", "ruff check", "rm -rf _build"):  # not run
        assert later not in out, out
    assert _tree(clone) == {"Makefile"} and not (tmp_path / "xdg" / "navbook").exists()


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_with_navbook_data_set_make_never_downloads(tmp_path):
    clone = tmp_path / "clone"
    clone.mkdir()
    shutil.copy(ROOT / "Makefile", clone / "Makefile")
    env = {k: v for k, v in os.environ.items() if k not in _MAKE_VARS}
    env.update(NAVBOOK_DATA=str(tmp_path / "somewhere"), XDG_DATA_HOME=str(tmp_path / "xdg"))
    r = subprocess.run(["make", "--no-print-directory", f"VENV={_VENV}",
                        "-o", f"{_VENV}/.installed", "data"],
                       cwd=clone, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout + r.stderr == ""


# ------------------------------------------------- the offline path (issue 27, item 3)


def _copy_without(data_dir: Path, folder: Path, *, without: set[str]) -> Path:
    """A local copy of every recorded file of ``data_dir`` except ``without``."""
    for rel in datasets.known_files():
        if rel in without or not (data_dir / rel).is_file():
            continue
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(data_dir / rel, folder / rel)
    return folder


@pytest.mark.data
def test_from_an_incomplete_copy_keeps_the_rest_and_exits_partial(data_dir, tmp_path, capsys):
    """A copy without atrium.scn: 21 files verified and kept, exit 3, the absent file named
    with what it is needed for, the counts right; the book's files are then complete."""
    src = _copy_without(data_dir, tmp_path / "src", without={"atrium/atrium.scn"})
    dest = tmp_path / "cas"
    n = len(datasets.known_files())
    rc, out, err = _run(["datasets", "fetch", "--from", str(src), "--to", str(dest)], capsys)
    assert rc == fetch.EXIT_PARTIAL == 3
    assert f"fetching {n} files from {src}" in out
    assert "absent   atrium/atrium.scn" in out
    msg = err.strip()
    assert "\n" not in msg and msg.startswith("navbook: partial: ")
    assert f"verified in {dest}: {n - 1} of {n} files; 1 file is not in the source: " in msg
    assert "atrium/atrium.scn, not in" in msg
    assert "atrium's laser scans: needed for atrium SLAM" in msg
    assert "'navbook datasets fetch atrium'" in msg and "files are in" not in msg
    assert _tree(dest) == set(datasets.known_files()) - {"atrium/atrium.scn"}
    rc, out, err = _run(["datasets", "fetch", "--book", "--from", str(src), "--to", str(dest)],
                        capsys)
    assert rc == 0 and err == ""
    assert f"0 fetched, {n - 1} already present: all {n - 1} files are verified" in out


@pytest.mark.data
def test_a_copy_lacking_a_file_the_book_needs_says_so(data_dir, tmp_path):
    src = _copy_without(data_dir, tmp_path / "src", without={"bakery/bakery1map.tif"})
    with pytest.raises(fetch.DatasetFetchIncomplete) as e:
        fetch.fetch(["bakery1"], source=src, dest=tmp_path / "cas")
    msg = str(e.value)
    assert "verified in" in msg and ": 3 of 4 files; 1 file is not in the source" in msg
    assert "the original's final map of bakery1: drawn in the book's datasets chapter" in msg
    assert "'make book' needs every file but atrium/atrium.scn" in msg
    assert e.value.report.absent == ["bakery/bakery1map.tif"]


def test_an_experiment_brings_its_map_image_and_every_file_says_what_it_is_for():
    assert fetch.files_for(["bakery1"]) == ["bakery/bakery1setup.m", "bakery/bakery1.cnt",
                                            "bakery/bakery1.scn", "bakery/bakery1map.tif"]
    assert "atrium/atriummap.tif" in fetch.files_for(["atrium"])
    assert set(fetch.book_files()) == set(datasets.known_files()) - {"atrium/atrium.scn"}
    assert fetch.needed_for("atrium/atrium.scn") == "atrium's laser scans: needed for atrium SLAM"
    assert fetch.needed_for("sjursflat/sjursflat.bcn") == (
        "sjursflat-beacons's beacon observations: needed for sjursflat-beacons SLAM")
    for rel in datasets.known_files():
        assert fetch.needed_for(rel) != "no experiment", rel


def test_nothing_to_fetch_when_files_are_expected_is_an_error(tmp_path, monkeypatch, capsys):
    """An installation without the hash lists must not report 'all 0 verified'."""
    monkeypatch.setattr(datasets, "CHECKSUM_FILE", tmp_path / "none1")
    monkeypatch.setattr(datasets, "BLOB_FILE", tmp_path / "none2")
    rc, out, err = _run(["datasets", "fetch", "--from", str(tmp_path), "--to",
                         str(tmp_path / "cas")], capsys)
    assert rc == 2 and "no dataset file is recorded" in err and "verified" not in out


def test_datasets_without_data_mentions_the_offline_way(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(datasets, "_REPO", tmp_path / "site-packages")
    rc, out, _ = _run(["datasets", "--no-steps"], capsys)
    assert rc == 0
    first = out.splitlines()[0]
    assert first.startswith("data folder: none found") and "--from DIR" in first
    assert "site-packages" not in out.split("simulated")[0]


@pytest.mark.data
@pytest.mark.skipif(shutil.which("make") is None or not (_VENV / "bin" / "navbook").exists(),
                    reason="needs make and the navbook command in this environment")
def test_make_data_proceeds_when_the_user_data_folder_has_the_books_files(data_dir, tmp_path):
    """After `navbook datasets fetch --from DIR` into the user data folder with a copy that
    lacks atrium.scn, `make data` succeeds without the network."""
    user = tmp_path / "xdg" / "navbook" / "cas"
    _copy_without(data_dir, user, without={"atrium/atrium.scn"})
    clone = tmp_path / "clone"
    clone.mkdir()
    shutil.copy(ROOT / "Makefile", clone / "Makefile")
    env = {k: v for k, v in os.environ.items() if k not in ("NAVBOOK_DATA", *_MAKE_VARS)}
    env.update(HOME=str(tmp_path / "home"), XDG_DATA_HOME=str(tmp_path / "xdg"))
    with closed_port() as port:
        env[fetch.URL_ENV] = f"http://127.0.0.1:{port}/"
        r = subprocess.run(["make", "--no-print-directory", f"VENV={_VENV}", "-o",
                            f"{_VENV}/.installed", "data"], cwd=clone, env=env,
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"0 fetched, 21 already present: all 21 files are verified in {user}" in r.stdout
