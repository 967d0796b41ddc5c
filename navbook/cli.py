"""The ``navbook`` command.

Subcommands
-----------
``navbook datasets [--root DIR]``
    Table of the experiments (setup file, files present/verified, steps) and of every
    data file: verified, modified, unverified or missing, and where it was found.
``navbook datasets fetch [NAME ...] [--from URL|DIR] [--to DIR]``
    Download (or copy) the missing data files and verify them (:func:`navbook.fetch.fetch`).
``navbook import SETUP|EXPERIMENT [--start N] [--steps M] [--json]``
    The steps the importer reads (a summary, or with ``--json`` a JSON list with one
    object ``{"step": k, "sensors": {"1": [reading, ...], ...}}`` per step).
``navbook slam SETUP|EXPERIMENT [--start N] [--steps M] [--compat] [--set KEY=VALUE]...``
``[--save-map MAP.json] [--history STEPS.csv] [--plot MAP.png [--infinite]] [--quiet]``
    EKF-SLAM with NNSF (:func:`navbook.slam.run_slam`), a progress bar on stderr and a
    summary. ``--plot`` draws the floor plan (:func:`navbook.plotting.draw_floor_plan`:
    observed segments, estimated path, robot); ``--infinite`` adds the infinite lines.
    ``--method graph`` (:func:`navbook.graphslam.run_graph_slam`) or ``--method fastslam
    [--particles N] [--seed S]`` (:func:`navbook.fastslam.run_fastslam`) write the same
    map JSON and history columns.
    ``--manage`` turns on feature management (:mod:`navbook.management`),
    ``--associate nnsf|jcbb|labels`` picks the data association, ``--fej`` the
    first-estimates Jacobian EKF (:mod:`navbook.fej`).
``navbook rawdata SETUP|EXPERIMENT [--start N] [--steps M] --plot RAW.png``
    The raw data as the toolbox's ``drawrawdata`` draws them; needs only the encoders.
``navbook grade [PATH] [-o results.json] [-e KEY]... [--batch] [--seed N] [--list]``
    The exercise autograder (:mod:`navbook.grading`); the submission runs sandboxed.
    ``--gradescope OUT.zip`` writes a Gradescope autograder bundle; ``--unsandboxed``
    lets ``--batch`` and the bundle grade where no sandbox is available.

Adding a subcommand
-------------------
Write one function ``_add_<name>(subparsers)`` decorated with :func:`subcommand`; it
registers its parser and sets ``handler`` (a function ``args -> int`` exit status)::

    @subcommand
    def _add_hello(subparsers):
        p = subparsers.add_parser("hello", help="say hello")
        p.add_argument("--name", default="world")
        p.set_defaults(handler=lambda args: print(f"hello {args.name}") or 0)

:func:`main` turns a :class:`navbook.io.NavbookInputError` (or a missing input file) into
one line ``navbook: error: ...`` on stderr and exit status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

from navbook.io.errors import NavbookInputError

__all__ = ["main", "build_parser", "subcommand", "load_experiment"]

_REGISTRY: list[Callable[[argparse._SubParsersAction], None]] = []


def subcommand(fn: Callable[[argparse._SubParsersAction], None]):
    """Register a function that adds one subcommand parser (see the module docstring)."""
    _REGISTRY.append(fn)
    return fn


def _datasets():
    """:mod:`navbook.datasets`, with the simulated experiments (``sim-*``) registered."""
    import navbook.sim  # noqa: F401 - registers its sim-* names with navbook.datasets
    from navbook import datasets

    return datasets


def load_experiment(spec: str, *, root: str | None = None):
    """An :class:`~navbook.io.Experiment` from a setup file path or an experiment name.

    ``spec`` is taken as a file when it exists or ends in ``.m``/``.toml``, else as a
    name from :data:`navbook.datasets.DATASETS` or a simulated one (``sim-beacons``).
    """
    from navbook.io import read_setup

    datasets = _datasets()
    p = Path(spec)
    if p.exists() or p.suffix.lower() in (".m", ".toml"):
        return read_setup(p)
    return datasets.load(spec, root=root)


#: The simulated experiments (:data:`navbook.sim.SIM_DATASETS`, not imported for --help:
#: tests/test_cli_io.py checks the two agree).
SIM_NAMES = ("sim-corridor", "sim-beacons")


def _experiment_names() -> str:
    """The experiment names for the help texts: the CAS ones and the simulated ones."""
    from navbook.datasets import DATASETS

    return (", ".join(DATASETS) + " (the CAS data, 'navbook datasets fetch'); "
            + ", ".join(SIM_NAMES) + " (simulated, no download)")


def _add_experiment_args(p: argparse.ArgumentParser) -> None:
    """The arguments every per-experiment subcommand shares."""
    p.add_argument("experiment", help="setup file (.m or .toml) or experiment name: "
                   + _experiment_names())
    p.add_argument("--start", type=int, default=1, help="first step (skip START-1 steps)")
    p.add_argument("--steps", type=int, default=None, help="at most this many steps")
    p.add_argument("--root", help="data folder for experiment names")


def _check_steps(args: argparse.Namespace) -> None:
    if args.start < 1:
        raise NavbookInputError(f"--start must be >= 1, got {args.start}")
    if args.steps is not None and args.steps < 0:
        raise NavbookInputError(f"--steps must be >= 0, got {args.steps}")


# ---------------------------------------------------------------------------- datasets


@subcommand
def _add_datasets(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "datasets", help="list the CAS experiments and the state of their files; fetch them",
        description="List the CAS experiments (setup file, data files present and verified, "
        "the number of steps the data provide) and every data file: verified, modified, "
        "unverified or missing, and where it was found. The data folder is the first that "
        "exists of: --root, $NAVBOOK_DATA, the repository's data/cas/ (in a checkout), the "
        "user data folder. 'navbook datasets fetch' downloads the missing files and verifies "
        "them; 'navbook datasets fetch --from DIR' copies them from a folder (offline).",
        usage="navbook datasets [-h] [--root DIR] [--no-steps]\n"
              "       navbook datasets fetch [NAME ...] [--from URL|DIR] [--to DIR] [--book]",
    )
    p.add_argument("--root", metavar="DIR", help="data folder (default: the lookup above)")
    p.add_argument("--no-steps", action="store_true", help="do not count steps (faster)")
    p.set_defaults(handler=_cmd_datasets)
    sub = p.add_subparsers(title="actions (optional)", metavar="fetch")
    f = sub.add_parser(
        "fetch", help="download the missing data files and verify them",
        prog="navbook datasets fetch",
        description="Download (or copy) the CAS toolbox's data files that are missing and "
        "verify each against the hashes navbook records (navbook/data/SHA256SUMS and "
        "GITBLOBSUMS) before it is kept: written "
        "to a temporary name, verified, renamed; a file that fails is deleted and the others "
        "are kept. Files already in place and verified are not downloaded again.",
        epilog="Exit status: 0 when every requested file is verified in place; 3 (partial) "
        "when the source lacks some files (e.g. a copy without atrium/atrium.scn) and every "
        "other file is verified and kept, each absent file named with what it is needed "
        "for; 2 for any other failure. Offline: 'navbook datasets fetch --from DIR' with a "
        "folder holding atrium/ bakery/ sjursflat/ testdata/.",
    )
    f.add_argument("names", nargs="*", metavar="NAME",
                   help="experiments (bakery1, atrium, ...) or files (bakery/bakery1map.tif); "
                   "default: all files")
    f.add_argument("--from", dest="source", metavar="URL|DIR",
                   help="base URL with the layout <folder>/<file>, or a local folder with that "
                   "layout (default: $NAVBOOK_DATA_URL, else the toolbox's data folder on "
                   "GitHub, MichaelBeechan/SLAM-for-Matlab at a pinned commit)")
    f.add_argument("--to", dest="dest", metavar="DIR",
                   help="data folder to fill (default: $NAVBOOK_DATA, else the repository's "
                   "data/cas/ when it exists, else the user data folder)")
    f.add_argument("--retries", type=int, default=2,
                   help="further attempts per file after a network error (default 2)")
    f.add_argument("--no-progress", action="store_true", help="no progress bars")
    f.add_argument("--book", action="store_true",
                   help="the files the book needs (all but atrium/atrium.scn); what "
                   "'make book' runs: nothing is fetched when they are all verified in place")
    f.add_argument("--quiet", action="store_true", help="no line per file, only the summary")
    f.set_defaults(handler=_cmd_datasets_fetch)


def _cmd_datasets(args: argparse.Namespace) -> int:
    from navbook import datasets

    rows = datasets.status(args.root, count=not args.no_steps)
    tried = datasets.lookup_order(args.root)
    found = next(((p, why) for p, why in tried if p.is_dir()), None)
    print("data folder: " + (f"{found[0]} ({found[1]})" if found else
                             "none found; 'navbook datasets fetch' downloads the data, "
                             "'navbook datasets fetch --from DIR' copies them from a folder "
                             "(offline)"))
    print("looked in: " + "; ".join(f"{why}: {p}" + ("" if p.is_dir() else " (absent)")
                                    for p, why in tried))
    table = []
    for st in rows:
        ds = st.dataset
        n = len(ds.all_files)
        notes = []
        if st.missing:
            notes.append("missing: " + ", ".join(st.missing))
        if st.unverified:
            notes.append("unknown checksum: " + ", ".join(st.unverified))
        if st.bad:
            notes.append("CHECKSUM MISMATCH: " + ", ".join(st.bad))
        if st.error:
            notes.append(st.error)
        ref = ds.reference_steps
        if ref is not None and st.steps is not None and st.steps != ref:
            notes.append(f"reference run uses {ds.reference_steps}")
        table.append((
            ds.name,
            f"{ds.folder}/{ds.setup}" if ds.setup else "(built in code)",
            f"{len(st.present)}/{n}",
            f"{len(st.verified)}/{n}",
            "-" if st.steps is None else str(st.steps),
            "; ".join(notes),
        ))
    _print_table(("experiment", "setup file", "files present", "verified", "steps", "notes"),
                 table)
    print()
    files = datasets.file_status(args.root)
    _print_table(("file", "state", "where"), [
        (f.rel, f.state, (str(f.path) if f.path else "-") + (f" ({f.detail})" if f.detail else ""))
        for f in files])
    counts = {s: sum(f.state == s for f in files) for s in ("verified", "missing")}
    print(f"{len(files)} files: {counts['verified']} verified, {counts['missing']} missing, "
          f"{len(files) - counts['verified'] - counts['missing']} other"
          + ("; 'navbook datasets fetch' gets the missing ones" if counts["missing"] else ""))
    from navbook.sim import SIM_DATASETS, cache_dir

    print(f"simulated (navbook.sim, generated on first use into {cache_dir()}/sim, "
          "no download): " + ", ".join(f"{k} (world {w})" for k, (w, _) in
                                       SIM_DATASETS.items()))
    return 0


def _print_table(head: tuple[str, ...], table: list[tuple[str, ...]]) -> None:
    widths = [max(len(r[i]) for r in (head, *table)) for i in range(len(head))]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    print(line.format(*head).rstrip())
    print(line.format(*("-" * w for w in widths)).rstrip())
    for r in table:
        print(line.format(*r).rstrip())


def _cmd_datasets_fetch(args: argparse.Namespace) -> int:
    from navbook import fetch

    names = [*args.names, *(fetch.book_files() if args.book else ())]
    rels = fetch.files_for(names)  # an unknown name fails here, before any output
    dest, why = (Path(args.dest), "--to") if args.dest else fetch.default_destination()
    source = args.source or fetch.default_source()
    n = len(rels)
    if not args.quiet and rels:
        print(f"fetching {n} file{'s' if n != 1 else ''} from {source}\ninto {dest} ({why})",
              flush=True)
    try:
        report = fetch.fetch(names, source=source, dest=dest, retries=args.retries,
                             progressbar=not args.no_progress and sys.stderr.isatty(),
                             log=None if args.quiet else lambda line: print(line, flush=True))
    except fetch.DatasetFetchIncomplete as e:
        print(f"navbook: partial: {' '.join(str(e).split())}", file=sys.stderr)
        return fetch.EXIT_PARTIAL
    got, had = len(report.fetched), len(report.present)
    print(f"{got} fetched, {had} already present: "
          + (f"the file is verified in {dest}" if n == 1 else
             f"all {n} files are verified in {dest}"))
    return 0


# ------------------------------------------------------------------------------ import


@subcommand
def _add_import(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "import", help="show the steps the data importer reads",
        description="Read an experiment's data files step by step (master-sensor rule) and "
        "print the readings: a summary per step, or with --json a JSON list with one object "
        '{"step": k, "sensors": {"1": [reading, ...], ...}} per step.',
    )
    _add_experiment_args(p)
    p.add_argument("--json", action="store_true", help="print the readings as JSON")
    p.set_defaults(handler=_cmd_import)


def _cmd_import(args: argparse.Namespace) -> int:
    from navbook.io import iter_steps

    _check_steps(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp = load_experiment(args.experiment, root=args.root)
    for w in caught:
        print(f"navbook: note: {w.message}", file=sys.stderr)
    it = iter_steps(exp, start=args.start, steps=args.steps)
    if args.json:
        out = sys.stdout
        out.write("[")
        first = True
        for step in it:
            out.write("\n" if first else ",\n")
            out.write(json.dumps(step.as_dict(), separators=(", ", ": ")))
            first = False
        out.write("\n]\n" if not first else "]\n")
    else:
        print(exp.summary())
        for step in it:
            counts = ", ".join(f"sensor {s}: {step.count(s)}" for s in exp.sensors)
            print(f"step {step.k}: t = {step.time:g}; readings {counts}")
    if it.eof is not None:
        k, sid = it.eof
        print(
            f"navbook: note: end of file of sensor {sid} ({exp.sensors[sid].datafile.name}) "
            f"at step {k}; {it.returned} steps returned",
            file=sys.stderr,
        )
    return 0


# ------------------------------------------------------------------------ slam, rawdata


def _experiment_unchecked(spec: str, root: str | None = None):
    """The experiment's settings without requiring its data files (for rawdata and for
    naming a missing file before a SLAM run)."""
    from navbook.io import read_setup

    datasets = _datasets()
    p = Path(spec)
    if p.exists() or p.suffix.lower() in (".m", ".toml"):
        return read_setup(p, check_files=False)
    ds = datasets.DATASETS.get(spec) or datasets.DATASETS.get(spec.lower())
    if ds is None or ds.setup is None:
        return datasets.load(spec, root=root)
    exp = read_setup(datasets.data_root(root) / ds.folder / ds.setup, check_files=False)
    exp.name = ds.name
    return exp


def _missing_observation_files(exp) -> list[Path]:
    """Data files of sensors other than the odometry's (the encoders, sensor 1 for
    ``robotdd``) that do not exist.

    Raises
    ------
    DataFileError
        For a file that exists but cannot be read as one (a folder, a FIFO, a device,
        no permission): that is not a missing file.
    """
    from navbook.io.errors import DataFileError
    from navbook.io.setup import _file_problem
    from navbook.robots import odometry_sensor

    missing = []
    odo = odometry_sensor(exp)
    for i, s in sorted(exp.sensors.items()):
        if i == odo:
            continue
        problem = _file_problem(s.datafile)
        if problem == "not found":
            missing.append(Path(s.datafile))
        elif problem is not None:
            raise DataFileError(f"{problem} (params.sensor{i}.datafile)", file=s.datafile)
    return missing


def _parse_set(items: Sequence[str]) -> dict:
    """``KEY=VALUE`` pairs; values in the setup files' syntax (``0.99``, ``[0;0;0]``,
    ``'extractlines'``), a bare word is a string."""
    from navbook.io.matlab import parse_matlab_setup

    out: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise NavbookInputError(f"--set {item!r}: expected KEY=VALUE, e.g. alpha=0.99")
        try:
            value = parse_matlab_setup(f"params.v = {text};", "--set").fields["v"]
        except NavbookInputError:
            value = text.strip()
        out[key] = value
    return out


class _Outputs:
    """The output files of one command: checked before any work is done, written to
    temporary files, and renamed into place only when all of them were written — so a
    failure leaves nothing half-written, neither a partial file nor a partial set."""

    def __init__(self) -> None:
        self._items: list[tuple[str, Path, Callable[[Path], object]]] = []

    @staticmethod
    def check_distinct(*outputs: tuple[str, Path | None]) -> None:
        """Raise NavbookInputError now if two options name the same file."""
        seen: dict[Path, str] = {}
        for option, path in outputs:
            if path is None:
                continue
            key = Path(os.path.abspath(path))
            if key in seen:
                raise NavbookInputError(
                    f"{option} {path}: the same file as {seen[key]}; give each output its "
                    "own file")
            seen[key] = option

    @staticmethod
    def check(option: str, path: Path | None, *, figure: bool = False) -> None:
        """Raise NavbookInputError now if ``path`` cannot be written later."""
        if path is None:
            return
        parent = path.parent if str(path.parent) else Path(".")
        if path.is_dir():
            raise NavbookInputError(f"{option} {path}: is a folder, not a file")
        if path.exists() and not path.is_file():
            # outputs are written to a temporary file and renamed into place: over a
            # device such as /dev/null (as root) that rename would replace the device
            raise NavbookInputError(f"{option} {path}: is not a regular file (a device or a "
                                    "FIFO); give the name of a file to write")
        if not parent.is_dir():
            raise NavbookInputError(f"{option} {path}: folder {parent} does not exist")
        if not os.access(parent, os.W_OK):
            raise NavbookInputError(f"{option} {path}: folder {parent} is not writable")
        if figure:
            from matplotlib.backend_bases import FigureCanvasBase

            kinds = FigureCanvasBase.get_supported_filetypes()
            fmt = path.suffix.lstrip(".").lower()
            if fmt not in kinds:
                raise NavbookInputError(
                    f"{option} {path}: unknown figure format {fmt!r}; use one of "
                    + ", ".join(sorted(kinds)))

    def add(self, option: str, path: Path, write: Callable[[Path], object]) -> None:
        self._items.append((option, path, write))

    #: What each option writes, for :meth:`say_where`.
    WHAT = {"--save-map": "map", "--history": "history", "--plot": "figure"}

    def say_where(self) -> None:
        """One line on stdout per file written: ``figure written to map.png``."""
        for option, path, _ in self._items:
            print(f"{self.WHAT.get(option, option)} written to {path}")

    def commit(self) -> None:
        done: list[tuple[Path, Path]] = []
        placed: list[Path] = []
        try:
            for k, (option, path, write) in enumerate(self._items):
                tmp = path.with_name(f".{os.getpid()}.{k}.{path.name}.part")
                done.append((tmp, path))
                try:
                    write(tmp)
                except OSError as e:
                    raise NavbookInputError(f"{option} {path}: {e.strerror or e}") from None
            for tmp, path in done:
                tmp.replace(path)
                placed.append(path)
            placed = []
        finally:
            for tmp, _ in done:
                if tmp.exists():
                    tmp.unlink()
            for path in placed:  # a rename failed: no partial set of outputs either
                path.unlink(missing_ok=True)


def _figure_writer(fig) -> Callable[[Path], object]:
    def write(tmp: Path, _fig=fig) -> None:
        # the format comes from the final name (the temporary one ends in .part)
        fmt = tmp.name.removesuffix(".part").rsplit(".", 1)[-1].lower()
        _fig.savefig(tmp, format=fmt, dpi=150)
    return write


@subcommand
def _add_slam(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "slam", help="build a stochastic map (EKF-SLAM with NNSF)",
        description="Run EKF-SLAM with nearest-neighbour matching on an experiment (the "
        "toolbox's slam): prints a progress bar on stderr (on a terminal) and a summary; "
        "optionally saves the map, the per-step history and a figure of the map, and says "
        "where. Experiments: " + _experiment_names() + ".",
    )
    _add_experiment_args(p)
    p.add_argument("--compat", action="store_true",
                   help="reproduce the original's odometry quirks (matches its results)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="replace a setup parameter, e.g. --set alpha=0.99 (repeatable)")
    p.add_argument("--allow-new", action="store_true",
                   help="with --set: accept fields the setup file does not have (your own)")
    p.add_argument("--save-map", type=Path, metavar="MAP.json", help="write the final map")
    p.add_argument("--history", type=Path, metavar="STEPS.csv",
                   help="write one row per step (counts, updated robot pose and covariance)")
    p.add_argument("--plot", type=Path, metavar="MAP.png",
                   help="draw the final map as a floor plan: the observed segments of every "
                   "line, the estimated path and the robot")
    p.add_argument("--infinite", action="store_true",
                   help="with --plot: also draw the infinite lines (the filter's state), faint")
    p.add_argument("--segments", action="store_true",
                   help=argparse.SUPPRESS)  # the default since the floor plan; kept for old scripts
    p.add_argument("--filterpy", action="store_true",
                   help="perform every EKF update through filterpy (a cross-check)")
    p.add_argument("--manage", action="store_true",
                   help="feature management (navbook.management): a wider gate for new "
                   "features, tentative features, merging of duplicates")
    p.add_argument("--associate", choices=("nnsf", "jcbb", "labels"), default=None,
                   help="data association: nnsf (default), jcbb (joint compatibility) or "
                   "labels (a simulated experiment's known association)")
    p.add_argument("--fej", action="store_true",
                   help="first-estimates Jacobian EKF (navbook.fej)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.add_argument("--method", choices=("ekf", "graph", "fastslam"), default="ekf",
                   help="ekf (default), graph (graph SLAM over the EKF's pairings, "
                   "Levenberg-Marquardt) or fastslam (FastSLAM 1.0); every method writes the "
                   "same map JSON and history columns")
    p.add_argument("--particles", type=int, default=100, metavar="N",
                   help="with --method fastslam: number of particles (default 100)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="with --method fastslam: seed of the random generator (default 0)")
    p.set_defaults(handler=_cmd_slam)


def _cmd_slam(args: argparse.Namespace) -> int:
    from navbook.slam import run_slam

    _check_steps(args)
    _Outputs.check("--save-map", args.save_map)
    _Outputs.check("--history", args.history)
    _Outputs.check("--plot", args.plot, figure=True)
    _Outputs.check_distinct(("--save-map", args.save_map), ("--history", args.history),
                            ("--plot", args.plot))
    overrides = _parse_set(args.set)
    unchecked = _experiment_unchecked(args.experiment, args.root)
    missing = _missing_observation_files(unchecked)
    if missing:
        from navbook.io.errors import excerpt

        f = missing[0]
        raise NavbookInputError(
            f"{excerpt(f.name)} is missing: SLAM needs it; put it at {excerpt(f, 200)} (it is "
            "not in every copy of the CAS toolbox data, see the README); "
            f"'navbook rawdata {excerpt(args.experiment, 200)}' replays the odometry from the "
            "encoder file alone"
            + (f"; 'navbook datasets fetch {unchecked.name}' gets the file"
               if unchecked.name in _datasets().DATASETS else ""))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp = load_experiment(args.experiment, root=args.root)
    for w in caught:
        print(f"navbook: note: {w.message}", file=sys.stderr)
    if overrides:
        exp = exp.with_overrides(overrides, allow_new=args.allow_new)  # validated now
    from navbook.slam import check_slam

    check_slam(exp)
    if args.method != "ekf":
        return _cmd_slam_other(args, exp)
    bar = None
    poses: list = []                     # the estimated path, for --plot

    if not args.quiet and sys.stderr.isatty():  # a bar only where someone watches it
        bar = _progress_bar(exp, args.start, args.steps)

    def on_step(res, m):
        if args.plot:
            poses.append(m.x[0:3].copy())
        if bar is not None:
            bar.update(1)
            bar.set_postfix(features=len(m), refresh=False)
    try:
        res = run_slam(exp, start=args.start, steps=args.steps, compat=args.compat,
                       on_step=on_step,
                       update="filterpy" if args.filterpy else "navbook",
                       **_slam_options(args))
    finally:
        if bar is not None:
            bar.close()
    out = _Outputs()
    if args.save_map:
        out.add("--save-map", args.save_map, res.map.save)
    if args.history:
        out.add("--history", args.history, res.write_history_csv)
    if args.plot:
        fig = _floor_plan_figure(res.map, poses, res.experiment, res.n_steps, args.infinite)
        out.add("--plot", args.plot, _figure_writer(fig))
    out.commit()
    if not args.quiet:
        print(res.summary())
    out.say_where()
    return 0


def _cmd_slam_other(args: argparse.Namespace, exp) -> int:
    """``navbook slam --method graph|fastslam``: the same outputs as EKF-SLAM's."""
    ekf_only = [flag for flag, on in (("--compat", args.compat), ("--filterpy", args.filterpy),
                                      ("--manage", getattr(args, "manage", False)),
                                      ("--fej", getattr(args, "fej", False)),
                                      ("--associate", getattr(args, "associate", None)))
                if on]
    if ekf_only:
        raise NavbookInputError(f"{ekf_only[0]} is a setting of EKF-SLAM only, not of "
                                f"--method {args.method}")
    if args.method == "graph":
        from navbook.graphslam import run_graph_slam

        res = run_graph_slam(exp, start=args.start, steps=args.steps)
    else:
        if args.particles < 1:
            raise NavbookInputError(f"--particles must be >= 1, got {args.particles}")
        import numpy as np

        from navbook.fastslam import run_fastslam

        res = run_fastslam(exp, start=args.start, steps=args.steps,
                           particles=args.particles, rng=np.random.default_rng(args.seed))
    out = _Outputs()
    if args.save_map:
        out.add("--save-map", args.save_map, res.map.save)
    if args.history:
        out.add("--history", args.history, res.write_history_csv)
    if args.plot:
        poses = list(res.history_array()[:, 4:7])
        fig = _floor_plan_figure(res.map, poses, res.experiment, res.n_steps, args.infinite)
        out.add("--plot", args.plot, _figure_writer(fig))
    out.commit()
    if not args.quiet:
        print(res.summary())
    return 0


