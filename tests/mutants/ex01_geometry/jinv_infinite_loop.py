"""A loop that never ends (must time out, not hang the grader)."""

MUTANT = {"function": "jinv", "expect": "did not finish"}


def jinv(xij):
    k = 0
    while k >= 0:
        k += 1
