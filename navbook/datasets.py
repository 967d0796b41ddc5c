"""The CAS toolbox's experiments by name, with SHA-256 verification of their files.

>>> import navbook.datasets
>>> exp = navbook.datasets.load("sjursflat-lines")          # doctest: +SKIP
>>> [d.name for d in navbook.datasets.DATASETS.values()]
['atrium', 'bakery1', 'bakery3', 'sjursflat-beacons', 'sjursflat-lines', 'testdata']

Where the files are looked for, in this order: the ``root`` argument, the environment
variable ``NAVBOOK_DATA``, the git-ignored folder ``data/cas/`` of the repository. Each
holds the toolbox's ``data`` folders ``atrium/``, ``bakery/``, ``sjursflat/``,
``testdata/``. The files are distributed with the toolbox under the GNU GPL (cas.kth.se
/toolbox, openslam.org project "cas-rnt"; a copy of its ``toolbox/data/`` folder is in the
GitHub repository ``MichaelBeechan/SLAM-for-Matlab``). ``data/SHA256SUMS`` in the repository
identifies them: a file whose checksum differs is refused; a file with no recorded
checksum (``atrium.scn``, absent from the copy the checksums were made from) is accepted
with a note (a :class:`DatasetNoteWarning` and ``Experiment.notes``).
"""

from __future__ import annotations

import hashlib
import os
import warnings
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

from navbook.io import Experiment, read_setup
from navbook.io.errors import DatasetChecksumError, DatasetNotFoundError, NavbookInputError

__all__ = [
    "DATASETS",
    "Dataset",
    "DatasetStatus",
    "DatasetNoteWarning",
    "load",
    "names",
    "data_root",
    "checksums",
    "status",
    "testdata_experiment",
    "DatasetNotFoundError",
    "DatasetChecksumError",
]