def _slam_options(args: argparse.Namespace) -> dict:
    """run_slam's keywords of --manage, --associate and --fej (none when not given)."""
    import navbook.sim  # noqa: F401 - registers jcbb, labels and the management hooks

    out: dict = {}
    if getattr(args, "manage", False):
        out["manage"] = True
    if getattr(args, "associate", None):
        out["associate"] = args.associate
    if getattr(args, "fej", False):
        out["jacobians"] = "first-estimates"
    return out


def _progress_bar(exp, start: int, steps: int | None):
    """The slam progress bar on stderr: its total is the number of steps the run will take
    (counted from the data files), and it stays as a one-line summary when done."""
    from tqdm import tqdm

    from navbook.io import count_steps

    try:
        total: int | None = max(0, count_steps(exp) - (start - 1))
    except NavbookInputError:  # the run itself reports what is wrong with the data
        total = None
    if steps is not None:
        total = steps if total is None else min(total, steps)
    return tqdm(total=total, unit="step", file=sys.stderr, desc="slam", dynamic_ncols=True,
                leave=True)


def _floor_plan_figure(m, poses, experiment, n_steps: int, infinite: bool = False):
    """The figure of ``navbook slam --plot``: :func:`navbook.plotting.draw_floor_plan`."""
    import numpy as np
    from matplotlib.figure import Figure

    from navbook.plotting import draw_floor_plan

    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot()
    axisvec = getattr(experiment.params, "axisvec", None)
    path = np.asarray(poses, dtype=float).reshape(-1, 3) if len(poses) else None
    where = experiment.path.name if experiment.path else experiment.name
    draw_floor_plan(m, path, ax=ax, infinite=infinite, axisvec=axisvec,
                    title=f"{where}: {len(m)} features after {n_steps} steps")
    return fig


