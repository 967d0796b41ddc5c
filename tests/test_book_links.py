"""The book's cross-references: exercises reachable from the chapters, no hand-written numbers.

Chapters refer to each other by ``{doc}`` links (the title), never by "chapter N": the
sidebar's numbers change whenever a chapter is added. Every exercise statement is a page of
the book (``_toc.yml``) and is linked from the section that teaches it, as a Markdown link
``../exercises/exNN_name.ipynb``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHAPTERS = sorted((ROOT / "chapters").glob("*.ipynb"))
EXERCISES = sorted((ROOT / "exercises").glob("ex[0-9][0-9]_*.ipynb"))
NUMBERED = re.compile(r"\b(?:[Cc]hapters?|[Aa]ppendix) (?:\d+[a-z]?|[A-C]\b)|\bspec(?:`)? §")


def _markdown(nb: Path) -> str:
    cells = json.loads(nb.read_text("utf-8"))["cells"]
    return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")


def test_the_pattern_finds_what_it_is_for():
    for bad in ("see chapter 5", "Chapter 2 shows", "(appendix C)", "`spec` §8", "chapters 3"):
        assert NUMBERED.search(bad), bad
    for good in ("see {doc}`05_data_association`", "Probabilistic Robotics, chapter of",
                 "appendix {doc}`a3_quirks`", "user's guide §2.5"):
        assert not NUMBERED.search(good), good


@pytest.mark.parametrize("nb", CHAPTERS, ids=[p.stem for p in CHAPTERS])
def test_no_hand_written_chapter_numbers(nb: Path):
    text = _markdown(nb)
    # a book chapter of a cited work ("{cite:t}`thrun2005`, chapter 3") is not ours
    text = re.sub(r"`\s*,\s*chapters? \d+", "`", text)
    hits = NUMBERED.findall(text)
    assert not hits, f"{nb.name}: write a {{doc}} link or the title instead of {hits}"


def test_every_exercise_is_in_the_toc():
    toc = (ROOT / "_toc.yml").read_text("utf-8")
    missing = [ex.stem for ex in EXERCISES if f"file: exercises/{ex.stem}\n" not in toc]
    assert not missing, f"not in _toc.yml: {missing}"


def test_every_exercise_is_linked_from_a_chapter():
    text = "\n".join(_markdown(nb) for nb in CHAPTERS)
    missing = [ex.stem for ex in EXERCISES if f"](../exercises/{ex.name})" not in text]
    assert not missing, f"no chapter links to: {missing}"
