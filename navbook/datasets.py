"""The CAS toolbox's experiments by name, with SHA-256 verification of their files.

>>> import navbook.datasets
>>> exp = navbook.datasets.load("sjursflat-lines")          # doctest: +SKIP
>>> [d.name for d in navbook.datasets.DATASETS.values()]
['atrium', 'bakery1', 'bakery3', 'sjursflat-beacons', 'sjursflat-lines', 'testdata']

Where the files are looked for, in this order: the ``root`` argument, the environment
variable ``NAVBOOK_DATA``, the git-ignored folder ``data/cas/`` of the repository (only
when navbook runs from a checkout of it), the user data folder (:func:`user_data_folder`,
e.g. ``~/.local/share/navbook/cas``, where ``navbook datasets fetch`` puts them); the first
that is a folder is used. Each holds the
toolbox's ``data`` folders ``atrium/``, ``bakery/``, ``sjursflat/``, ``testdata/``. The
files are distributed with the toolbox under the GNU GPL (cas.kth.se/toolbox, openslam.org
project "cas-rnt"; a copy of its ``toolbox/data/`` folder is in the GitHub repository
``MichaelBeechan/SLAM-for-Matlab``; :mod:`navbook.fetch` downloads them from there).

Two lists shipped in the package identify them, read with :mod:`importlib.resources`:
``navbook/data/SHA256SUMS`` (SHA-256, ``sha256sum`` format) and ``navbook/data/GITBLOBSUMS``
(git blob ids, the SHA-1 ``git hash-object`` computes).
Every recorded hash of a file must match, else the file is refused; ``atrium.scn`` is
known only by its git blob id. A file with no recorded hash at all is accepted with a
note (a :class:`DatasetNoteWarning` and ``Experiment.notes``).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from os import PathLike
from pathlib import Path

import platformdirs

from navbook.io import Experiment, read_setup
from navbook.io.errors import DatasetChecksumError, DatasetNotFoundError, NavbookInputError
from navbook.registry import Registry

__all__ = [
    "DATASETS",
    "Dataset",
    "DatasetStatus",
    "DatasetNoteWarning",
    "load",
    "names",
    "data_root",
    "checksums",
    "blob_ids",
    "known_files",
    "sha256",
    "git_blob_sha1",
    "mismatch",
    "user_data_folder",
    "checkout_data_folder",
    "lookup_order",
    "status",
    "FileStatus",
    "file_status",
    "testdata_experiment",
    "sim_names",
    "register_simulated",
    "SIMULATED",
    "DatasetNotFoundError",
    "DatasetChecksumError",
]

_REPO = Path(__file__).resolve().parent.parent
#: The hash lists, package data (in a wheel as in a checkout): ``importlib.resources``.
CHECKSUM_FILE = resources.files("navbook") / "data" / "SHA256SUMS"
BLOB_FILE = resources.files("navbook") / "data" / "GITBLOBSUMS"
SOURCE_HINT = (
    "run 'navbook datasets fetch' to download and verify the CAS Robot Navigation Toolbox "
    "data (folder toolbox/data/ of the GitHub repository MichaelBeechan/SLAM-for-Matlab), "
    "or 'navbook datasets fetch --from DIR' to copy them from a folder, or set "
    "NAVBOOK_DATA to the folder holding atrium/ bakery/ sjursflat/ testdata/, or copy them "
    "into data/cas/ of the navbook repository"
)


class DatasetNoteWarning(UserWarning):
    """A dataset file was accepted without verification (its checksum is unknown)."""


@dataclass(frozen=True)
class Dataset:
    """One named experiment.

    Attributes
    ----------
    name : str
        E.g. ``"sjursflat-lines"``.
    folder : str
        Sub-folder of the data root.
    setup : str or None
        Setup file name (``None`` for ``testdata``, whose settings are built in code).
    files : tuple of str
        Data files the experiment reads.
    reference_steps : int or None
        Steps of the reference run of the original toolbox (``reference/README.md``).
    description : str
    map_image : str or None
        The original toolbox's final map of the experiment (an image in ``folder``, drawn
        by the book's datasets chapter; not needed to run the experiment).
    """

    name: str
    folder: str
    setup: str | None
    files: tuple[str, ...]
    reference_steps: int | None
    description: str
    map_image: str | None = None

    @property
    def all_files(self) -> tuple[str, ...]:
        """Setup file (when there is one) and data files."""
        return ((self.setup,) if self.setup else ()) + self.files


DATASETS: dict[str, Dataset] = {
    d.name: d
    for d in (
        Dataset("atrium", "atrium", "atriumsetup.m", ("atrium.cnt", "atrium.scn"), None,
                "KTH atrium, Nomad Scout + SICK LMS200, lines, scans downsampled by 5",
                "atriummap.tif"),
        Dataset("bakery1", "bakery", "bakery1setup.m", ("bakery1.cnt", "bakery1.scn"), 156,
                "former bakery, 360-degree scans, poor odometry, lines", "bakery1map.tif"),
        Dataset("bakery3", "bakery", "bakery3setup.m", ("bakery3.cnt", "bakery3.scn"), 72,
                "former bakery, a loop through a corridor, lines", "bakery3map.tif"),
        Dataset("sjursflat-beacons", "sjursflat", "sjursflatbeaconsetup.m",
                ("sjursflat.enc", "sjursflat.scn", "sjursflat.bcn"), 280,
                "Sjur's flat, SmartRob 2, beacon (point) SLAM", "sjursflatbeaconmap.tif"),
        Dataset("sjursflat-lines", "sjursflat", "sjursflatlinesetup.m",
                ("sjursflat.enc", "sjursflat.scn"), 280,
                "Sjur's flat, SmartRob 2, line SLAM", "sjursflatlinemap.tif"),
        Dataset("testdata", "testdata", None,
                ("testdata.enc", "testdata.scn", "testdata.imu"), 4,
                "the toolbox's import test data (labels ENC, LASER, BEACON, IMU)"),
    )
}


def names() -> list[str]:
    """The CAS experiment names :func:`load` accepts (it also accepts :func:`sim_names`)."""
    return list(DATASETS)


# -- simulated experiments: provided by a higher floor (navbook.sim registers its own) --
#: Loaders of experiments generated on first use, by name (``"sim-corridor"``): each
#: ``loader(name) -> setup file``. :mod:`navbook.sim` registers its ``sim-*`` experiments
#: when imported (``import navbook.sim``; ``navbook.run_slam`` and the command line do).
SIMULATED: Registry[Callable[[str], Path]] = Registry("simulated experiment")


def register_simulated(name: str, loader: Callable[[str], Path], *,
                       replace: bool = False) -> None:
    """Make :func:`load` know the generated experiment ``name``.

    Parameters
    ----------
    name : str
        ``"sim-corridor"``; looked up by :mod:`navbook.registry`'s case rule (``_`` may
        stand for ``-``).
    loader : callable
        ``loader(name) -> pathlib.Path``: the setup file, generated on first use.
    replace : bool
        Allow replacing a name registered with another loader.
    """
    SIMULATED.register(name, loader, replace=replace)


def sim_names() -> list[str]:
    """The registered simulated experiments (``"sim-corridor"``, ``"sim-beacons"`` once
    :mod:`navbook.sim` is imported)."""
    return SIMULATED.names()


def _simulated(name: str) -> Experiment | None:
    """The registered simulated experiment ``name``, or ``None`` when ``name`` is none."""
    key = name.strip().lower().replace("_", "-")
    if key not in SIMULATED:
        return None
    exp = read_setup(SIMULATED.get(key)(key))
    exp.name = key
    return exp


def _canonical(name: str) -> str:
    key = name.strip().lower().replace("_", "-").replace(" ", "-")
    aliases = {
        "sjursflatbeacons": "sjursflat-beacons", "sjursflat-beacon": "sjursflat-beacons",
        "sjursflatbeacon": "sjursflat-beacons", "sjursflatlines": "sjursflat-lines",
        "sjursflat-line": "sjursflat-lines", "sjursflatline": "sjursflat-lines",
    }
    key = aliases.get(key, key)
    if key not in DATASETS:
        hint = ""
        if key.startswith("sim-") and not sim_names():
            hint = (" (the simulated sim-* experiments are known once navbook.sim is "
                    "imported, as navbook.run_slam and the command line do)")
        raise DatasetNotFoundError(
            f"unknown experiment {name[:40]!r}; known: {', '.join([*DATASETS, *sim_names()])}"
            + hint, file=None)
    return key


def checkout_data_folder() -> Path | None:
    """The repository's ``data/cas/`` when navbook runs from a checkout, else ``None``.

    A checkout is recognised by the ``pyproject.toml`` beside the package; an installed
    copy (a wheel in ``site-packages``) has none, and its lookup skips this folder.
    """
    return _REPO / "data" / "cas" if (_REPO / "pyproject.toml").is_file() else None


def _candidates(root: str | PathLike | None) -> list[tuple[Path, str]]:
    if root is not None:
        return [(Path(root), "the root argument")]
    out = []
    env = os.environ.get("NAVBOOK_DATA")
    if env:
        out.append((Path(env), "NAVBOOK_DATA"))
    repo = checkout_data_folder()
    if repo is not None:
        out.append((repo, "the repository's data/cas/"))
    out.append((user_data_folder(), "the user data folder"))
    return out


def lookup_order(root: str | PathLike | None = None) -> list[tuple[Path, str]]:
    """The folders :func:`data_root` tries, in order, each with why (``"NAVBOOK_DATA"``)."""
    return _candidates(root)


def user_data_folder() -> Path:
    """The user's data folder for the CAS datasets (``platformdirs.user_data_dir``).

    ``~/.local/share/navbook/cas`` on Linux (``$XDG_DATA_HOME/navbook/cas`` when that is
    set), ``~/Library/Application Support/navbook/cas`` on macOS,
    ``%LOCALAPPDATA%\\navbook\\cas`` on Windows. ``navbook datasets fetch`` downloads into it
    when ``NAVBOOK_DATA`` is unset and the repository has no ``data/cas/``.
    """
    return Path(platformdirs.user_data_dir("navbook", appauthor=False)) / "cas"


def data_root(root: str | PathLike | None = None) -> Path:
    """The folder holding the datasets.

    Parameters
    ----------
    root : path-like, optional
        Use this folder (else ``NAVBOOK_DATA``, else ``data/cas/`` of the repository, else
        the user data folder).

    Returns
    -------
    pathlib.Path
        The first candidate that is a folder.

    Raises
    ------
    DatasetNotFoundError
        None of the candidates exists; the message lists where it looked.
    """
    cands = _candidates(root)
    for path, _ in cands:
        if path.is_dir():
            return path
    looked = "; ".join(f"{p} ({why})" for p, why in cands)
    raise DatasetNotFoundError(f"no dataset folder found (looked in {looked}); {SOURCE_HINT}")


def _read_sums(path: Path | resources.abc.Traversable, hexlen: int) -> dict[str, str]:
    """``{"folder/file": hex}`` from a ``sha256sum``-style list (``#`` starts a comment)."""
    out: dict[str, str] = {}
    try:
        text = path.read_text()
    except OSError:
        return out
    for line in text.splitlines():
        parts = line.split(None, 1)
        if len(parts) == 2 and len(parts[0]) == hexlen and not line.startswith("#"):
            name = parts[1].strip().lstrip("*")
            if name.startswith("./"):
                name = name[2:]
            out[name] = parts[0].lower()
    return out


def checksums() -> dict[str, str]:
    """The recorded SHA-256 of each dataset file, ``{"sjursflat/sjursflat.enc": hex}``.

    Read from the package data ``navbook/data/SHA256SUMS`` (``sha256sum`` format); empty
    when that file is not available (a broken installation).
    """
    return _read_sums(CHECKSUM_FILE, 64)


def blob_ids() -> dict[str, str]:
    """The recorded git blob id of each dataset file, ``{"atrium/atrium.scn": hex}``.

    Read from the package data ``navbook/data/GITBLOBSUMS`` (``sha1sum`` layout, but each
    hash is the SHA-1 of ``b"blob <size>\\0" + content``, as ``git hash-object`` prints it):
    the ids of the files at the pinned commit of the toolbox's GitHub copy. Empty when the
    file is not available.
    """
    return _read_sums(BLOB_FILE, 40)


def known_files() -> list[str]:
    """Every dataset file with a recorded hash (either kind), sorted: ``folder/file``."""
    return sorted(set(checksums()) | set(blob_ids()))


_HASHES: dict[tuple[str, int, int], tuple[str, str]] = {}


def _hashes(path: str | PathLike) -> tuple[str, str]:
    """SHA-256 and git blob id of a file in one pass (cached per path, size and mtime)."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    got = _HASHES.get(key)
    if got is None:
        h = hashlib.sha256()
        g = hashlib.sha1(f"blob {st.st_size}\0".encode())
        n = 0
        with p.open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
                g.update(chunk)
                n += len(chunk)
        if n != st.st_size:  # changed while being read: hash it again next time
            raise OSError(f"{p} changed while it was read")
        got = _HASHES[key] = (h.hexdigest(), g.hexdigest())
    return got


def sha256(path: str | PathLike) -> str:
    """SHA-256 of a file as hex (cached per path, size and modification time)."""
    return _hashes(path)[0]


def git_blob_sha1(path: str | PathLike) -> str:
    """The git blob id of a file: SHA-1 of ``b"blob <size>\\0" + content`` (hex), as
    ``git hash-object`` computes it (without any git filters)."""
    return _hashes(path)[1]


def mismatch(path: str | PathLike, rel: str, *, sums: dict[str, str] | None = None,
             blobs: dict[str, str] | None = None) -> str | None:
    """Check a file against every hash recorded for ``rel`` (``"folder/file"``).

    Returns
    -------
    str or None
        ``None`` when every recorded hash matches; else what differs, e.g. ``"SHA-256 is
        …, expected … (navbook/data/SHA256SUMS)"``.

    Raises
    ------
    OSError
        The file cannot be read.
    KeyError
        No hash of ``rel`` is recorded.
    """
    sums = checksums() if sums is None else sums
    blobs = blob_ids() if blobs is None else blobs
    if rel not in sums and rel not in blobs:
        raise KeyError(rel)
    if rel in sums:
        got = sha256(path)
        if got != sums[rel]:
            return f"SHA-256 is {got}, expected {sums[rel]} (navbook/data/SHA256SUMS)"
    if rel in blobs:
        got = git_blob_sha1(path)
        if got != blobs[rel]:
            return f"git blob id is {got}, expected {blobs[rel]} (navbook/data/GITBLOBSUMS)"
    return None


def _verify(ds: Dataset, root: Path, file: str, sums: dict[str, str],
            blobs: dict[str, str] | None = None) -> str | None:
    """Check one file; returns a note when it could not be verified."""
    rel = f"{ds.folder}/{file}"
    path = root / ds.folder / file
    blobs = {} if blobs is None else blobs
    if rel not in sums and rel not in blobs:
        if not sums and not blobs:
            return f"{rel}: not verified (navbook/data/SHA256SUMS is not available)"
        return (f"{rel}: accepted without verification (its checksum is unknown to navbook; "
                "make sure it is the toolbox's original file)")
    try:
        bad = mismatch(path, rel, sums=sums, blobs=blobs)
    except OSError as e:
        raise DatasetNotFoundError(f"cannot be read ({e.strerror or type(e).__name__})",
                                   file=path) from None
    if bad:
        raise DatasetChecksumError(
            f"{bad}: the file differs from the toolbox's; {SOURCE_HINT}",
            file=path,
        )
    return None


def testdata_experiment(folder: str | PathLike) -> Experiment:
    """The settings of the toolbox's import test (``reference/README.md``), built in code.

    Sensor 1 ``ENC`` (``tdownsample = 2``, ``isrelative = 1``, ``'1,2,3,4'``), sensor 2
    ``LASER``, the master (``'1,2,3,4:2:floor(end/2),5:2:end'``), sensor 3 ``IMU``
    (``isrelative = 0``, ``'1,2,3:4,5:7,9,10'``), files ``testdata.enc/.scn/.imu``.
    """
    fields = {
        "sensor1": {"name": "encoders", "datafile": "testdata.enc", "label": "ENC",
                    "isrelative": 1, "tdownsample": 2, "indexstr": "1,2,3,4"},
        "sensor2": {"name": "laser", "datafile": "testdata.scn", "label": "LASER",
                    "indexstr": "1,2,3,4:2:floor(end/2),5:2:end"},
        "sensor3": {"name": "imu", "datafile": "testdata.imu", "label": "IMU",
                    "isrelative": 0, "indexstr": "1,2,3:4,5:7,9,10"},
        "mastersensid": 2,
        "robot": {"name": "test", "class": "robotdd"},
    }
    return Experiment.from_dict(fields, base_dir=Path(folder), name="testdata")


def load(name: str, *, root: str | PathLike | None = None, verify: bool = True) -> Experiment:
    """Load a named experiment.

    Parameters
    ----------
    name : str
        ``"atrium"``, ``"bakery1"``, ``"bakery3"``, ``"sjursflat-beacons"``,
        ``"sjursflat-lines"`` or ``"testdata"``.
    root : path-like, optional
        Data folder (default: ``NAVBOOK_DATA``, else ``data/cas/`` of the repository).
    verify : bool
        Check every file against its recorded hashes (``navbook/data/SHA256SUMS``,
        ``navbook/data/GITBLOBSUMS``).

    Returns
    -------
    Experiment
        With ``name`` set to the experiment's name and ``notes`` listing files accepted
        without verification.

    Raises
    ------
    DatasetNotFoundError
        Unknown name, or a file is missing (the message says which file, where it was
        looked for and how to provide it).
    DatasetChecksumError
        A file differs from the toolbox's.
    """
    sim = _simulated(name)
    if sim is not None:
        return sim
    ds = DATASETS[_canonical(name)]
    base = data_root(root)
    folder = base / ds.folder
    for file in ds.all_files:
        path = folder / file
        if not path.is_file():
            extra = ""
            if ds.name == "atrium" and file == "atrium.scn":
                extra = (" (the atrium laser scans, >= 4 MiB, are not in every copy of the "
                         "toolbox data; without them only the odometry can be replayed; "
                         "'navbook datasets fetch atrium' gets them)")
            where = ", ".join(f"{p} ({why})" for p, why in _candidates(root))
            raise DatasetNotFoundError(
                f"file {file} of experiment {ds.name!r} not found: looked for {path}{extra} "
                f"(data folders tried: {where}); {SOURCE_HINT}",
                file=None,
            )
    notes: list[str] = []
    if verify:
        sums, blobs = checksums(), blob_ids()
        for file in ds.all_files:
            note = _verify(ds, base, file, sums, blobs)
            if note:
                notes.append(note)
                warnings.warn(note, DatasetNoteWarning, stacklevel=2)
    exp = testdata_experiment(folder) if ds.setup is None else read_setup(folder / ds.setup)
    exp.name = ds.name
    exp.notes.extend(notes)
    return exp


@dataclass
class DatasetStatus:
    """What :func:`status` found for one experiment (``navbook datasets``)."""

    dataset: Dataset
    folder: Path | None
    present: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    verified: list[str] = field(default_factory=list)
    unverified: list[str] = field(default_factory=list)
    bad: list[str] = field(default_factory=list)
    steps: int | None = None
    error: str | None = None


def status(root: str | PathLike | None = None, *, count: bool = True) -> list[DatasetStatus]:
    """Inventory of all experiments: files present/verified and the number of steps.

    Parameters
    ----------
    root : path-like, optional
        Data folder (see :func:`data_root`).
    count : bool
        Count the steps each complete experiment provides (reads its data files).

    Returns
    -------
    list of DatasetStatus
    """
    try:
        base: Path | None = data_root(root)
    except DatasetNotFoundError:
        base = None
    sums, blobs = checksums(), blob_ids()
    out = []
    for ds in DATASETS.values():
        st = DatasetStatus(ds, None if base is None else base / ds.folder)
        for file in ds.all_files:
            path = None if base is None else base / ds.folder / file
            if path is None or not path.is_file():
                st.missing.append(file)
                continue
            st.present.append(file)
            rel = f"{ds.folder}/{file}"
            try:
                ok = (None if rel not in sums and rel not in blobs
                      else mismatch(path, rel, sums=sums, blobs=blobs) is None)
            except OSError as e:  # present but unreadable: report it, do not stop
                st.present.remove(file)
                st.missing.append(file)
                st.error = f"{path}: cannot be read ({e.strerror or type(e).__name__})"
                continue
            if ok is None:
                st.unverified.append(file)
            elif ok:
                st.verified.append(file)
            else:
                st.bad.append(file)
        if count and base is not None and not st.missing and not st.bad:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", DatasetNoteWarning)
                    exp = load(ds.name, root=base, verify=False)
                from navbook.io import count_steps

                st.steps = count_steps(exp)
            except NavbookInputError as e:
                st.error = str(e)
        out.append(st)
    return out


# ------------------------------------------------------------------- per-file inventory


@dataclass(frozen=True)
class FileStatus:
    """One dataset file as :func:`file_status` found it (``navbook datasets``).

    Attributes
    ----------
    rel : str
        ``"folder/file"``, e.g. ``"bakery/bakery1.scn"``.
    state : str
        ``"verified"`` (every recorded hash matches), ``"unverified"`` (present, no hash
        recorded), ``"modified"`` (a recorded hash differs), ``"unreadable"`` or
        ``"missing"``.
    path : pathlib.Path or None
        Where it was found (``None`` when missing or no data folder exists).
    detail : str
        What differs, or why it cannot be read; empty otherwise.
    """

    rel: str
    state: str
    path: Path | None
    detail: str = ""


def _all_files() -> list[str]:
    """The recorded files and every experiment's files, ``folder/file``, sorted."""
    rels = set(known_files())
    for ds in DATASETS.values():
        rels.update(f"{ds.folder}/{f}" for f in ds.all_files)
    return sorted(rels)


def file_status(root: str | PathLike | None = None) -> list[FileStatus]:
    """Every dataset file: present and verified, modified, unverified or missing.

    Parameters
    ----------
    root : path-like, optional
        Data folder (see :func:`data_root`; the lookup's first folder when omitted).

    Returns
    -------
    list of FileStatus
        Sorted by ``rel``: the files of ``navbook/data/SHA256SUMS`` and
        ``navbook/data/GITBLOBSUMS`` and those of every experiment.
    """
    try:
        base: Path | None = data_root(root)
    except DatasetNotFoundError:
        base = None
    sums, blobs = checksums(), blob_ids()
    out = []
    for rel in _all_files():
        path = None if base is None else base / rel
        if path is None or not path.is_file():
            out.append(FileStatus(rel, "missing", None))
            continue
        try:
            bad = mismatch(path, rel, sums=sums, blobs=blobs)
        except KeyError:
            out.append(FileStatus(rel, "unverified", path, "no hash recorded"))
            continue
        except OSError as e:
            out.append(FileStatus(rel, "unreadable", path, e.strerror or type(e).__name__))
            continue
        out.append(FileStatus(rel, "modified", path, bad) if bad
                   else FileStatus(rel, "verified", path))
    return out