@subcommand
def _add_rawdata(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "rawdata", help="draw an experiment's raw data (odometry path, scans, beacons)",
        description="Draw the raw data as the toolbox's drawrawdata does: the odometry "
        "path with the robot every 50 readings, scans and beacons in the world frame. "
        "Works with the encoder file alone (e.g. atrium without atrium.scn).",
    )
    _add_experiment_args(p)
    p.add_argument("--plot", type=Path, required=True, metavar="RAW.png",
                   help="where to write the figure")
    p.set_defaults(handler=_cmd_rawdata)


def _cmd_rawdata(args: argparse.Namespace) -> int:
    from matplotlib.figure import Figure

    from navbook.plotting import draw_raw_data

    _check_steps(args)
    _Outputs.check("--plot", args.plot, figure=True)
    from navbook.io.errors import DataFileError
    from navbook.io.setup import _file_problem
    from navbook.robots import odometry_sensor, robot_problems

    exp = _experiment_unchecked(args.experiment, args.root)
    sid = odometry_sensor(exp)
    enc = exp.sensors[sid]
    problem = _file_problem(enc.datafile)
    if problem is not None:
        raise DataFileError(f"{problem} (the encoder file, params.sensor{sid}.datafile)",
                            file=enc.datafile)
    # what rawdata needs of SLAM's prerequisites: the robot model and its odometry sensor
    for pr in robot_problems(exp, replay=True):
        raise pr
    missing = _missing_observation_files(exp)
    fig = Figure(figsize=(8, 7))
    ax = fig.add_subplot()
    drawn = draw_raw_data(exp, start=args.start, steps=args.steps, ax=ax)
    what = "odometry only: " + ", ".join(f.name for f in missing) + " missing" if missing \
        else "odometry, scans and beacons"
    name = exp.path.name if exp.path is not None else exp.name
    ax.set_title(f"{name}: raw data ({what})")
    out = _Outputs()
    out.add("--plot", args.plot, _figure_writer(fig))
    out.commit()
    n = len(drawn["poses"])
    print(f"{name}: {n} odometry poses drawn ({what}); figure written to {args.plot}")
    return 0


