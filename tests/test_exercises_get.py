"""``navbook exercises get [DIR]``: the stubs and statements, copied for a student."""

from __future__ import annotations

from pathlib import Path

from navbook import exercises
from navbook.cli import main

ROOT = Path(__file__).resolve().parent.parent


def test_get_copies_every_stub_and_statement_and_refuses_to_overwrite(tmp_path, capsys):
    dest = tmp_path / "mine"
    assert main(["exercises", "get", str(dest)]) == 0
    out = capsys.readouterr().out
    want = sorted(p.name for p in (ROOT / "exercises").glob("ex[0-9][0-9]_*")
                  if p.suffix in (".py", ".ipynb"))
    assert sorted(p.name for p in dest.iterdir()) == want == exercises.names()
    for name in want:
        assert (dest / name).read_bytes() == (ROOT / "exercises" / name).read_bytes()
    assert f"11 exercise stubs and 11 statement notebooks written to {dest}" in out
    assert f"'navbook grade {dest}'" in out

    (dest / "ex01_geometry.py").write_text("# my answer\n")
    assert main(["exercises", "get", str(dest)]) == 2
    err = capsys.readouterr().err
    assert "22 of the 22 exercise files are there already" in err and "--force" in err
    assert (dest / "ex01_geometry.py").read_text() == "# my answer\n"  # nothing copied
    assert main(["exercises", "get", str(dest), "--force"]) == 0
    assert (dest / "ex01_geometry.py").read_bytes() == \
        (ROOT / "exercises" / "ex01_geometry.py").read_bytes()


def test_get_into_a_file_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    assert main(["exercises", "get", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exists and is not a folder" in err


def test_outside_a_checkout_the_package_copy_is_used(tmp_path, monkeypatch):
    """An installed package reads navbook/_exercises (the build's copy), not a checkout."""
    pkg = tmp_path / "site-packages" / "navbook"
    (pkg / exercises.PACKAGE_FOLDER).mkdir(parents=True)
    (pkg / exercises.PACKAGE_FOLDER / "ex01_geometry.py").write_text("stub\n")
    monkeypatch.setattr(exercises, "_REPO", tmp_path / "site-packages")
    monkeypatch.setattr(exercises.resources, "files", lambda name: pkg)
    assert exercises.names() == ["ex01_geometry.py"]
    assert [p.name for p in exercises.get(tmp_path / "out")] == ["ex01_geometry.py"]


# ------------------------------------------------------- the command line's help texts


def _help(argv, capsys) -> str:
    assert main([*argv, "--help"]) == 0
    return capsys.readouterr().out


def test_help_texts_show_examples_names_and_no_format_escapes(capsys):
    from navbook import cli
    from navbook.sim import SIM_DATASETS

    top = _help([], capsys)
    assert "examples:" in top and "navbook datasets fetch --from DIR" in top
    assert "navbook exercises get" in top
    assert tuple(SIM_DATASETS) == cli.SIM_NAMES
    slam = " ".join(_help(["slam"], capsys).split()).replace("- ", "-")  # wrapped at a -
    for name in ("atrium", "bakery1", "sjursflat-lines", "sim-corridor", "sim-beacons"):
        assert name in slam, name
    assert "%%" not in _help(["consistency"], capsys)
    usage = _help(["datasets"], capsys).split("\n\n")[0]
    assert usage.startswith("usage: navbook datasets [-h] [--root DIR] [--no-steps]\n")
    assert "navbook datasets fetch [NAME ...]" in usage  # fetch: an action, not required
    assert "Exit status" in _help(["datasets", "fetch"], capsys)
