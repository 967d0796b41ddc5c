"""Shared fixtures: where the CAS datasets and the original toolbox's reference outputs are.

``NAVBOOK_DATA`` points at the datasets (default: the git-ignored ``data/cas/``, else the
user data folder ``navbook datasets fetch`` fills),
``NAVBOOK_REFERENCE`` at the reference outputs. Tests that need them skip with the
reason when they are absent, unless ``NAVBOOK_REQUIRE_DATA=1`` (as in CI), where a
missing dataset or reference is a failure.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _require() -> bool:
    return os.environ.get("NAVBOOK_REQUIRE_DATA", "") not in ("", "0")


def _missing(what: str, path: Path, var: str) -> None:
    msg = f"{what} not found at {path} (set {var} to point at it)"
    if _require():
        pytest.fail(msg + " - NAVBOOK_REQUIRE_DATA=1, so this is a failure, not a skip")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """Folder holding the CAS datasets (``atrium/``, ``bakery/``, ``sjursflat/``, ``testdata/``)."""
    env = os.environ.get("NAVBOOK_DATA")
    if env:
        path = Path(env)
    else:
        from navbook.datasets import user_data_folder

        path = next((p for p in (ROOT / "data" / "cas", user_data_folder())
                     if (p / "sjursflat").is_dir()), ROOT / "data" / "cas")
    if not (path / "sjursflat").is_dir():
        _missing("CAS datasets", path, "NAVBOOK_DATA")
    return path


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """Folder holding the original toolbox's reference outputs."""
    env = os.environ.get("NAVBOOK_REFERENCE")
    path = Path(env) if env else ROOT / "data" / "reference"
    if not (path / "README.md").is_file():
        _missing("reference outputs", path, "NAVBOOK_REFERENCE")
    return path


@pytest.fixture
def record_blob_id(monkeypatch, tmp_path_factory):
    """``record(rel, path)``: record the git blob id of a stand-in file (e.g. a synthetic
    ``atrium.scn``) for ``rel`` in a copy of ``navbook/data/GITBLOBSUMS`` used for this test only,
    as a mirror with a different file would need; returns the id."""
    from navbook import datasets

    out = tmp_path_factory.mktemp("manifest") / "GITBLOBSUMS"

    def record(rel: str, path: Path) -> str:
        blob = datasets.git_blob_sha1(path)
        lines = [ln for ln in datasets.BLOB_FILE.read_text().splitlines()
                 if not ln.endswith(f"  ./{rel}")]
        out.write_text("\n".join([*lines, f"{blob}  ./{rel}"]) + "\n")
        monkeypatch.setattr(datasets, "BLOB_FILE", out)
        return blob

    return record


@pytest.fixture
def rng():
    """A seeded random generator; tests draw all randomness from it."""
    import numpy as np

    return np.random.default_rng(20041207)