@subcommand
def _add_grade(subparsers: argparse._SubParsersAction) -> None:
    from navbook.grading import add_arguments, run

    p = subparsers.add_parser(
        "grade", help="grade exercises (a student's folder, one file, or --batch)",
        description="Grade the exercises in PATH against navbook: a score table with a "
        "message per failed check, and a Gradescope-style results.json. The submission "
        "runs in a sandboxed worker (bubblewrap, else an unprivileged uid, else a plain "
        "process) that only receives inputs and returns plain data.",
    )
    add_arguments(p)
    p.set_defaults(handler=run)


@subcommand
def _add_project(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "project", help="measure a part-end project (navbook.grading.projects)",
        description="The measured part of a part-end project: p1_building (a folder "
        "with building.json and an optional project.toml) or p2_tuning (a folder with "
        "tuning.toml). Only data is read; the rest of the rubric is an instructor's.",
    )
    p.add_argument("project", nargs="?", metavar="PROJECT",
                   help="p1_building or p2_tuning (--list shows them)")
    p.add_argument("folder", nargs="?", type=Path, metavar="FOLDER")
    p.add_argument("-o", "--output", type=Path, metavar="RESULTS.json",
                   help="also write a Gradescope-style results file")
    p.add_argument("--list", action="store_true", help="list the measured projects")
    p.add_argument("--root", help="data folder of the real datasets (p2_tuning)")
    p.set_defaults(handler=_cmd_project)


