"""Write the instructors' edition of the book: the book plus worked solutions.

``make book-instructors`` runs this script, then builds the book with the table of
contents it writes (``_instructors/_toc.yml``) into ``_build/instructors/``. The default
book (``_toc.yml``, ``make book``) never names ``_instructors/``, and the folder is
git-ignored: solutions are not part of the published book.

The worked solutions of the exercises are the independent solutions the grader is
tested with (``tests/mutants/solutions/exNN_*.py``: each scores full marks in CI, so the
pages cannot show a wrong one). The projects' pages give what an instructor needs to
grade them: a measured reference submission where one is shipped
(``chapters/_tools/project_solutions/``) and what a full-marks write-up contains.

Usage: ``python chapters/_tools/instructors_edition.py [OUT]`` (default ``_instructors``).
"""

from __future__ import annotations

import ast
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOLUTIONS = ROOT / "tests" / "mutants" / "solutions"
PROJECTS = Path(__file__).resolve().parent / "project_solutions"

PROJECT_NOTES = {
    "p1_building": """\
A full-marks building has at least twelve walls at different orientations (so that
every pose is constrained in x, y and θ), a closed path that drives past every wall
more than once (loop closures), and corners: a path whose straight stretches see only
parallel walls leaves the filter blind along them, which shows as an error outside 3σ.
Duplicates appear where a wall is first seen at a grazing angle or after a long
unobserved stretch; the write-up should find the step (the history's `n_new` column)
and name the gate that rejected the pairing. Good reports compare NNSF with the
known-association run (`associate="labels"`). The reference building below scores 7 of
the 8 measured points (600 steps, seed 1): the short stub wall 11, seen only at grazing
angles, is mapped twice — exactly the kind of duplicate a write-up should explain.""",
    "p2_tuning": """\
The NIS per degree of freedom is far below 1 because the setup files' noise is
conservative: the compensation terms `compensa`, `compensr` of the line extraction and
the odometry's `kl`, `kr` dominate `S`. Shrinking the sensor noise alone tightens the
gates, loses pairings and fragments the map (the checker's second and third criteria);
the better tunings lower the odometry noise, the laser's range noise and the
compensation terms together. Measured on bakery3 over 36 settings: the NIS per degree
of freedom reaches 0.8 only at the cost of about 40 % of the pairings, so 5 of the 7
measured points (the reference below: 0.10 to 0.60, 77 % of the pairings) is a good
result there, and the write-up should say why the last step costs the map. It should
also show one feature's innovations over time: they
are strongly correlated from step to step (the whiteness test's lag-1 ρ is 0.5 to 0.95
on the four runs), because a line's extraction error persists while the robot sees the
same wall from nearly the same place — so the NIS time average is not the χ² its bounds
assume, and "consistent" on the real data is a statement about the average only.""",
    "p3_feature": """\
A full-marks feature passes `navbook.conformance.check_feature` (8 of 8), derives the
measurement Jacobians on paper and checks them by finite differences, runs SLAM on a
simulated world of the student's design whose NEES passes the 95 %-of-steps rule, and
draws through a drawer registered in `navbook.plotting.DRAWERS`. A corner feature
(x, y, φ) is the simplest: `predict` is ⊖x_r ⊕ x_f, so its Jacobians are those of
exercise 1.""",
}


def _docstring(path: Path) -> str:
    try:
        return ast.get_docstring(ast.parse(path.read_text("utf-8"))) or ""
    except SyntaxError:
        return ""


def _exercise_page(path: Path) -> str:
    key = path.stem
    doc = _docstring(path)
    return (f"# Solution: {key}\n\n"
            f"The statement: [{key}](../../exercises/{key}.ipynb). This solution is written "
            "independently of navbook and scores full marks (checked in CI).\n\n"
            + (f"{doc}\n\n" if doc else "")
            + f"```python\n{path.read_text('utf-8').rstrip()}\n```\n")


def _project_page(name: str) -> str:
    lines = [f"# Worked solution: {name}", "", PROJECT_NOTES.get(name, ""), ""]
    folder = PROJECTS / name
    if folder.is_dir():
        lines += ["A reference submission (measure it with "
                  f"`navbook project {name} FOLDER`):", ""]
        for f in sorted(folder.iterdir()):
            lang = {".json": "json", ".toml": "toml", ".py": "python"}.get(f.suffix, "text")
            lines += [f"`{f.name}`:", "", f"```{lang}", f.read_text("utf-8").rstrip(), "```",
                      ""]
    return "\n".join(lines).rstrip() + "\n"


def write(out: Path, root: Path = ROOT) -> list[Path]:
    """Write the solution pages, the instructors' TOC and configuration into ``out`` (a
    folder inside the book's ``root``); returns the pages."""
    if out.exists():
        shutil.rmtree(out)
    (out / "solutions").mkdir(parents=True)
    pages = []
    for path in sorted(SOLUTIONS.glob("ex[0-9][0-9]_*.py")):
        page = out / "solutions" / f"{path.stem}.md"
        page.write_text(_exercise_page(path), encoding="utf-8")
        pages.append(page)
    for name in sorted(PROJECT_NOTES):
        page = out / "solutions" / f"{name}.md"
        page.write_text(_project_page(name), encoding="utf-8")
        pages.append(page)
    index = out / "solutions" / "index.md"
    index.write_text("# Worked solutions (instructors' edition)\n\n"
                     "Not part of the published book: built by `make book-instructors`.\n",
                     encoding="utf-8")
    rel = out.relative_to(root)
    toc = (root / "_toc.yml").read_text("utf-8").rstrip() + "\n"
    toc += (f"  - caption: Worked solutions (instructors' edition)\n    chapters:\n"
            f"      - file: {rel}/solutions/index\n        sections:\n")
    toc += "".join(f"          - file: {rel}/solutions/{p.stem}\n" for p in pages)
    (out / "_toc.yml").write_text(toc, encoding="utf-8")
    # the chapters' outputs are the committed ones (nbval checks them against the
    # library in CI), so this edition renders them as they are instead of executing again
    config = (root / "_config.yml").read_text("utf-8")
    if "execute_notebooks: force" not in config:
        raise SystemExit("_config.yml: expected 'execute_notebooks: force' to replace")
    # the configuration's own relative paths are taken relative to its folder
    for rel_path in ("chapters/_ext", "references.bib"):
        if rel_path not in config:
            raise SystemExit(f"_config.yml: expected {rel_path!r} to make absolute")
        config = config.replace(rel_path, str(root / rel_path))
    (out / "_config.yml").write_text(
        config.replace("execute_notebooks: force", "execute_notebooks: \"off\""),
        encoding="utf-8")
    return pages


if __name__ == "__main__":
    target = ROOT / (sys.argv[1] if len(sys.argv) > 1 else "_instructors")
    for p in write(target):
        print(p.relative_to(ROOT))
    print(f"wrote {(target / '_toc.yml').relative_to(ROOT)}")
