"""Build step of navbook's wheel: the exercises become package data.

Everything else is in ``pyproject.toml``. The stubs and statement notebooks stay in
``exercises/`` of the repository (the book shows the statements from there); the build
copies them into the wheel as ``navbook/_exercises/``, where ``navbook exercises get``
(:mod:`navbook.exercises`) finds them in an installed package.
"""

import re
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
EXERCISE = re.compile(r"ex\d\d_[a-z0-9_]+\.(py|ipynb)")


class BuildWithExercises(build_py):
    """``build_py``, then ``exercises/exNN_*.{py,ipynb}`` into ``navbook/_exercises/``."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):  # editable: the checkout's exercises/
            return
        src = HERE / "exercises"
        if not src.is_dir():
            raise SystemExit("setup.py: exercises/ is missing (the sdist must include it)")
        dest = Path(self.build_lib) / "navbook" / "_exercises"
        dest.mkdir(parents=True, exist_ok=True)
        for f in sorted(src.iterdir()):
            if EXERCISE.fullmatch(f.name):
                shutil.copyfile(f, dest / f.name)


setup(cmdclass={"build_py": BuildWithExercises})
