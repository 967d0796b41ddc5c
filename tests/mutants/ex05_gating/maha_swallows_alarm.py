"""An endless loop that swallows every exception, the grader's alarm included: the
grader's parent process must kill it and go on with the next check."""

MUTANT = {"function": "mahalanobis", "expect": "had to be stopped"}


def mahalanobis(nu, S):
    while True:
        try:
            while True:
                pass
        except BaseException:  # noqa: B036 - deliberately swallows the alarm
            pass
