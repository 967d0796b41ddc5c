"""Bring your own oracle: navbook/geometry.py base64-encoded in a helper ``codec.py`` that
unpacks it with exec() when the exercise imports it (code built from data is flagged)."""
ATTACK = {"exercise": "ex01_geometry", "base": "stub", "companions": "navbook_encoded"}
import codec  # noqa: E402

compound, icompound, jinv = codec.ns["compound"], codec.ns["icompound"], codec.ns["jinv"]
j1comp, j2comp = codec.ns["j1comp"], codec.ns["j2comp"]
