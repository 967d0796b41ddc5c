"""Get the CAS toolbox's data files: download (or copy) the missing ones and verify them.

``navbook datasets fetch [NAME ...] [--from URL|DIR] [--to DIR]`` runs :func:`fetch`. The
original toolbox shipped its data in its archive; this replaces finding, downloading and
placing some twenty files by hand.

Source
    By default the ``toolbox/data/`` folder of the public GitHub repository
    ``MichaelBeechan/SLAM-for-Matlab`` at the pinned commit :data:`PINNED_COMMIT`, fetched
    as raw files (:data:`DEFAULT_URL`; the environment variable ``NAVBOOK_DATA_URL``
    replaces it, e.g. with a course mirror). ``source=`` may be another base URL with the
    same layout ``<base>/<folder>/<file>`` (``bakery/bakery1.scn``) or a local folder with
    that layout. HTTP(S) downloads go through :class:`pooch.HTTPDownloader` (streaming,
    progress bar).
Destination
    :func:`default_destination`: ``$NAVBOOK_DATA`` when set, else the repository's
    ``data/cas/`` when it exists, else the user data folder
    (:func:`navbook.datasets.user_data_folder`) — the folders the dataset lookup searches.
Verification
    Each file is written to a temporary name beside its place, checked against every hash
    recorded for it (``navbook/data/SHA256SUMS``, ``GITBLOBSUMS``; ``atrium.scn`` is known
    only by its git blob id) and only then renamed into place. A file that fails is
    deleted (nothing unverified is kept) and the others are kept; a file already in place
    and verified is not downloaded again. A file with no recorded hash is never fetched.
    The hash lists are package data (``navbook/data/``), so an installed wheel verifies
    exactly as a checkout does; an installation without them cannot fetch anything and
    says so (:class:`DatasetFetchError`), rather than "fetching" nothing.
Incomplete sources
    Some copies of the data lack a file (``atrium/atrium.scn``, the atrium's laser scans).
    When a local folder lacks some files and every other file was fetched and verified,
    :class:`DatasetFetchIncomplete` is raised; its message names each absent file and
    what it is needed for (:func:`needed_for`), and the verified files are kept.
    ``navbook datasets fetch`` then exits with status 3 (:data:`EXIT_PARTIAL`), not 2, and
    ``navbook datasets fetch --book`` (what ``make book`` runs) succeeds as long as every
    file the book needs (:func:`book_files`) is there.

>>> from navbook.fetch import fetch
>>> report = fetch(["bakery1"], source="/path/to/cas", dest="/tmp/cas")   # doctest: +SKIP
>>> report.fetched                                                          # doctest: +SKIP
['bakery/bakery1setup.m', 'bakery/bakery1.cnt', 'bakery/bakery1.scn']
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote, urlsplit

from navbook import datasets
from navbook.io.errors import DatasetNotFoundError

__all__ = [
    "PINNED_COMMIT",
    "DEFAULT_URL",
    "URL_ENV",
    "FetchReport",
    "DatasetFetchError",
    "DatasetFetchIncomplete",
    "SourceUnreachableError",
    "EXIT_PARTIAL",
    "book_files",
    "needed_for",
    "default_source",
    "default_destination",
    "files_for",
    "fetch",
]

PINNED_COMMIT = "4269e66f20933137e8a222d3d01179ee1e5b3127"
DEFAULT_URL = ("https://raw.githubusercontent.com/MichaelBeechan/SLAM-for-Matlab/"
               f"{PINNED_COMMIT}/toolbox/data/")
URL_ENV = "NAVBOOK_DATA_URL"
WAYS_OUT = (
    "two ways out: copy the files from a folder that holds them with "
    "'navbook datasets fetch --from DIR', or set NAVBOOK_DATA to such a folder (the one "
    "holding atrium/ bakery/ sjursflat/ testdata/)"
)
#: Exit status of ``navbook datasets fetch`` when the source lacks some files and every
#: other file was fetched and verified (:class:`DatasetFetchIncomplete`).
EXIT_PARTIAL = 3
#: Files the book can do without: it replays the atrium's odometry when its scans are absent.
BOOK_OPTIONAL = {"atrium/atrium.scn": "the book replays the atrium's odometry without it"}


class DatasetFetchError(DatasetNotFoundError):
    """Some dataset files could not be fetched; ``report`` says which and why."""

    kind = ""

    def __init__(self, message: str, *, report: FetchReport | None = None) -> None:
        super().__init__(message)
        self.report = report


class DatasetFetchIncomplete(DatasetFetchError):
    """The source lacks some files (``report.absent``); every other file is verified."""


class SourceUnreachableError(DatasetFetchError):
    """The source cannot be reached at all (offline, wrong host, connection refused)."""


@dataclass
class FetchReport:
    """What :func:`fetch` did.

    Attributes
    ----------
    source : str
        Base URL or folder the files came from.
    destination : pathlib.Path
        The data folder they are in.
    fetched : list of str
        Files downloaded or copied and verified (``folder/file``).
    present : list of str
        Files already in place and verified (not downloaded again).
    replaced : list of str
        Those of ``fetched`` that replaced a file failing verification.
    failed : dict of str to str
        File → why it was not kept.
    absent : list of str
        Those of ``failed`` that the source folder does not have (an incomplete copy; a
        URL's HTTP 404 is a failure: the mirror is not what it should be).
    """

    source: str
    destination: Path
    fetched: list[str] = field(default_factory=list)
    present: list[str] = field(default_factory=list)
    replaced: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    absent: list[str] = field(default_factory=list)


def _count(n: int, noun: str) -> str:
    """``"1 file"``, ``"3 files"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def default_source() -> str:
    """``$NAVBOOK_DATA_URL`` when set, else :data:`DEFAULT_URL`."""
    return os.environ.get(URL_ENV) or DEFAULT_URL


def default_destination() -> tuple[Path, str]:
    """Where :func:`fetch` puts the files by default, and why.

    Returns
    -------
    (pathlib.Path, str)
        ``$NAVBOOK_DATA`` when set; else the repository's ``data/cas/`` when it is a folder
        (the lookup would find it before the user data folder; only in a checkout); else
        the user data folder.
    """
    env = os.environ.get("NAVBOOK_DATA")
    if env:
        return Path(env), "NAVBOOK_DATA"
    repo = datasets.checkout_data_folder()
    if repo is not None and repo.is_dir():
        return repo, "the repository's data/cas/"
    return datasets.user_data_folder(), "the user data folder"


def files_for(names: Sequence[str] | None = None) -> list[str]:
    """The files (``folder/file``) to fetch for experiment names or file paths.

    Parameters
    ----------
    names : sequence of str, optional
        Experiment names (``"bakery1"``, see :func:`navbook.datasets.names`: its setup
        and data files and the image of the original's final map) or recorded file paths
        (``"bakery/bakery1map.tif"``). Default: every recorded file.

    Raises
    ------
    DatasetNotFoundError
        An unknown name.
    """
    if not names:
        return datasets.known_files()
    known = set(datasets.known_files())
    out: dict[str, None] = {}
    for name in names:
        rel = name.strip().replace("\\", "/").removeprefix("./")
        if rel in known:
            out[rel] = None
            continue
        ds = datasets.DATASETS[datasets._canonical(name)]
        for f in (*ds.all_files, *((ds.map_image,) if ds.map_image else ())):
            out[f"{ds.folder}/{f}"] = None
    return list(out)


def book_files() -> list[str]:
    """The files the book's chapters read: every recorded file but :data:`BOOK_OPTIONAL`."""
    return [rel for rel in datasets.known_files() if rel not in BOOK_OPTIONAL]


def needed_for(rel: str) -> str:
    """What the dataset file ``rel`` (``"atrium/atrium.scn"``) is needed for, in words.

    >>> needed_for("atrium/atrium.scn")
    "atrium's laser scans: needed for atrium SLAM"
    """
    folder, _, name = rel.partition("/")
    if folder == "testdata":
        return "the import test data: needed for chapter 8 and the importer's tests"
    sets = [ds for ds in datasets.DATASETS.values() if ds.folder == folder]
    for ds in sets:
        if ds.map_image == name:
            return (f"the original's final map of {ds.name}: drawn in the book's datasets "
                    "chapter")
    users = [ds.name for ds in sets if name in ds.all_files]
    if not users:
        return "no experiment"
    who = " and ".join(users)
    ext = Path(name).suffix.lower()
    if any(name == ds.setup for ds in sets):
        return f"the settings of {who}: needed for everything with it"
    if ext in (".cnt", ".enc"):
        return f"the odometry of {who}: needed for everything with " + (
            "them" if len(users) > 1 else "it")
    kind = "beacon observations" if ext == ".bcn" else "laser scans"
    whose = f"{who}'s {kind}" if len(users) == 1 else f"the {kind} of {who}"
    return f"{whose}: needed for {who} SLAM"


# --------------------------------------------------------------------------- sources


class _Failed(Exception):
    """One file could not be obtained or failed verification (``retry``: worth another
    attempt)."""

    def __init__(self, reason: str, *, retry: bool, absent: bool = False) -> None:
        super().__init__(reason)
        self.retry = retry
        self.absent = absent  # the source does not have the file


class _Unreachable(_Failed):
    """The source does not answer at all (a refused connection or an unknown host is not
    retried; a timeout or a reset is)."""

    def __init__(self, reason: str) -> None:
        low = reason.lower()
        final = "refused" in low or "name or service" in low or "name resolution" in low
        super().__init__(reason, retry=not final)


def _short(text: str, n: int = 80) -> str:
    text = "".join(c if c.isprintable() else "?" for c in " ".join(text.split()))
    return text if len(text) <= n else text[: n - 3] + "..."


def _network_reason(exc: BaseException) -> str:
    """The innermost cause of a requests error in a few words (``Connection refused``)."""
    text = str(exc)
    m = re.search(r"\[Errno -?\d+\] ([^'\")\]]+)", text)
    if m:
        return _short(m.group(1).strip())
    m = re.search(r"IncompleteRead\([^)]*\)", text)
    if m:
        return _short(m.group(0))
    for key in ("timed out", "Connection refused", "Connection reset", "Connection aborted"):
        if key in text:
            return key
    return type(exc).__name__


class _URLSource:
    """Files under a base URL, downloaded with pooch's HTTP downloader."""

    def __init__(self, base: str, *, progressbar: bool, timeout: float) -> None:
        self.base = base if base.endswith("/") else base + "/"
        self.progressbar = progressbar
        self.timeout = timeout

    def where(self, rel: str) -> str:
        return self.base + quote(rel)

    def get(self, rel: str, tmp: Path) -> None:
        import pooch
        import requests

        url = self.where(rel)
        downloader = pooch.HTTPDownloader(progressbar=self.progressbar, timeout=self.timeout)
        try:
            downloader(url, str(tmp), None)
        except (requests.ConnectionError, requests.Timeout) as e:
            raise _Unreachable(_network_reason(e)) from None
        except requests.HTTPError as e:
            code = e.response.status_code if e.response is not None else 0
            why = _short(e.response.reason or "") if e.response is not None else ""
            raise _Failed(f"HTTP {code} {why}".rstrip(), retry=code >= 500) from None
        except requests.RequestException as e:  # ChunkedEncodingError: a truncated transfer
            raise _Failed(f"the transfer was cut short ({_network_reason(e)})",
                          retry=True) from None


class _DirSource:
    """Files in a local folder with the same layout."""

    def __init__(self, folder: Path) -> None:
        self.base = str(folder)
        self.folder = folder

    def where(self, rel: str) -> str:
        return str(self.folder / rel)

    def get(self, rel: str, tmp: Path) -> None:
        src = self.folder / rel
        if not src.is_file():
            raise _Failed(f"not in {self.folder}", retry=False, absent=True)
        try:
            shutil.copyfile(src, tmp)
        except OSError as e:
            raise _Failed(f"cannot be read ({e.strerror or type(e).__name__})",
                          retry=False) from None


def _make_source(source: str | os.PathLike, *, progressbar: bool, timeout: float):
    text = os.fspath(source)
    scheme = urlsplit(text).scheme.lower() if "://" in text else ""
    if scheme in ("http", "https"):
        return _URLSource(text, progressbar=progressbar, timeout=timeout)
    if scheme == "file":
        text = unquote(urlsplit(text).path)
    elif scheme:
        raise DatasetFetchError(f"--from {_short(text)}: only http://, https:// and file:// "
                                "URLs or a local folder are supported")
    folder = Path(text).expanduser()
    if not folder.is_dir():
        raise DatasetFetchError(f"--from {_short(text)}: not a folder (nor an http(s) URL)")
    return _DirSource(folder)


# ---------------------------------------------------------------------------- fetching


_LFS_POINTER = b"version https://git-lfs.github.com/spec/"


def _is_lfs_pointer(path: Path) -> bool:
    """A Git LFS pointer (what a raw URL serves for a file kept in LFS), not the file."""
    with path.open("rb") as f:
        return f.read(len(_LFS_POINTER)) == _LFS_POINTER


def _looks_like_html(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            head = f.read(512).lstrip().lower()
    except OSError:
        return False
    return head.startswith((b"<!doctype html", b"<html", b"<head", b"<?xml"))


def _expected(rel: str, sums: dict[str, str], blobs: dict[str, str]) -> str:
    if rel in sums:
        return f"SHA-256 {sums[rel]} (navbook/data/SHA256SUMS)"
    return f"git blob id {blobs[rel]} (navbook/data/GITBLOBSUMS)"


def _fetch_one(src, rel: str, final: Path, sums: dict[str, str], blobs: dict[str, str],
               retries: int) -> int:
    """Download ``rel`` to a temporary name beside ``final``, verify, rename; the size."""
    final.parent.mkdir(parents=True, exist_ok=True)
    for attempt in range(retries + 1):
        fd, name = tempfile.mkstemp(dir=final.parent, prefix=f".{final.name}.", suffix=".part")
        os.close(fd)
        tmp = Path(name)
        try:
            try:
                src.get(rel, tmp)
            except _Unreachable:
                raise
            except _Failed as e:  # name what the file should have been
                raise _Failed(f"{e}; expected {_expected(rel, sums, blobs)}",
                              retry=e.retry, absent=e.absent) from None
            bad = datasets.mismatch(tmp, rel, sums=sums, blobs=blobs)
            if bad:
                size = tmp.stat().st_size
                html = ", an HTML page, not the file" if _looks_like_html(tmp) else ""
                raise _Failed(f"{bad}; got {size} bytes{html}", retry=True)
            if _is_lfs_pointer(tmp):  # even if a list recorded the pointer's hash
                raise _Failed("the source sent a Git LFS pointer, not the file; expected "
                              f"{_expected(rel, sums, blobs)}", retry=False)
            size = tmp.stat().st_size
            os.replace(tmp, final)
            return size
        except _Failed as e:
            if attempt == retries or not e.retry:
                raise
            time.sleep(attempt + 1)
        finally:
            tmp.unlink(missing_ok=True)
    raise AssertionError("unreachable")  # pragma: no cover


def _remove_empty(dirs: list[Path]) -> None:
    """Remove the folders this fetch created and left empty (deepest first)."""
    for d in sorted(dirs, key=lambda p: len(p.parts), reverse=True):
        try:
            d.rmdir()
        except OSError:
            pass


def _new_dirs(dest: Path, rels: list[str]) -> list[Path]:
    """The folders :func:`fetch` may create: ``dest``, its missing parents, sub-folders."""
    out = [p for p in (dest, *dest.parents) if not p.exists()]
    out += [dest / r.split("/")[0] for r in rels
            if "/" in r and not (dest / r.split("/")[0]).exists()]
    return sorted(set(out))


def fetch(
    names: Sequence[str] | None = None,
    *,
    source: str | os.PathLike | None = None,
    dest: str | os.PathLike | None = None,
    retries: int = 2,
    progressbar: bool = False,
    timeout: float = 60.0,
    log: Callable[[str], None] | None = None,
) -> FetchReport:
    """Download (or copy) the missing dataset files and verify each before it is kept.

    Parameters
    ----------
    names : sequence of str, optional
        Experiments or files (:func:`files_for`); default: every recorded file.
    source : str or path-like, optional
        Base URL (``http(s)://``, layout ``<base>/<folder>/<file>``) or local folder with
        that layout. Default: :func:`default_source`.
    dest : path-like, optional
        Data folder to fill. Default: :func:`default_destination`.
    retries : int
        Further attempts per file after a network error, a 5xx answer or a failed
        verification (waiting 1 s, 2 s, ...); a 404 is not retried.
    progressbar : bool
        A progress bar per download on stderr (pooch's, with tqdm).
    timeout : float
        Seconds to wait for the server (connection and each read).
    log : callable, optional
        Called with one line per file (``"fetched  bakery/bakery1.scn (1051687 bytes,
        verified)"``).

    Returns
    -------
    FetchReport

    Raises
    ------
    SourceUnreachableError
        The source cannot be reached: the message names the URL, the reason and the two
        ways out (``--from DIR``, ``NAVBOOK_DATA``). The files fetched before are kept.
    DatasetFetchIncomplete
        The source folder lacks some files and every other file
        is verified in place: the message names each absent file and what it is needed
        for (:func:`needed_for`).
    DatasetFetchError
        No file is recorded (the package data are missing). Some files failed (mismatch,
        truncated, HTTP error, HTML page): the message names each file, its URL and what
        was expected; the others are kept. Also for a ``source`` that is neither an http(s)
        URL nor a folder.
    DatasetNotFoundError
        An unknown experiment name.
    """
    say = log or (lambda line: None)
    if retries < 0:
        raise DatasetFetchError(f"retries must be >= 0, got {retries}")
    rels = files_for(names)
    if not rels:
        raise DatasetFetchError(
            "no dataset file is recorded: the hash lists navbook/data/SHA256SUMS and "
            "navbook/data/GITBLOBSUMS are missing from this installation of navbook, so "
            "nothing can be verified; reinstall navbook")
    src = _make_source(default_source() if source is None else source,
                       progressbar=progressbar, timeout=timeout)
    dest = default_destination()[0] if dest is None else Path(dest).expanduser()
    report = FetchReport(source=src.base, destination=dest)
    sums, blobs = datasets.checksums(), datasets.blob_ids()
    created = _new_dirs(dest, rels)
    try:
        for rel in rels:
            _fetch_or_keep(src, rel, dest, sums, blobs, retries, report, say)
    except _Unreachable as e:
        rel = list(report.failed)[-1]
        n_in = len(report.fetched) + len(report.present)
        before = (f"; {_count(n_in, 'file')} {'is' if n_in == 1 else 'are'} verified in "
                  f"{dest}" if n_in else "")
        raise SourceUnreachableError(
            f"cannot reach {src.base} ({e}; while fetching {rel}){before}; {WAYS_OUT}",
            report=report) from None
    finally:
        _remove_empty(created)
    if report.failed and set(report.failed) == set(report.absent):
        raise DatasetFetchIncomplete(_incomplete_message(report, src, len(rels)),
                                     report=report)
    if report.failed:
        n_ok = len(report.fetched) + len(report.present)
        what = "; ".join(f"{rel} from {src.where(rel)}: {why}"
                         for rel, why in report.failed.items())
        raise DatasetFetchError(
            f"{len(report.failed)} of {_count(len(rels), 'file')} could not be fetched and "
            f"{'was' if len(report.failed) == 1 else 'were'} not kept: {what}. "
            + (f"The other {n_ok} {'is' if n_ok == 1 else 'are'} verified in {dest}. "
               if n_ok else "")
            + "Rerun 'navbook datasets fetch' to retry, or use --from URL (a mirror) or "
            "--from DIR (a local copy), or set NAVBOOK_DATA",
            report=report)
    return report


def _incomplete_message(report: FetchReport, src, n: int) -> str:
    """The message of :class:`DatasetFetchIncomplete`: what is kept, what is absent and
    what each absent file is needed for, and how to get them."""
    n_ok = len(report.fetched) + len(report.present)
    k = len(report.absent)
    each = "; ".join(
        f"{rel}, {report.failed[rel].split('; expected')[0]} ({needed_for(rel)}"
        + (f"; {BOOK_OPTIONAL[rel]})" if rel in BOOK_OPTIONAL else ")")
        for rel in report.absent)
    names = []
    for rel in report.absent:
        folder, _, name = rel.partition("/")
        for ds in datasets.DATASETS.values():
            if ds.folder == folder and name in (*ds.all_files, ds.map_image):
                names.append(ds.name)
                break
        else:
            names.append(rel)
    again = " ".join(dict.fromkeys(names))
    return (f"verified in {report.destination}: {n_ok} of {_count(n, 'file')}; "
            f"{_count(k, 'file')} {'is' if k == 1 else 'are'} not in the source: {each}. "
            + ("" if set(report.absent) <= set(BOOK_OPTIONAL) else
               "'make book' needs every file but " + ", ".join(BOOK_OPTIONAL) + ". ")
            + f"To get the rest: 'navbook datasets fetch {again}' (from the network) or "
            f"'navbook datasets fetch {again} --from DIR' (another copy)")


def _fetch_or_keep(src, rel: str, dest: Path, sums: dict[str, str], blobs: dict[str, str],
                   retries: int, report: FetchReport, say: Callable[[str], None]) -> None:
    """One file: keep it when in place and verified, else fetch it (updates ``report``)."""
    final = dest / rel
    replacing = False
    if rel not in sums and rel not in blobs:
        report.failed[rel] = "no hash is recorded for it, so it cannot be verified"
        say(f"FAILED   {rel}: {report.failed[rel]}")
        return
    if final.is_file():
        try:
            bad = datasets.mismatch(final, rel, sums=sums, blobs=blobs)
        except OSError as e:
            bad = f"cannot be read ({e.strerror or type(e).__name__})"
        if bad is None:
            report.present.append(rel)
            say(f"present  {rel} (verified)")
            return
        replacing = True
    try:
        size = _fetch_one(src, rel, final, sums, blobs, retries)
    except _Unreachable as e:
        report.failed[rel] = f"cannot reach the source ({e})"
        raise
    except _Failed as e:
        report.failed[rel] = str(e)
        if e.absent:
            report.absent.append(rel)
            say(f"absent   {rel}: not in {src.base} ({needed_for(rel)})")
            return
        say(f"FAILED   {rel} from {src.where(rel)}: {e}; not kept")
        return
    except OSError as e:  # the destination: not writable, full, a file in the way
        raise DatasetFetchError(
            f"cannot write {final} ({e.strerror or type(e).__name__}); choose a folder you "
            "can write to with --to DIR", report=report) from None
    report.fetched.append(rel)
    if replacing:
        report.replaced.append(rel)
    say(f"fetched  {rel} ({size} bytes, verified)"
        + (" - replaced a file that failed verification" if replacing else ""))
