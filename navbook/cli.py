"""The ``navbook`` command.

Subcommands
-----------
``navbook datasets``
    Table of the experiments: setup file, files present/verified, steps.
``navbook import SETUP|EXPERIMENT [--start N] [--steps M] [--json]``
    The steps the importer reads (a summary, or with ``--json`` a JSON list with one
    object ``{"step": k, "sensors": {"1": [reading, ...], ...}}`` per step).
``navbook slam SETUP|EXPERIMENT [--start N] [--steps M] [--compat] [--set KEY=VALUE]...``
``[--save-map MAP.json] [--history STEPS.csv] [--plot MAP.png] [--quiet]``
    EKF-SLAM with NNSF (:func:`navbook.slam.run_slam`), a progress bar on stderr and a
    summary.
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


def load_experiment(spec: str, *, root: str | None = None):
    """An :class:`~navbook.io.Experiment` from a setup file path or an experiment name.

    ``spec`` is taken as a file when it exists or ends in ``.m``/``.toml``, else as a
    name from :data:`navbook.datasets.DATASETS`.
    """
    from navbook import datasets
    from navbook.io import read_setup

    p = Path(spec)
    if p.exists() or p.suffix.lower() in (".m", ".toml"):
        return read_setup(p)
    return datasets.load(spec, root=root)


def _add_experiment_args(p: argparse.ArgumentParser) -> None:
    """The arguments every per-experiment subcommand shares."""
    p.add_argument("experiment", help="setup file (.m or .toml) or experiment name")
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
        "datasets", help="list the CAS experiments and the state of their files",
        description="List the CAS experiments: setup file, data files present and verified "
        "(SHA-256), and the number of steps the data provide.",
    )
    p.add_argument("--root", help="data folder (default: $NAVBOOK_DATA, else data/cas/)")
    p.add_argument("--no-steps", action="store_true", help="do not count steps (faster)")
    p.set_defaults(handler=_cmd_datasets)


def _cmd_datasets(args: argparse.Namespace) -> int:
    from navbook import datasets

    rows = datasets.status(args.root, count=not args.no_steps)
    try:
        root = str(datasets.data_root(args.root))
    except NavbookInputError as e:
        root = f"(none: {e})"
    print(f"data folder: {root}")
    head = ("experiment", "setup file", "files present", "verified", "steps", "notes")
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
    widths = [max(len(r[i]) for r in (head, *table)) for i in range(len(head))]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    print(line.format(*head).rstrip())
    print(line.format(*("-" * w for w in widths)).rstrip())
    for r in table:
        print(line.format(*r).rstrip())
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
    from navbook import datasets
    from navbook.io import read_setup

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
    """Data files of sensors other than the encoders (sensor 1) that do not exist."""
    return [Path(s.datafile) for i, s in sorted(exp.sensors.items())
            if i != 1 and not Path(s.datafile).is_file()]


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
    def check(option: str, path: Path | None, *, figure: bool = False) -> None:
        """Raise NavbookInputError now if ``path`` cannot be written later."""
        if path is None:
            return
        parent = path.parent if str(path.parent) else Path(".")
        if path.is_dir():
            raise NavbookInputError(f"{option} {path}: is a folder, not a file")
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

    def commit(self) -> None:
        done: list[tuple[Path, Path]] = []
        try:
            for option, path, write in self._items:
                tmp = path.with_name(f".{path.name}.part")
                done.append((tmp, path))
                try:
                    write(tmp)
                except OSError as e:
                    raise NavbookInputError(f"{option} {path}: {e.strerror or e}") from None
            for tmp, path in done:
                tmp.replace(path)
        finally:
            for tmp, _ in done:
                if tmp.exists():
                    tmp.unlink()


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
        "toolbox's slam): prints a progress bar on stderr and a summary; optionally saves "
        "the map, the per-step history and a figure of the map.",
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
    p.add_argument("--plot", type=Path, metavar="MAP.png", help="draw the final map")
    p.add_argument("--segments", action="store_true",
                   help="with --plot: draw lines as their observed segments (a floor plan)")
    p.add_argument("--filterpy", action="store_true",
                   help="perform every EKF update through filterpy (a cross-check)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(handler=_cmd_slam)


def _cmd_slam(args: argparse.Namespace) -> int:
    from navbook.slam import run_slam

    _check_steps(args)
    _Outputs.check("--save-map", args.save_map)
    _Outputs.check("--history", args.history)
    _Outputs.check("--plot", args.plot, figure=True)
    overrides = _parse_set(args.set)
    unchecked = _experiment_unchecked(args.experiment, args.root)
    missing = _missing_observation_files(unchecked)
    if missing:
        f = missing[0]
        raise NavbookInputError(
            f"{f.name} is missing: SLAM needs it; put it at {f} (it is not in every copy of "
            "the CAS toolbox data, see the README); "
            f"'navbook rawdata {args.experiment}' replays the odometry from the encoder "
            "file alone")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp = load_experiment(args.experiment, root=args.root)
    for w in caught:
        print(f"navbook: note: {w.message}", file=sys.stderr)
    if overrides:
        exp = exp.with_overrides(overrides, allow_new=args.allow_new)  # validated now
    exp.check_slam()
    bar = None
    on_step = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=args.steps, unit="step", file=sys.stderr, desc="slam",
                   dynamic_ncols=True, leave=False)

        def on_step(res, m):
            bar.update(1)
            bar.set_postfix(features=len(m), refresh=False)
    try:
        res = run_slam(exp, start=args.start, steps=args.steps, compat=args.compat,
                       on_step=on_step,
                       update="filterpy" if args.filterpy else "navbook")
    finally:
        if bar is not None:
            bar.close()
    out = _Outputs()
    if args.save_map:
        out.add("--save-map", args.save_map, res.map.save)
    if args.history:
        out.add("--history", args.history, res.write_history_csv)
    if args.plot:
        from matplotlib.figure import Figure

        from navbook.plotting import draw_map

        fig = Figure(figsize=(8, 7))
        ax = fig.add_subplot()
        axisvec = getattr(res.experiment.params, "axisvec", None)
        draw_map(res.map, ax=ax, axisvec=axisvec, segments=args.segments)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        where = res.experiment.path.name if res.experiment.path else res.experiment.name
        ax.set_title(f"{where}: {len(res.map)} features after {res.n_steps} steps")
        out.add("--plot", args.plot, _figure_writer(fig))
    out.commit()
    if not args.quiet:
        print(res.summary())
    return 0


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
    exp = _experiment_unchecked(args.experiment, args.root)
    if not Path(exp.sensors[1].datafile).is_file():
        raise NavbookInputError(f"encoder file {exp.sensors[1].datafile} not found")
    missing = _missing_observation_files(exp)
    fig = Figure(figsize=(8, 7))
    ax = fig.add_subplot()
    out = draw_raw_data(exp, start=args.start, steps=args.steps, ax=ax)
    what = "odometry only: " + ", ".join(f.name for f in missing) + " missing" if missing \
        else "odometry, scans and beacons"
    ax.set_title(f"{exp.path.name}: raw data ({what})")
    out = _Outputs()
    out.add("--plot", args.plot, _figure_writer(fig))
    out.commit()
    n = len(out["poses"]) if isinstance(out, dict) and "poses" in out else "?"
    print(f"{exp.path.name}: {n} odometry poses drawn ({what}); figure written to {args.plot}")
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


# -------------------------------------------------------------------------------- main


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, like every navbook error."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"navbook: error: {self.prog}: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    from navbook import __version__

    parser = _Parser(
        prog="navbook",
        description="navbook: the CAS Robot Navigation Toolbox re-created in Python.",
    )
    parser.add_argument("--version", action="version", version=f"navbook {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in _REGISTRY:
        add(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``navbook`` command; returns the exit status (2 for bad input)."""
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
        return int(handler(args) or 0)
    except (NavbookInputError, FileNotFoundError) as e:
        sys.stdout.flush()
        print(f"navbook: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # an input that cannot be read (permissions, a folder, ...)
        sys.stdout.flush()
        where = f"{e.filename}: " if getattr(e, "filename", None) else ""
        print(f"navbook: error: {where}{e.strerror or _one_line(e)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `navbook import ... --json | head`
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second error when Python flushes stdout
        return 0
    except KeyboardInterrupt:
        print("navbook: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