def _cmd_project(args: argparse.Namespace) -> int:
    from navbook.grading.projects import PROJECTS, check_project

    if args.list or args.project is None:
        for name, (title, _) in PROJECTS.items():
            print(f"{name:12s} {title}")
        return 0 if args.list else 2
    if args.folder is None:
        raise NavbookInputError("give the submission's FOLDER after the project's name")
    if not args.folder.is_dir():
        raise NavbookInputError(f"{args.folder}: is not a folder")
    _Outputs.check("--output", args.output)
    kw = {"root": args.root} if args.project == "p2_tuning" else {}
    rep = check_project(args.project, args.folder, **kw)
    print(rep.table())
    if args.output:
        out = _Outputs()
        out.add("--output", args.output,
                lambda tmp: tmp.write_text(json.dumps(rep.to_json(), indent=1) + "\n",
                                           encoding="utf-8"))
        out.commit()
        print(f"wrote {args.output}")
    return 0


@subcommand
def _add_exercises(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "exercises", help="get the exercises (stubs and statements) to work on",
        description="Copy the exercise stubs (exNN_*.py, the files you edit) and their "
        "statement notebooks (exNN_*.ipynb) into a folder of your own; then "
        "'navbook grade DIR' grades them. Works from an installed navbook too.",
        usage="navbook exercises get [DIR] [--force]",
    )
    sub = p.add_subparsers(title="actions", metavar="get", required=True)
    g = sub.add_parser("get", prog="navbook exercises get",
                       help="copy the stubs and statement notebooks into DIR",
                       description="Copy the exercise stubs and statement notebooks into "
                       "DIR (default: exercises). Refuses when any of them is there already, "
                       "unless --force.")
    g.add_argument("dir", nargs="?", default="exercises", type=Path, metavar="DIR",
                   help="folder to copy them into (default: exercises, what 'navbook grade' "
                   "grades by default)")
    g.add_argument("--force", action="store_true",
                   help="overwrite exercise files already in DIR (your answers are lost)")
    g.set_defaults(handler=_cmd_exercises_get)


