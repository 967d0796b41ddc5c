"""Notation from one source (issue 26 item 9): every Greek letter and every bold symbol
that a chapter, an exercise statement or a page writes in its mathematics is on the
notation page, and the spellings the notation page rules out do not appear."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTATION = (ROOT / "chapters" / "notation.md").read_text("utf-8")
PAGES = sorted([*(ROOT / "chapters").glob("*.ipynb"), *(ROOT / "exercises").glob("*.ipynb"),
                *(p for p in (ROOT / "chapters").glob("*.md") if p.name != "notation.md")])
MATH = re.compile(r"\$\$(.+?)\$\$|\$(.+?)\$", re.S)
GREEK = re.compile(r"\\(alpha|beta|gamma|delta|epsilon|varepsilon|zeta|eta|theta|vartheta|"
                   r"kappa|lambda|mu|nu|xi|rho|sigma|tau|phi|varphi|chi|psi|omega|Gamma|"
                   r"Delta|Theta|Lambda|Xi|Sigma|Phi|Psi|Omega)(?![A-Za-z])")
BOLD = re.compile(r"\\(?:mathbf|boldsymbol)\s*\{?\s*(\\?[A-Za-z]+)")
#: written out where they are used, not symbols of the book
GENERIC = {r"\pi"}
#: spellings the notation page rules out ("covariances are always C")
RULED_OUT = {"P_k": "C_k", "P^-": "C^-", "P^{-1}": "C^{-1}"}


def _markdown(path: Path) -> str:
    if path.suffix == ".ipynb":
        cells = json.loads(path.read_text("utf-8"))["cells"]
        return "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    return path.read_text("utf-8")


def _symbols(text: str) -> set[str]:
    out = set()
    for a, b in MATH.findall(text):
        m = a or b
        out |= {"\\" + g for g in GREEK.findall(m)}
        out |= {"\\mathbf " + g.lstrip("\\") for g in BOLD.findall(m) if len(g.lstrip("\\")) == 1}
    return out


def _on_notation_page(sym: str) -> bool:
    if sym.startswith("\\mathbf "):
        letter = sym.split()[1]
        return bool(re.search(r"\\(?:mathbf|boldsymbol)\s*\{?\s*" + letter + r"(?![A-Za-z])",
                              NOTATION))
    return bool(re.search(re.escape(sym) + r"(?![A-Za-z])", NOTATION))


def test_the_extraction_finds_what_it_is_for():
    assert _symbols(r"$\hat{\mathbf x}_k$ and $$\epsilon_k = \boldsymbol\nu^\top S$$") == {
        "\\mathbf x", "\\epsilon", "\\nu"}
    assert _symbols("no maths, $5 and $6") == set()


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_symbol_is_on_the_notation_page(page: Path):
    missing = sorted(s for s in _symbols(_markdown(page)) - GENERIC
                     if not _on_notation_page(s))
    assert not missing, f"{page.name}: add {missing} to chapters/notation.md"


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_covariances_are_always_C(page: Path):
    text = "\n".join(a or b for a, b in MATH.findall(_markdown(page)))
    found = [f"{bad} (write {good})" for bad, good in RULED_OUT.items() if bad in text]
    assert not found, f"{page.name}: {found}"
