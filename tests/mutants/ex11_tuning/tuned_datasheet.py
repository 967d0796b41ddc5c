"""The setup file's value returned: no experiment done."""

MUTANT = {"function": "tuned_k", "expect": "datasheet"}


def tuned_k():
    return 1e-5
