"""The measured part of the part-end projects (navbook.grading.projects, navbook project)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from navbook import sim
from navbook.cli import main
from navbook.grading.projects import ProjectFileError, check_project


def _building(folder, *, extra_walls=True, steps=100):
    """The corridor world with four more walls beyond its outer walls (12 in all)."""
    w = sim.shipped_world("corridor")
    walls = w.walls
    if extra_walls:
        more = np.array([[-3, -3, 11, -3], [11, -3, 11, 7], [11, 7, -3, 7], [-3, 7, -3, -3]],
                        dtype=float)
        walls = np.vstack([walls, more])
    d = w.to_dict() | {"walls": walls.tolist(), "name": "mine"}
    folder.mkdir(exist_ok=True)
    (folder / "building.json").write_text(json.dumps(d))
    (folder / "project.toml").write_text(f"steps = {steps}\nseed = 3\n")
    return folder


@pytest.fixture(scope="module")
def p1_report(tmp_path_factory):
    return check_project("p1_building", _building(tmp_path_factory.mktemp("p1") / "s"))


def test_building_is_simulated_mapped_and_measured(p1_report):
    r = p1_report
    names = [c.name for c in r.criteria]
    assert len(names) == 5 and r.max_score == 12 and r.max_auto == 8
    building = r.criteria[0]
    assert building.score == 2 and "12 walls" in building.message
    final = r.criteria[1]
    assert final.score in (0, 2) and "after 100 steps" in final.message
    mapped = r.criteria[2]
    assert "seen" in mapped.message and mapped.score in (0, 1, 2)
    assert r.criteria[3].message.endswith(("consistent", "optimistic", "pessimistic"))
    assert r.criteria[4].score is None                       # the instructor's
    assert 0 <= r.score <= r.max_auto
    assert "graded by an instructor" in r.table()
    j = r.to_json()
    assert j["max_score"] == 12 and len(j["tests"]) == 5 and j["tests"][4]["score"] is None


def test_a_small_world_is_not_a_building(tmp_path):
    folder = _building(tmp_path / "s", extra_walls=False, steps=100)
    r = check_project("p1_building", folder)
    assert r.criteria[0].score == 0 and "8 walls" in r.criteria[0].message


@pytest.mark.parametrize(("text", "field"), [
    ("steps = 10\n", "steps"), ("steps = 1e9\n", "steps"), ("seed = -1\n", "seed"),
    ("colour = 'red'\n", "colour"), ("sim = 3\n", "sim"), ("steps = [\n", None),
])
def test_bad_project_files_name_the_file_and_the_field(tmp_path, text, field):
    folder = _building(tmp_path / "s")
    (folder / "project.toml").write_text(text)
    with pytest.raises(ProjectFileError) as e:
        check_project("p1_building", folder)
    msg = str(e.value)
    assert "project.toml" in msg and (field is None or field in msg)


def test_sim_settings_are_validated(tmp_path):
    folder = _building(tmp_path / "s")
    (folder / "project.toml").write_text("[sim]\nstdrho = -1\n")
    with pytest.raises(Exception, match="stdrho"):
        check_project("p1_building", folder)


def _tuning(tmp_path, body):
    (tmp_path / "tuning.toml").write_text(body)
    return tmp_path


@pytest.mark.parametrize(("body", "match"), [
    ('dataset = "atlantis"\n[set]\nCb = 1\n', "dataset"),
    ('dataset = "bakery1"\n', "set"),
    ('dataset = "bakery1"\n[set]\nalpha = 0.5\n', "not a noise parameter"),
    ('dataset = "bakery1"\n[set]\n"sensor2.windowsize" = 3\n', "not a noise parameter"),
])
def test_tuning_files_are_checked_before_anything_runs(tmp_path, body, match):
    with pytest.raises(ProjectFileError, match=match):
        check_project("p2_tuning", _tuning(tmp_path, body))


@pytest.mark.data
def test_tuning_measures_nis_pairings_and_map(data_dir, tmp_path):
    """Beacons far less noisy than the setup file says: the NIS per dof rises from 0.48
    to about 1 and most pairings stay, but the tighter gates fragment the map (65
    features for 20)."""
    folder = _tuning(tmp_path, 'dataset = "sjursflat-beacons"\n'
                     "[set]\nCb = [[0.0002, 0.0], [0.0, 0.0002]]\n")
    r = check_project("p2_tuning", folder, root=str(data_dir))
    doubled, near_one, pairs, frag, write = r.criteria
    assert doubled.score == 2 and "untuned 0.476, tuned 0.974" in doubled.message
    assert near_one.score == 2 and pairs.score == 2 and "516 pairings, untuned 595" in pairs.message
    assert frag.score == 0 and "65 features, untuned 20" in frag.message
    assert write.score is None and r.score == 6 and r.max_score == 11


def test_cli_project(tmp_path, capsys):
    assert main(["project", "--list"]) == 0
    assert "p1_building" in capsys.readouterr().out
    assert main(["project", "p9", str(tmp_path)]) == 2
    assert "unknown project" in capsys.readouterr().err
    bad = _tuning(tmp_path, 'dataset = "bakery1"\n[set]\nalpha = 0.5\n')
    assert main(["project", "p2_tuning", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("navbook: error:") and "Traceback" not in err
    assert "tuning.toml" in err


def test_an_output_over_a_device_is_refused_not_replaced(tmp_path, capsys):
    """The outputs are renamed into place; as root, renaming over /dev/null replaced the
    device with a regular file (seen on a shared machine). A FIFO stands in here."""
    import os
    import stat

    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    folder = _tuning(tmp_path, 'dataset = "bakery1"\n[set]\nalpha = 0.5\n')
    assert main(["project", "p2_tuning", str(folder), "-o", str(fifo)]) == 2
    assert "not a regular file" in capsys.readouterr().err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
