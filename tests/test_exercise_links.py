"""Exercises and chapters link each other (issue 16, "Checks").

Every exercise statement (``exercises/exNN_name.ipynb``) links back to a chapter that
exists — a Markdown link ``[text](../chapters/X.ipynb)`` or a ``{doc}`` link to
``../chapters/X`` — and every exercise is linked from at least one chapter notebook, as
``[text](../exercises/exNN_name.ipynb)`` or ``{doc}`` to ``../exercises/exNN_name``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHAPTERS = sorted((ROOT / "chapters").glob("*.ipynb"))
EXERCISES = sorted((ROOT / "exercises").glob("ex[0-9][0-9]_*.ipynb"))

# [text](../chapters/X.ipynb) (#anchor optional); {doc}`../chapters/X` or `text <../chapters/X>`
MD_TO_CHAPTER = re.compile(r"\]\(\.\./chapters/([A-Za-z0-9_]+)\.(?:ipynb|md)(?:#[^)]*)?\)")
DOC_TO_CHAPTER = re.compile(r"\{doc\}`(?:[^`<]*<)?\.\./chapters/([A-Za-z0-9_]+)>?`")


def _markdown(nb: Path) -> str:
    cells = json.loads(nb.read_text(encoding="utf-8"))["cells"]
    return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")


def _links_to_exercise(text: str, stem: str) -> bool:
    md = re.search(rf"\]\(\.\./exercises/{stem}\.ipynb(?:#[^)]*)?\)", text)
    doc = re.search(rf"\{{doc\}}`(?:[^`<]*<)?\.\./exercises/{stem}>?`", text)
    return bool(md or doc)


def test_the_patterns_find_what_they_are_for():
    assert MD_TO_CHAPTER.findall("see [EKF-SLAM](../chapters/06_ekf_slam.ipynb).") == \
        ["06_ekf_slam"]
    assert MD_TO_CHAPTER.findall("[x](../chapters/04b_localization.ipynb#the-update)") == \
        ["04b_localization"]
    assert DOC_TO_CHAPTER.findall("{doc}`../chapters/06b_consistency`") == ["06b_consistency"]
    assert DOC_TO_CHAPTER.findall("{doc}`the chapter <../chapters/02_odometry>`") == \
        ["02_odometry"]
    assert not MD_TO_CHAPTER.findall("the book's `chapters/06_ekf_slam.ipynb`")
    assert _links_to_exercise("[try it](../exercises/ex08_localization.ipynb)",
                              "ex08_localization")
    assert _links_to_exercise("{doc}`Exercise 10 <../exercises/ex10_nees>`", "ex10_nees")
    assert not _links_to_exercise("`exercises/ex10_nees.ipynb`", "ex10_nees")
    assert not _links_to_exercise("[x](../exercises/ex10_nees_old.ipynb)", "ex10_nees")


def test_there_are_exercises_and_chapters():
    assert len(EXERCISES) >= 11 and CHAPTERS


@pytest.mark.parametrize("nb", EXERCISES, ids=[p.stem for p in EXERCISES])
def test_exercise_links_back_to_a_chapter(nb: Path):
    text = _markdown(nb)
    targets = MD_TO_CHAPTER.findall(text) + DOC_TO_CHAPTER.findall(text)
    assert targets, (f"{nb.name} does not link back to the chapter that teaches it: add "
                     "[title](../chapters/X.ipynb) to its statement")
    missing = [t for t in targets
               if not any((ROOT / "chapters" / f"{t}{ext}").is_file()
                          for ext in (".ipynb", ".md"))]
    assert not missing, f"{nb.name} links to chapters that do not exist: {missing}"


@pytest.mark.parametrize("nb", EXERCISES, ids=[p.stem for p in EXERCISES])
def test_exercise_is_linked_from_a_chapter(nb: Path):
    linked = [ch.name for ch in CHAPTERS if _links_to_exercise(_markdown(ch), nb.stem)]
    assert linked, (f"no chapter links to {nb.name}: add [Exercise](../exercises/{nb.name}) "
                    "to the section that teaches it")
