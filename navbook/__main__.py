"""``python -m navbook``: the ``navbook`` command (see :mod:`navbook.cli`)."""

import sys

from navbook.cli import main

sys.exit(main())