_REPO = Path(__file__).resolve().parent.parent
CHECKSUM_FILE = _REPO / "data" / "SHA256SUMS"
SOURCE_HINT = (
    "get the CAS Robot Navigation Toolbox data (folder toolbox/data/ of the GitHub "
    "repository MichaelBeechan/SLAM-for-Matlab, or cas.kth.se/toolbox) and either set "
    "NAVBOOK_DATA to the folder holding atrium/ bakery/ sjursflat/ testdata/ or copy them "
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
    """

    name: str
    folder: str
    setup: str | None
    files: tuple[str, ...]
    reference_steps: int | None
    description: str

    @property
    def all_files(self) -> tuple[str, ...]:
        """Setup file (when there is one) and data files."""
        return ((self.setup,) if self.setup else ()) + self.files


DATASETS: dict[str, Dataset] = {
    d.name: d
    for d in (
        Dataset("atrium", "atrium", "atriumsetup.m", ("atrium.cnt", "atrium.scn"), None,
                "KTH atrium, Nomad Scout + SICK LMS200, lines, scans downsampled by 5"),
        Dataset("bakery1", "bakery", "bakery1setup.m", ("bakery1.cnt", "bakery1.scn"), 156,
                "former bakery, 360-degree scans, poor odometry, lines"),
        Dataset("bakery3", "bakery", "bakery3setup.m", ("bakery3.cnt", "bakery3.scn"), 72,
                "former bakery, a loop through a corridor, lines"),
        Dataset("sjursflat-beacons", "sjursflat", "sjursflatbeaconsetup.m",
                ("sjursflat.enc", "sjursflat.scn", "sjursflat.bcn"), 280,
                "Sjur's flat, SmartRob 2, beacon (point) SLAM"),
        Dataset("sjursflat-lines", "sjursflat", "sjursflatlinesetup.m",
                ("sjursflat.enc", "sjursflat.scn"), 280,
                "Sjur's flat, SmartRob 2, line SLAM"),
        Dataset("testdata", "testdata", None,
                ("testdata.enc", "testdata.scn", "testdata.imu"), 4,
                "the toolbox's import test data (labels ENC, LASER, BEACON, IMU)"),
    )
}


def names() -> list[str]:
    """The CAS experiment names :func:`load` accepts (it also accepts :func:`sim_names`)."""
    return list(DATASETS)


# -- simulated experiments (navbook.sim): generated on first use, no download ----------
def sim_names() -> list[str]:
    """The simulated experiments (``"sim-corridor"``, ``"sim-beacons"``)."""
    from navbook.sim import SIM_DATASETS

    return list(SIM_DATASETS)


def _simulated(name: str) -> Experiment | None:
    """The simulated experiment ``name`` (generated into a cache folder on first use by
    :func:`navbook.sim.sim_dataset`), or ``None`` when ``name`` is not a ``sim-*`` name."""
    key = name.strip().lower().replace("_", "-")
    if key not in sim_names():
        return None
    from navbook.sim import sim_dataset

    exp = read_setup(sim_dataset(key))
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
        raise DatasetNotFoundError(
            f"unknown experiment {name!r}; known: {', '.join(DATASETS)}", file=None
        )
    return key


def _candidates(root: str | PathLike | None) -> list[tuple[Path, str]]:
    if root is not None:
        return [(Path(root), "the root argument")]
    out = []
    env = os.environ.get("NAVBOOK_DATA")
    if env:
        out.append((Path(env), "NAVBOOK_DATA"))
    out.append((_REPO / "data" / "cas", "the repository's data/cas/"))
    return out


def data_root(root: str | PathLike | None = None) -> Path:
    """The folder holding the datasets.

    Parameters
    ----------
    root : path-like, optional
        Use this folder (else ``NAVBOOK_DATA``, else ``data/cas/`` of the repository).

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


def checksums() -> dict[str, str]:
    """The recorded SHA-256 of each dataset file, ``{"sjursflat/sjursflat.enc": hex}``.

    Read from ``data/SHA256SUMS`` of the repository (``sha256sum`` format); empty when
    that file is not available (an installed copy without the repository).
    """
    out: dict[str, str] = {}
    try:
        text = CHECKSUM_FILE.read_text()
    except OSError:
        return out
    for line in text.splitlines():
        parts = line.split(None, 1)
        if len(parts) == 2 and len(parts[0]) == 64:
            name = parts[1].strip().lstrip("*")
            if name.startswith("./"):
                name = name[2:]
            out[name] = parts[0].lower()
    return out


_HASHES: dict[tuple[str, int, int], str] = {}


def sha256(path: str | PathLike) -> str:
    """SHA-256 of a file as hex (cached per path, size and modification time)."""
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    got = _HASHES.get(key)
    if got is None:
        h = hashlib.sha256()
        with p.open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        got = _HASHES[key] = h.hexdigest()
    return got


def _verify(ds: Dataset, root: Path, file: str, sums: dict[str, str]) -> str | None:
    """Check one file; returns a note when it could not be verified."""
    rel = f"{ds.folder}/{file}"
    path = root / ds.folder / file
    want = sums.get(rel)
    if want is None:
        if not sums:
            return f"{rel}: not verified (data/SHA256SUMS is not available)"
        return (f"{rel}: accepted without verification (its checksum is unknown to navbook; "
                "make sure it is the toolbox's original file)")
    try:
        got = sha256(path)
    except OSError as e:
        raise DatasetNotFoundError(f"cannot be read ({e.strerror or type(e).__name__})",
                                   file=path) from None
    if got != want:
        raise DatasetChecksumError(
            f"SHA-256 is {got}, expected {want} (data/SHA256SUMS): the file differs from the "
            f"toolbox's; {SOURCE_HINT}",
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
        Check every file's SHA-256 against ``data/SHA256SUMS``.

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
                         "toolbox data; without them only the odometry can be replayed)")
            where = ", ".join(f"{p} ({why})" for p, why in _candidates(root))
            raise DatasetNotFoundError(
                f"file {file} of experiment {ds.name!r} not found: looked for {path}{extra} "
                f"(data folders tried: {where}); {SOURCE_HINT}",
                file=None,
            )
    notes: list[str] = []
    if verify:
        sums = checksums()
        for file in ds.all_files:
            note = _verify(ds, base, file, sums)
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
    sums = checksums()
    out = []
    for ds in DATASETS.values():
        st = DatasetStatus(ds, None if base is None else base / ds.folder)
        for file in ds.all_files:
            path = None if base is None else base / ds.folder / file
            if path is None or not path.is_file():
                st.missing.append(file)
                continue
            st.present.append(file)
            want = sums.get(f"{ds.folder}/{file}")
            try:
                ok = None if want is None else sha256(path) == want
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
