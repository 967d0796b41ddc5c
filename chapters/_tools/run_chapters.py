"""Re-execute the book's chapters in place, so the outputs committed with them are current.

Usage (from the repository root)::

    NAVBOOK_DATA=/path/to/cas .venv/bin/python chapters/_tools/run_chapters.py [NOTEBOOK ...]

Every notebook runs top to bottom in a fresh kernel with ``chapters/`` as working
directory and ``NAVBOOK_STATIC=1``, exactly as ``make notebooks`` (nbval) and the book
build run it: non-interactive runs never create ipywidgets, because a kernel client can
block on widget messages (nbclient issue #312); the live sliders are tested in
``tests/test_widgets.py``. Text outputs and the figures (``image/png``) are kept, so a
notebook opened on a code host or downloaded from the book shows its figures; the static
animations' HTML (megabytes of PNG frames, which nbval does not compare) and other image
formats are dropped (the rendered book has the animations). Each notebook must stay
under :data:`MAX_BYTES`. Run it after a library change that changes what a chapter
prints, then review the diff: it is the change readers will see.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

CHAPTERS = Path(__file__).resolve().parents[1]
DROP = ("image/jpeg", "image/svg+xml")
MAX_BYTES = 2_000_000          # a committed chapter, figures included


def strip(nb: nbformat.NotebookNode) -> None:
    nb.metadata.pop("widgets", None)
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        cell.metadata.pop("execution", None)
        outputs = []
        for out in cell.get("outputs", []):
            data = out.get("data")
            if data and "_anim_img" in "".join(data.get("text/html", "")):
                continue                      # a precomputed animation: megabytes of PNG
            if data:
                for key in DROP:
                    data.pop(key, None)
                meta = out.get("metadata", {})
                keep = {k: v for k, v in meta.items() if k == "image/png"}   # width, height
                meta.clear()
                meta.update(keep)
            outputs.append(out)
        cell["outputs"] = outputs


def run(path: Path) -> float:
    nb = nbformat.read(path, as_version=4)
    os.environ["NAVBOOK_STATIC"] = "1"     # inherited by the kernel
    t0 = time.perf_counter()
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    dt = time.perf_counter() - t0
    strip(nb)
    nbformat.write(nb, path)
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise SystemExit(f"{path.name} is {size / 1e6:.1f} MB with its figures, more than "
                         f"{MAX_BYTES / 1e6:.0f} MB: make its figures smaller or fewer")
    return dt


def main(argv: list[str]) -> int:
    paths = [Path(a) for a in argv] or sorted(
        p for p in CHAPTERS.glob("*.ipynb")
        if not p.name.startswith(("exercises", "instructors")))
    total = 0.0
    for p in paths:
        dt = run(p)
        total += dt
        print(f"{p.name}: {dt:.1f} s, {p.stat().st_size / 1e6:.2f} MB", flush=True)
    print(f"total: {total:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
