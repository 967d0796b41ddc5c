"""The built book shows no machine paths or build details (after ``make book``).

A page must not show where it was built: no absolute paths of the build machine (the
dataset folder, the venv, a temporary directory, a home directory), nothing of the venv's
``site-packages``, and no talk of "the CI machines" — chapters print paths relative to
the dataset root and say "this build". The whole text of every page is searched, code
cells and their outputs included (scripts and styles are not text). Without a built
book the tests skip, unless ``NAVBOOK_REQUIRE_BOOK=1``.
"""

from __future__ import annotations

import html.parser
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HTML = ROOT / "_build" / "html"

# absolute paths of a build machine, and the words that give a build away
MACHINE_PATH = re.compile(
    r"(?<![\w.:/-])(?:/(?:work|home|root|tmp|var|opt|usr|srv|mnt|private|Users)/[\w.-]+"
    r"|[A-Za-z]:\\\\[\w.-]+)"
)
# (the project's own relative ``.venv/bin/...``, which the exercises page tells a reader to
# run, is not a machine path)
BUILD_WORDS = re.compile(r"site-packages|\bCI (?:machines?|runners?|servers?)\b|"
                         r"\bbuild (?:machine|server)s?\b", re.IGNORECASE)


class _AllText(html.parser.HTMLParser):
    SKIP = {"script", "style"}

    def __init__(self) -> None:
        super().__init__()
        self.depth = 0
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag in self.SKIP:
            self.depth += 1

    def handle_endtag(self, tag):
        if tag in self.SKIP and self.depth:
            self.depth -= 1

    def handle_data(self, data):
        if not self.depth:
            self.text.append(data)


def _pages() -> list[Path]:
    if not HTML.is_dir():
        return []
    return sorted(p for p in HTML.rglob("*.html")
                  if "_static" not in p.parts and "_sources" not in p.parts)


PAGES = _pages()


def _text(page: Path) -> str:
    parser = _AllText()
    parser.feed(page.read_text("utf-8"))
    return "".join(parser.text)


def test_the_patterns_find_what_they_are_for():
    for bad in ("atrium.scn is not in /work/shared/data/cas/atrium", "see /home/me/navbook",
                "from the CI machines", ".venv/lib/python3.11/site-packages/navbook"):
        assert MACHINE_PATH.search(bad) or BUILD_WORDS.search(bad), bad
    for good in ("atrium/atrium.scn is not in the dataset folder", "this build",
                 "http://127.0.0.1/work/x", "s/m", "units m/s", "data/cas/atrium",
                 ".venv/bin/navbook grade exercises/ex01_geometry.py"):
        assert not MACHINE_PATH.search(good) and not BUILD_WORDS.search(good), good


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(HTML).as_posix() for p in PAGES])
def test_no_machine_paths_or_build_details(page: Path):
    text = _text(page)
    hits = [m.group(0) for m in MACHINE_PATH.finditer(text)]
    hits += [m.group(0) for m in BUILD_WORDS.finditer(text)]
    assert not hits, f"{page.relative_to(HTML)} shows build details: {sorted(set(hits))[:10]}"


def test_book_was_built():
    if not PAGES:
        msg = f"no built book at {HTML} (run `make book` first)"
        if os.environ.get("NAVBOOK_REQUIRE_BOOK", "") not in ("", "0"):
            pytest.fail(msg + " - NAVBOOK_REQUIRE_BOOK=1, so this is a failure, not a skip")
        pytest.skip(msg)
