"""The exercises a student works on: stubs (``exNN_*.py``) and statements (``exNN_*.ipynb``).

``navbook exercises get [DIR]`` runs :func:`get`: it copies them into ``DIR`` (default
``exercises/``, the folder ``navbook grade`` grades by default), so that a student who
installed navbook from a wheel, without a checkout of the repository, has them too.

Where they come from (:func:`source`)
    In a checkout of the repository (a ``pyproject.toml`` beside the package), its
    ``exercises/`` folder. In an installed package, the copy the build puts into the wheel
    as package data (``navbook/_exercises/``, written by ``setup.py``'s ``build_py`` from
    ``exercises/``; read through :mod:`importlib.resources`).

>>> from navbook.exercises import get, names
>>> names()[:2]                                          # doctest: +SKIP
['ex01_geometry.ipynb', 'ex01_geometry.py']
>>> get("my_exercises")                                   # doctest: +SKIP
[PosixPath('my_exercises/ex01_geometry.ipynb'), ...]
"""

from __future__ import annotations

import os
import re
import shutil
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from navbook.io.errors import NavbookInputError

__all__ = ["ExercisesError", "source", "names", "get", "PACKAGE_FOLDER"]

#: The folder of the package data the build writes (``setup.py``): ``navbook/_exercises``.
PACKAGE_FOLDER = "_exercises"
_FILE = re.compile(r"ex\d\d_[a-z0-9_]+\.(py|ipynb)")
_REPO = Path(__file__).resolve().parent.parent


class ExercisesError(NavbookInputError):
    """The exercises cannot be copied (files in the way, no copy in this installation)."""


def source() -> Traversable:
    """The folder holding the exercise stubs and statements (see the module docstring).

    Raises
    ------
    ExercisesError
        Neither a checkout's ``exercises/`` nor the package data exist (a broken install).
    """
    checkout = _REPO / "exercises"
    if (_REPO / "pyproject.toml").is_file() and checkout.is_dir():
        return checkout
    pkg = resources.files("navbook") / PACKAGE_FOLDER
    if pkg.is_dir():
        return pkg
    raise ExercisesError("this installation of navbook has no exercises (neither a "
                         f"checkout's exercises/ nor the package data navbook/{PACKAGE_FOLDER}"
                         "/); reinstall navbook from a wheel or sdist")


def names() -> list[str]:
    """The exercise files, sorted: ``["ex01_geometry.ipynb", "ex01_geometry.py", ...]``."""
    return sorted(f.name for f in source().iterdir() if f.is_file() and _FILE.fullmatch(f.name))


def get(dest: str | os.PathLike[str] = "exercises", *, force: bool = False) -> list[Path]:
    """Copy the exercise stubs and statement notebooks into ``dest``.

    Parameters
    ----------
    dest : path-like
        The folder to fill (created when missing; default ``exercises``, what
        ``navbook grade`` grades by default).
    force : bool
        Overwrite files already there (a student's work!). Without it nothing is copied
        when any of the files exists.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    ExercisesError
        ``dest`` is a file, or (without ``force``) some of the files exist: the message
        names them; nothing was copied.
    """
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise ExercisesError(f"{dest}: exists and is not a folder")
    src = source()
    files = names()
    if not files:
        raise ExercisesError(f"no exercise files in {src}")
    there = [n for n in files if (dest / n).exists() or (dest / n).is_symlink()]
    if there and not force:
        shown = ", ".join(there[:4]) + (f" and {len(there) - 4} more" if len(there) > 4 else "")
        raise ExercisesError(
            f"{dest}: {len(there)} of the {len(files)} exercise files are there already "
            f"({shown}); nothing was copied. Choose another folder, or add --force to "
            "overwrite them (your answers in them are lost)")
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for n in files:
        target = dest / n
        if target.is_symlink():  # never write through a link
            target.unlink()
        with (src / n).open("rb") as fin, open(target, "wb") as fout:
            shutil.copyfileobj(fin, fout)
        out.append(target)
    return out