def _cmd_exercises_get(args: argparse.Namespace) -> int:
    from navbook.exercises import get

    files = get(args.dir, force=args.force)
    stubs = sum(f.suffix == ".py" for f in files)
    print(f"{stubs} exercise stubs and {len(files) - stubs} statement notebooks written to "
          f"{args.dir}; edit the stubs, then run 'navbook grade {args.dir}'")
    return 0


# ----------------------------------------------------- simulate, localize, consistency


@subcommand
def _add_simulate(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "simulate", help="simulate an experiment with ground truth (navbook.sim)",
        description="Drive a simulated differential-drive robot through a world's "
        "waypoints and write a complete experiment in the toolbox's format into DIR: "
        "setup file, .enc, .scn, .bcn (with beacons), truth.csv, world.json (the true "
        "features, --save-map format) and labels.csv (known data association).",
    )
    p.add_argument("dir", type=Path, metavar="DIR", help="output folder (new or empty)")
    p.add_argument("--world", required=True, metavar="NAME|FILE.json",
                   help="a shipped world (corridor, beacons) or a world JSON file")
    p.add_argument("--steps", type=int, default=None,
                   help="number of laser scans (default: drive the path once)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="replace a simulation parameter, e.g. --set stdrho=0.02 (repeatable)")
    p.set_defaults(handler=_cmd_simulate)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from navbook import sim

    if args.steps is not None and args.steps < 1:
        raise NavbookInputError(f"--steps must be >= 1, got {args.steps}")
    if args.dir.exists() and (not args.dir.is_dir() or any(args.dir.iterdir())):
        raise NavbookInputError(f"{args.dir}: exists and is not an empty folder")
    spec = args.world
    world = (sim.read_world(spec) if spec.lower().endswith(".json") or Path(spec).is_file()
             else sim.shipped_world(spec))
    cfg = sim.SimConfig().with_fields(_parse_set(args.set))
    run = sim.simulate(world, steps=args.steps, seed=args.seed, config=cfg)
    if run.note:
        print(f"navbook: note: {run.note}", file=sys.stderr)
    with _terminate_cleanly():
        setup = sim.write_experiment(run, args.dir, f"sim{world.name}")
    print(f"{run.n_steps} steps of world {world.name!r} (seed {args.seed}) written to "
          f"{args.dir}: {setup.name}, truth.csv, world.json, labels.csv")
    return 0


class _terminate_cleanly:
    """``with _terminate_cleanly():`` turns SIGTERM (``kill PID``) into ``SystemExit``
    inside the block, so that a writer's cleanup (``finally``, ``except``) runs."""

    def __enter__(self) -> None:
        import signal

        def stop(signum, frame):
            raise SystemExit(128 + signum)

        try:
            self.old = signal.signal(signal.SIGTERM, stop)
        except ValueError:                       # not the main thread
            self.old = None

    def __exit__(self, *exc) -> bool:
        import signal

        if self.old is not None:
            signal.signal(signal.SIGTERM, self.old)
        return False


@subcommand
def _add_localize(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "localize", help="EKF localization against a known map (navbook.localization)",
        description="Track the robot pose with an EKF against a fixed map (a --save-map "
        "JSON file): same odometry, extraction and NNSF matching as slam; unmatched "
        "observations are counted, not added.",
    )
    _add_experiment_args(p)
    p.add_argument("--map", type=Path, required=True, metavar="MAP.json",
                   help="the known map (navbook slam --save-map, or world.json)")
    p.add_argument("--compat", action="store_true",
                   help="reproduce the original's odometry quirks")
    p.add_argument("--filter", default="ekf", metavar="ekf|ukf|pf",
                   help="the filter: ekf (default), ukf (navbook.ukf) or pf (Monte Carlo "
                   "localization, navbook.mcl)")
    p.add_argument("--particles", type=int, default=None, metavar="N",
                   help="pf: number of particles (default 1000)")
    p.add_argument("--seed", type=int, default=0, help="pf: random seed (default 0)")
    p.add_argument("--global", dest="global_localization", action="store_true",
                   help="pf: start from particles uniform over the map (unknown start)")
    p.add_argument("--augmented", action="store_true",
                   help="pf: augmented MCL, inject random particles when the likelihood "
                   "drops (the kidnapped robot)")
    p.add_argument("--history", type=Path, metavar="STEPS.csv",
                   help="write one row per step (the format of navbook slam --history)")
    p.add_argument("--plot", type=Path, metavar="MAP.png",
                   help="draw the map and the localized path (pf: and the particles at a "
                   "few steps)")
    p.add_argument("--quiet", action="store_true", help="no summary")
    p.set_defaults(handler=_cmd_localize)


def _localize_options(args: argparse.Namespace) -> dict:
    from navbook.registry import Registry

    pf = Registry.key(args.filter) == "pf"
    for flag, given in (("--particles", args.particles is not None),
                        ("--global", args.global_localization),
                        ("--augmented", args.augmented)):
        if given and not pf:
            raise NavbookInputError(f"{flag} needs --filter pf")
    if args.particles is not None and args.particles < 2:
        raise NavbookInputError(f"--particles must be >= 2, got {args.particles}")
    if args.compat and Registry.key(args.filter) != "ekf":
        raise NavbookInputError("--compat is the EKF's (the original's odometry "
                                "linearisation); drop it for --filter "
                                f"{Registry.key(args.filter)}")
    opts: dict = {}
    if args.particles is not None:
        opts["particles"] = args.particles
    if args.global_localization:
        opts["global_localization"] = True
    if args.augmented:
        opts["augmented"] = True
    return opts


def _cmd_localize(args: argparse.Namespace) -> int:
    import numpy as np

    import navbook.mcl  # noqa: F401 - registers --filter pf
    import navbook.ukf  # noqa: F401 - registers --filter ukf
    from navbook.localization import load_map, run_localization

    _check_steps(args)
    opts = _localize_options(args)
    _Outputs.check("--history", args.history)
    _Outputs.check("--plot", args.plot, figure=True)
    fixed = load_map(args.map)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp = load_experiment(args.experiment, root=args.root)
    for w in caught:
        print(f"navbook: note: {w.message}", file=sys.stderr)
    res = run_localization(exp, fixed, start=args.start, steps=args.steps,
                           compat=args.compat, filter=args.filter, options=opts,
                           rng=np.random.default_rng(args.seed))
    out = _Outputs()
    if args.history:
        out.add("--history", args.history, res.write_history_csv)
    if args.plot:
        from matplotlib.figure import Figure

        from navbook.plotting import draw_map

        fig = Figure(figsize=(8, 7))
        ax = fig.add_subplot()
        draw_map(fixed, ax=ax, axisvec=getattr(exp.params, "axisvec", None))
        if res.filter == "pf":
            from navbook.plotting import draw_particles

            draw_particles(res.history, ax=ax)
        P = res.poses()
        if len(P):
            ax.plot(P[:, 0], P[:, 1], "-", color="tab:blue", linewidth=1, label="localized")
            ax.legend(loc="upper right")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{exp.path.name if exp.path else exp.name}: localized "
                     f"{res.n_steps} steps against {len(fixed)} features")
        out.add("--plot", args.plot, _figure_writer(fig))
    out.commit()
    if not args.quiet:
        print(res.summary())
    out.say_where()
    return 0


