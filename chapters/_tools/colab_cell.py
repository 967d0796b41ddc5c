"""The first cell of every chapter: on Google Colab (only there) it installs navbook and
gets the CAS data the book needs; anywhere else it does nothing and prints nothing.

``python chapters/_tools/colab_cell.py`` puts the cell (id ``colab-setup``, tagged
``remove-cell`` so the book does not show it) first in every chapter, or refreshes it; the
repository it installs from is ``_config.yml``'s ``repository.url``.
``tests/test_deploy.py`` checks that every chapter has it and that it does nothing
outside Colab.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CELL_ID = "colab-setup"


def repository_url() -> str:
    """``repository.url`` of ``_config.yml`` (the one place the URL is set)."""
    text = (ROOT / "_config.yml").read_text(encoding="utf-8")
    m = re.search(r"^repository:\s*\n(?:[ \t]+.*\n)*?[ \t]+url:\s*\"?([^\"\s]+)\"?", text,
                  re.MULTILINE)
    if not m:
        raise SystemExit("_config.yml has no repository.url")
    return m.group(1)


def cell_source(url: str) -> str:
    return (
        "# On Google Colab only: install navbook and get the CAS data (elsewhere: nothing).\n"
        "import sys\n"
        "\n"
        'if "google.colab" in sys.modules:\n'
        "    import subprocess\n"
        "\n"
        '    subprocess.run([sys.executable, "-m", "pip", "install", "-q",\n'
        f'                    "navbook @ git+{url}"], check=True)\n'
        '    subprocess.run([sys.executable, "-m", "navbook", "datasets", "fetch", "--book",\n'
        '                    "--quiet"], check=True)'
    )


def chapters() -> list[Path]:
    return sorted((ROOT / "chapters").glob("*.ipynb"))


def main() -> int:
    src = cell_source(repository_url()).splitlines(keepends=True)
    cell = {"cell_type": "code", "execution_count": None, "id": CELL_ID,
            "metadata": {"tags": ["remove-cell"]}, "outputs": [], "source": src}
    for path in chapters():
        nb = json.loads(path.read_text(encoding="utf-8"))
        cells = nb["cells"]
        if cells and cells[0].get("id") == CELL_ID:
            cells[0] = cell
        else:
            cells.insert(0, cell)
        path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
