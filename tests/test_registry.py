"""navbook.registry: one behaviour for feature types, robot types and extractors."""

from __future__ import annotations

import pytest

from navbook import extraction, features, robots
from navbook.extraction import ExtractionInputError, get_extractor, register_extractor
from navbook.features import Feature, PointFeature, get_feature_class, register_feature
from navbook.io import NavbookInputError
from navbook.registry import DuplicateNameError, Registry, RegistryError, UnknownNameError
from navbook.robots import DiffDriveRobot, get_robot_class, register_robot


def _thing():
    return 1


def test_case_rule_duplicates_and_lookup():
    reg: Registry[object] = Registry("shape")
    a, b = object(), object()
    assert reg.register(" Circle ", a) is a
    assert reg.get("circle") is a and reg["CIRCLE "] is a and "cIrClE" in reg
    assert reg.names() == ["Circle"] and list(reg) == ["Circle"] and len(reg) == 1
    assert reg.register("circle", a) is a  # the same object again: not a duplicate
    with pytest.raises(DuplicateNameError, match="named 'Circle' exists.*replace=True"):
        reg.register("CIRCLE", b)
    assert reg.get("circle") is a  # a failed register changes nothing
    reg.register("circle", b, replace=True)
    assert reg.get("circle") is b
    with pytest.raises(ValueError, match="non-empty"):
        reg.register("  ", a)
    with pytest.raises(UnknownNameError) as e:
        reg.get("circel")
    assert str(e.value) == "unknown shape 'circel' (did you mean 'circle'?); known: circle"
    assert e.value.name == "circel" and e.value.known == ["circle"]
    assert isinstance(e.value, KeyError) and isinstance(e.value, RegistryError)
    with pytest.raises(UnknownNameError, match="unknown shape 'square'; known: circle$"):
        reg.get("square")  # nothing close: no suggestion
    assert reg.get("square", None) is None
    assert reg.unregister("Circle") is b and "circle" not in reg
    with pytest.raises(UnknownNameError, match="known: none"):
        del reg["circle"]


def test_lookup_message_is_a_short_printable_excerpt():
    reg: Registry[object] = Registry("shape")
    with pytest.raises(UnknownNameError) as e:
        reg.get("x" * 500 + "\x00\x1b")
    msg = str(e.value)
    assert len(msg) < 120 and msg.isprintable() and "..." in msg
    with pytest.raises(UnknownNameError, match="unknown shape 'None'"):
        reg.get(None)  # type: ignore[arg-type]


def test_a_redefinition_is_not_a_duplicate():
    # a re-run notebook cell defines a new object with the same module and qualname
    reg: Registry[object] = Registry("function")
    reg.register("thing", _thing)
    ns: dict = {"__name__": __name__}
    exec("def _thing():\n    return 2\n", ns)  # the same definition, run again
    assert reg.register("thing", ns["_thing"]) is ns["_thing"]
    assert reg.get("thing")() == 2
    with pytest.raises(DuplicateNameError):
        reg.register("thing", test_a_redefinition_is_not_a_duplicate)


def test_lookup_error_must_be_an_unknown_name_error():
    with pytest.raises(TypeError):
        Registry("x", lookup_error=KeyError)  # type: ignore[arg-type]


@pytest.mark.parametrize("registry, taken, getter, unknown_type", [
    (features.FEATURE_TYPES, "point", get_feature_class, KeyError),
    (robots.ROBOT_TYPES, "robotdd", get_robot_class, KeyError),
    (extraction.EXTRACTORS, "extractlines", get_extractor, ExtractionInputError),
])
def test_features_robots_and_extractors_share_the_behaviour(registry, taken, getter,
                                                            unknown_type):
    assert isinstance(registry, Registry)
    # one case rule
    assert getter(taken.upper()) is getter(f" {taken} ") is registry.get(taken)
    # one lookup error, with a suggestion
    with pytest.raises(UnknownNameError, match=r"did you mean '" + taken) as e:
        getter(taken[:-1] + "x")
    assert isinstance(e.value, unknown_type)
    assert "known: " in str(e.value) and taken in e.value.known


def test_register_functions_error_on_duplicates_unless_replace(monkeypatch):
    monkeypatch.setattr(features.FEATURE_TYPES, "_items", dict(features.FEATURE_TYPES._items))
    monkeypatch.setattr(robots.ROBOT_TYPES, "_items", dict(robots.ROBOT_TYPES._items))
    monkeypatch.setattr(extraction.EXTRACTORS, "_items", dict(extraction.EXTRACTORS._items))

    class Other(Feature):
        dim = 2

    with pytest.raises(DuplicateNameError, match="'point' exists"):
        register_feature(Other, "Point")
    assert get_feature_class("point") is PointFeature
    register_feature(Other, "point", replace=True)
    assert get_feature_class("point") is Other

    with pytest.raises(DuplicateNameError):
        class Taken(DiffDriveRobot):  # defining a kind registers it: the same rule
            kind = "RobotDD"

    class Mine(DiffDriveRobot, replace=True):
        kind = "robotdd"

    assert get_robot_class("robotdd") is Mine
    with pytest.raises(DuplicateNameError):
        register_robot(DiffDriveRobot, "ROBOTDD")

    def mine(readings, sensor, params):
        return []

    with pytest.raises(DuplicateNameError, match="'extractlines' exists"):
        register_extractor("ExtractLines", mine)
    assert isinstance(DuplicateNameError("x"), ValueError)  # what the old code raised
    register_extractor("extractlines", mine, replace=True)
    assert get_extractor("extractlines") is mine


def test_unknown_extractor_is_a_setup_input_error():
    with pytest.raises(NavbookInputError) as e:
        get_extractor("extractcircles")
    assert e.value.field == "params.sensor<i>.extractionfnc"
    assert "did you mean 'extractlines'" in str(e.value)
    assert isinstance(e.value, UnknownNameError)


def test_robot_from_settings_follows_the_case_rule():
    from types import SimpleNamespace

    r = DiffDriveRobot.from_settings(SimpleNamespace(cls=" RobotDD "))
    assert get_robot_class(" RobotDD ") is type(r) is DiffDriveRobot
    with pytest.raises(ValueError, match="robot class"):
        DiffDriveRobot.from_settings(SimpleNamespace(cls="robotomni"))
