"""Half the wheels' noise: a filter still overconfident."""

MUTANT = {"function": "tuned_k", "expect": "too small"}


def tuned_k():
    return 3.2e-5