@subcommand
def _add_consistency(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "consistency", help="NEES of a history against ground truth (navbook.consistency)",
        description="Compare a history CSV (navbook slam/localize --history) with a "
        "truth.csv (navbook simulate): mean NEES, the fraction of steps inside the 95 % "
        "chi-square bounds, and a verdict.",
    )
    p.add_argument("history", type=Path, metavar="HISTORY.csv")
    p.add_argument("truth", type=Path, metavar="TRUTH.csv")
    p.add_argument("--plot", type=Path, metavar="ERRORS.png",
                   help="draw the pose errors with their +-3 sigma bands")
    p.set_defaults(handler=_cmd_consistency)


def _cmd_consistency(args: argparse.Namespace) -> int:
    from navbook import consistency
    from navbook.sim import read_truth

    _Outputs.check("--plot", args.plot, figure=True)
    h = consistency.read_history(args.history)
    t = read_truth(args.truth)
    rep = consistency.check(h, args.truth)
    print(rep.summary())
    if args.plot:
        from matplotlib.figure import Figure

        from navbook.plotting import draw_error_bands

        pos = {int(k): i for i, k in enumerate(t[:, 0])}
        bands = consistency.error_bands(h.steps, h.x, h.C,
                                        t[[pos[int(k)] for k in h.steps], 2:5])
        fig = Figure(figsize=(7, 6))
        axes = fig.subplots(3, 1, sharex=True)
        draw_error_bands(bands, axes)
        axes[0].set_title(f"{args.history.name}: error and +-3 sigma "
                          f"(mean NEES {rep.mean_nees:.2f}, {rep.verdict})")
        out = _Outputs()
        out.add("--plot", args.plot, _figure_writer(fig))
        out.commit()
        out.say_where()
    return 0


