"""The instructors' edition: worked solutions of every exercise and project, built only
on request (make book-instructors), never named by the default book."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def edition():
    spec = importlib.util.spec_from_file_location(
        "instructors_edition", ROOT / "chapters" / "_tools" / "instructors_edition.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def book(tmp_path):
    for name in ("_toc.yml", "_config.yml"):
        shutil.copy(ROOT / name, tmp_path / name)
    return tmp_path


def test_every_exercise_and_project_has_a_worked_solution(edition, book):
    from navbook.grading.core import EXERCISE_MODULES
    from navbook.grading.projects import PROJECTS

    pages = edition.write(book / "_instructors", root=book)
    names = {p.stem for p in pages}
    assert set(EXERCISE_MODULES) <= names, set(EXERCISE_MODULES) - names
    assert set(PROJECTS) | {"p3_feature"} <= names
    toc = (book / "_instructors" / "_toc.yml").read_text("utf-8")
    assert toc.startswith((ROOT / "_toc.yml").read_text("utf-8").rstrip())
    for name in names:
        assert f"file: _instructors/solutions/{name}\n" in toc
    page = (book / "_instructors" / "solutions" / "ex01_geometry.md").read_text("utf-8")
    assert "def compound" in page and "(../../exercises/ex01_geometry.ipynb)" in page
    config = (book / "_instructors" / "_config.yml").read_text("utf-8")
    assert 'execute_notebooks: "off"' in config and str(book / "references.bib") in config


def test_the_default_book_never_shows_solutions():
    toc = (ROOT / "_toc.yml").read_text("utf-8")
    assert "_instructors" not in toc and "solutions" not in toc
    assert re.search(r"^_instructors/$", (ROOT / ".gitignore").read_text(), re.M)


def test_make_has_the_target():
    mk = (ROOT / "Makefile").read_text("utf-8")
    assert re.search(r"^book-instructors:", mk, re.M)
    assert "--toc _instructors/_toc.yml" in mk and "--config _instructors/_config.yml" in mk
