"""Deploying the book (issue 27): Binder, Colab, the repository URL, the public CI workflow,
the packaging metadata."""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CHAPTERS = sorted((ROOT / "chapters").glob("*.ipynb"))
sys.path.insert(0, str(ROOT / "chapters" / "_tools"))
import colab_cell  # noqa: E402

PLACEHOLDER = re.compile(r"example\.(com|org)|your[-_]?(name|user|org)|<|>|\b(USER|OWNER|ORG)\b"
                         r"|/(user|owner|org|username)/|xxx|changeme|placeholder", re.I)


def _url() -> str:
    return colab_cell.repository_url()


def test_the_repository_url_is_a_real_one_set_in_one_place():
    url = _url()
    assert re.fullmatch(r"https://github\.com/[A-Za-z0-9_.-]+/[A-Za-z0-9_.-]+", url), url
    assert not PLACEHOLDER.search(url), url
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    urls = meta["urls"]
    assert urls["Repository"] == urls["Homepage"] == url
    assert urls["Issues"] == url + "/issues" and urls["Changelog"].startswith(url + "/")
    owner, repo = url.removeprefix("https://github.com/").split("/")
    assert urls["Documentation"] == f"https://{owner.lower()}.github.io/{repo}/"
    # every other mention of a GitHub repository of navbook is this one
    texts = {"README.md": (ROOT / "README.md").read_text()}
    texts |= {p.name: "\n".join("".join(c["source"]) for c in
                                 json.loads(p.read_text(encoding="utf-8"))["cells"])
              for p in CHAPTERS}
    for name, text in texts.items():
        for other in re.findall(r"git\+(https://[^\s\"'`)]+)", text):
            assert other == url, f"{name}: {other} (the repository is {url}, _config.yml)"
    assert f"git+{url}" in texts["README.md"]


def test_binder_pins_a_python_navbook_supports_and_fetches_the_data():
    spec = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["requires-python"]
    low = tuple(int(x) for x in re.fullmatch(r">=\s*(\d+)\.(\d+)", spec).groups())
    runtime = (ROOT / "binder" / "runtime.txt").read_text().strip()
    m = re.fullmatch(r"python-(\d+)\.(\d+)", runtime)
    assert m, runtime
    assert tuple(int(x) for x in m.groups()) >= low
    reqs = [ln.strip() for ln in (ROOT / "binder" / "requirements.txt").read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]
    assert reqs == ["-e .[lab]"]
    post = ROOT / "binder" / "postBuild"
    assert post.stat().st_mode & 0o111, "postBuild must be executable"
    text = post.read_text()
    assert text.startswith("#!/usr/bin/env bash\n")
    assert "navbook datasets fetch --book" in text


@pytest.mark.parametrize("path", CHAPTERS, ids=lambda p: p.name)
def test_every_chapter_starts_with_the_colab_cell(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    first = nb["cells"][0]
    assert first["cell_type"] == "code" and first["id"] == colab_cell.CELL_ID
    assert first["outputs"] == [], "outside Colab the cell prints nothing"
    assert "remove-cell" in first["metadata"].get("tags", [])
    src = "".join(first["source"])
    assert src == colab_cell.cell_source(_url()), "run python chapters/_tools/colab_cell.py"


def test_the_colab_cell_does_nothing_outside_colab_and_installs_on_colab(monkeypatch):
    src = colab_cell.cell_source(_url())
    calls = []
    import subprocess

    monkeypatch.setattr(subprocess, "run", lambda argv, **kw: calls.append((argv, kw)))
    out = io.StringIO()
    monkeypatch.delitem(sys.modules, "google.colab", raising=False)
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        exec(compile(src, "colab-cell", "exec"), {})  # noqa: S102 - our own cell, a test
    assert calls == [] and out.getvalue() == ""

    monkeypatch.setitem(sys.modules, "google.colab", type(sys)("google.colab"))
    exec(compile(src, "colab-cell", "exec"), {})  # noqa: S102
    (pip, kw1), (fetch, kw2) = calls
    assert pip[1:4] == ["-m", "pip", "install"] and pip[-1] == f"navbook @ git+{_url()}"
    assert fetch[1:] == ["-m", "navbook", "datasets", "fetch", "--book", "--quiet"]
    assert kw1["check"] and kw2["check"]


def _workflow() -> dict:
    yaml = pytest.importorskip("yaml")
    return yaml.safe_load((ROOT / ".github" / "workflows" / "ci.yml").read_text())


def _readme_test_command() -> str:
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"^make test\b", readme, re.MULTILINE)
    assert m, "the README shows its test command, make test"
    return "make test"


def test_the_ci_workflow_runs_the_readme_test_command_and_publishes_the_book():
    wf = _workflow()
    on = wf.get("on", wf.get(True))  # YAML 1.1 reads a bare `on` as true
    assert "push" in on and "pull_request" in on
    test = wf["jobs"]["test"]
    runs = [s.get("run", "") for s in test["steps"]]
    assert any(r.strip() == _readme_test_command() for r in runs), runs
    py = next(s for s in test["steps"] if s.get("uses", "").startswith("actions/setup-python"))
    version = tuple(int(x) for x in str(py["with"]["python-version"]).split("."))
    assert version >= (3, 11)
    upload = next(s for s in test["steps"]
                  if s.get("uses", "").startswith("actions/upload-pages-artifact"))
    assert upload["with"]["path"] == "_build/html"  # where make book builds it
    pages = wf["jobs"]["pages"]
    assert pages["needs"] == "test" and pages["permissions"]["pages"] == "write"
    assert any(s.get("uses", "").startswith("actions/deploy-pages") for s in pages["steps"])
    assert "refs/heads/main" in pages["if"]
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^test:", makefile, re.MULTILINE) and "_build/html" in makefile


def test_packaging_metadata():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    project = meta["project"]
    assert project["license"] == "GPL-2.0-or-later"
    assert project["license-files"] == ["LICENSE"]
    assert "version" in project["dynamic"] and "version" not in project
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "navbook.__version__"}
    assert any(c.startswith("Intended Audience :: Education") for c in project["classifiers"])
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.lstrip().startswith("GNU GENERAL PUBLIC LICENSE")
    assert "Version 2, June 1991" in license_text and "NO WARRANTY" in license_text
    assert len(license_text) > 17_000  # the whole licence, not a notice
    import navbook

    assert f"[{navbook.__version__}]" in (ROOT / "CHANGELOG.md").read_text()
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"!\[[^\]]+\]\((docs/[^)]+\.png)\)", readme)
    assert m and (ROOT / m.group(1)).is_file()
    assert (ROOT / m.group(1)).stat().st_size < 200_000  # small


_TINY = re.compile(r"\b\d(?:\.\d+)?e-(?:0?9|[1-9]\d)\b")  # 1e-9 and below, as the hook's


@pytest.mark.parametrize("path", [*CHAPTERS, *sorted((ROOT / "exercises").glob("*.ipynb"))],
                         ids=lambda p: p.name)
def test_no_notebook_prints_rounding_level_numbers(path):
    """nbval compares printed text digit for digit: a finite-difference error or a 1e-19
    difference prints other digits on another CPU, BLAS or thread count. Print the bound."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    for i, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []):
            text = "".join(out.get("text") or out.get("data", {}).get("text/plain", ""))
            assert not _TINY.search(text), f"cell {i}: {_TINY.search(text).group(0)} in {text!r}"