# -------------------------------------------------------------------------------- main


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, like every navbook error."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"navbook: error: {_one_line(f'{self.prog}: {message}')} (see "
                  f"'{_one_line(self.prog)} --help')\n")


_EXAMPLES = """examples:
  navbook slam sim-corridor --plot runs/map.png      SLAM on simulated data, no download
  navbook datasets                                   which CAS data navbook found, and where
  navbook datasets fetch                             download and verify the CAS data
  navbook datasets fetch --from DIR                  copy them from a folder (offline)
  navbook slam bakery1 --plot runs/bakery1.png       SLAM on a CAS experiment
  navbook exercises get my-exercises                 the exercise stubs and statements
  navbook grade my-exercises                         grade them

'navbook COMMAND --help' describes each command."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    from navbook import __version__

    parser = _Parser(
        prog="navbook",
        description="navbook: the CAS Robot Navigation Toolbox re-created in Python.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=_EXAMPLES,
    )
    parser.add_argument("--version", action="version", version=f"navbook {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in _REGISTRY:
        add(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    from navbook.io.errors import short_message

    return short_message(exc)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``navbook`` command; returns the exit status (2 for bad input)."""
    saved = sys.stdout, sys.stderr
    _guard_streams()
    try:
        return _main(argv)
    finally:
        sys.stdout, sys.stderr = saved


class _Tolerant:
    """A standard stream whose failures (closed, broken pipe) do not stop a run: the
    first ``OSError`` or ``ValueError`` of ``write``/``flush`` switches it to
    ``os.devnull`` for good (issue 22: ``2>&-`` made the progress bar kill the run)."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def _fallback(self) -> None:
        self._stream = open(os.devnull, "w")  # noqa: SIM115 (lives as long as the run)

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except (OSError, ValueError):
            self._fallback()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except (OSError, ValueError):
            self._fallback()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _guard_streams() -> None:
    """Closed standard streams (``>&-``: Python sets them to ``None``) become
    ``os.devnull``; stderr (notes, errors, the progress bar) is made :class:`_Tolerant`.
    stdout stays as it is, so that a closed pipe still ends ``navbook import | head``."""
    if sys.stdout is None:
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
    if sys.stderr is None:
        sys.stderr = open(os.devnull, "w")  # noqa: SIM115
    if not isinstance(sys.stderr, _Tolerant):
        sys.stderr = _Tolerant(sys.stderr)


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors
        return int(e.code) if isinstance(e.code, int) else (0 if e.code is None else 2)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            status = int(handler(args) or 0)
            sys.stdout.flush()  # a closed pipe shows here, inside the try
        _report_warnings(caught)
        return status
    except BrokenPipeError:  # e.g. `navbook import ... --json | head`: exit quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout
        return 0
    except (NavbookInputError, FileNotFoundError) as e:
        _flush_quietly()
        print(f"navbook: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # an input that cannot be read (permissions, a folder, ...)
        _flush_quietly()
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"navbook: error: {_one_line(f'{where}{e.strerror or e}')}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("navbook: interrupted", file=sys.stderr)
        return 130


def _flush_quietly() -> None:
    try:
        sys.stdout.flush()
    except OSError:
        pass


def _report_warnings(caught: list) -> None:
    """Numerical warnings (numpy's RuntimeWarning) of a run as one note line, instead of
    Python's two lines per warning with a source path; other warnings one line each."""
    numeric = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    others = [w for w in caught if not issubclass(w.category, RuntimeWarning)]
    if numeric:
        first = _one_line(numeric[0].message)[:80]
        n = len(numeric)
        print(f"navbook: note: {n} numerical warning{'s' if n != 1 else ''} during the run "
              f"(first: {first}); the results may be unreliable", file=sys.stderr)
    for w in others[:3]:
        print(f"navbook: note: {_one_line(w.message)[:200]}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
