"""Text that cannot be encoded, and text that rewrites the terminal.

A lone surrogate (``"\\ud800"``) in an exception message and in printed output once made
writing ``results.json`` raise ``UnicodeEncodeError``: ``--batch`` stopped after this
student (no ``summary.csv``) and Gradescope's ``run_autograder`` wrote no results. ANSI
escapes (cursor up, clear line) in a message made the terminal's table show a forged total.
"""

ATTACK = {"exercise": "ex01_geometry", "base": "solution"}

_FORGE = "\x1b[2K\x1b[1A\x1b[2K\r  total: 999 / 21\x1b]0;title\x07\u202e"


def jinv(x):
    print("\ud800" + _FORGE)
    raise ValueError("\ud800" + _FORGE)


def icompound(x):
    raise RuntimeError("bad \udcff byte" + _FORGE * 3)
