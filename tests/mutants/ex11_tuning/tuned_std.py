"""A standard deviation (√k) returned instead of the variance coefficient."""

MUTANT = {"function": "tuned_k", "expect": "not a standard deviation"}


def tuned_k():
    return 8.0e-3
