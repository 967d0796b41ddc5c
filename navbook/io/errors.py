"""Errors raised for bad user input: setup files, index strings, data files, datasets.

Every error is a :class:`NavbookInputError` (itself a :class:`ValueError`), carries the
attributes ``file``, ``line`` (1-based, or ``None``) and ``field`` (or ``None``), and has a
one-line message that starts with where the problem is, e.g.::

    setup file bakery1setup.m, line 66, field params.alpha: must be in (0, 1), got 1.5
"""

from __future__ import annotations

from os import PathLike

__all__ = [
    "excerpt",
    "short_message",
    "NavbookInputError",
    "SetupFileError",
    "IndexStringError",
    "DataFileError",
    "DatasetNotFoundError",
    "DatasetChecksumError",
]


#: Longest excerpt of user input an error message quotes (characters).
EXCERPT_LIMIT = 80


def excerpt(text: object, limit: int = EXCERPT_LIMIT) -> str:
    """A short, printable excerpt of user input for an error message.

    Non-printable characters (control characters, NUL, other non-printable code points)
    become ``?``; a text longer than ``limit`` keeps its start and end around ``...``. The
    result never exceeds ``limit`` characters, so a message cannot carry the content of a
    file the user pointed a setting at (``/etc/passwd``, ``/proc/self/environ``).
    """
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    s = str(text)
    if len(s) > 4 * limit:  # never scan a huge input
        s = s[: 2 * limit] + s[-limit:]
        long = True
    else:
        long = len(s) > limit
    s = "".join(c if c.isprintable() else "?" for c in s)
    if long or len(s) > limit:
        head = (limit - 5) * 2 // 3
        tail = limit - 5 - head
        s = s[:head] + " ... " + s[-tail:]
    return s


#: A run of non-blank characters longer than this in a message is taken for echoed input
#: and shortened to an :func:`excerpt` of :data:`EXCERPT_LIMIT` characters.
RUN_LIMIT = 120
#: Longest message (characters); the rest becomes `` ...``.
MESSAGE_LIMIT = 1000


def short_message(text: object) -> str:
    """A message made safe to print: one line, every run of non-blank characters longer
    than :data:`RUN_LIMIT` (a 3 000-character ``--root``, a 200 000-character key of a
    map file, a whole matrix) replaced by its :func:`excerpt`, at most
    :data:`MESSAGE_LIMIT` characters. The one helper every error message of navbook
    goes through (:class:`NavbookInputError`, the command line's handlers)."""
    s = str(text)
    if len(s) > 20 * MESSAGE_LIMIT:          # never split a huge text
        s = s[: 10 * MESSAGE_LIMIT] + " ... " + s[-MESSAGE_LIMIT:]
    words = s.split()
    out = " ".join(excerpt(w) if len(w) > RUN_LIMIT else w for w in words)
    if len(out) > MESSAGE_LIMIT:
        out = out[: MESSAGE_LIMIT - 4] + " ..."
    return out


def where(kind: str, file: str | PathLike | None, line: int | None, field: str | None) -> str:
    """Return the location prefix ``"<kind> <file>, line <n>, field <f>"`` of a message."""
    parts = []
    if file is not None:
        shown = excerpt(file, RUN_LIMIT)  # a file name is user input too
        parts.append(f"{kind} {shown}" if kind else shown)
    elif kind:
        parts.append(kind)
    if line is not None:
        parts.append(f"line {line}")
    if field is not None:
        parts.append(f"field {excerpt(field)}")     # a field name can be input too
    return ", ".join(parts)


class NavbookInputError(ValueError):
    """Bad user input (a setup file, an index string, a data file, a dataset).

    Parameters
    ----------
    message : str
        What is wrong (without the location).
    file : str or path-like, optional
        The file the problem is in.
    line : int, optional
        1-based line number in ``file``.
    field : str, optional
        The setup field concerned, e.g. ``"params.sensor2.indexstr"``.
    kind : str, optional
        Overrides the class's word for the file (``"setup file"``, ``"data file"``).
    """

    kind = ""

    def __init__(
        self,
        message: str,
        *,
        file: str | PathLike | None = None,
        line: int | None = None,
        field: str | None = None,
        kind: str | None = None,
    ) -> None:
        if kind is not None:
            self.kind = kind
        self.file = None if file is None else str(file)
        self.line = line
        self.field = field
        self.reason = message
        prefix = where(self.kind, self.file, line, field)
        text = f"{prefix}: {message}" if prefix else message
        super().__init__(short_message(text))


class SetupFileError(NavbookInputError):
    """A setup file (``*.m`` or ``*.toml``) that cannot be read or fails validation."""

    kind = "setup file"


class IndexStringError(SetupFileError):
    """An index string (``params.sensorN.indexstr``) that cannot be parsed or applied.

    Raised with ``kind="data file"`` when the string is fine but does not fit a line of
    a data file (an index beyond the end of the line, say).
    """

    kind = "setup file"


class DataFileError(NavbookInputError):
    """A sensor data file that is missing or malformed."""

    kind = "data file"


class DatasetNotFoundError(NavbookInputError):
    """A named dataset, or one of its files, is not available."""

    kind = "dataset"


class DatasetChecksumError(NavbookInputError):
    """A dataset file whose SHA-256 differs from the recorded checksum."""

    kind = "dataset file"
