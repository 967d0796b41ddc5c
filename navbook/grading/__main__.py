"""``python -m navbook.grading``: the same as ``navbook grade``."""

import sys

from navbook.grading import main

sys.exit(main())
