"""``python -m hiril.learner``: see :mod:`hiril.learner.service`."""

import sys

from hiril.learner.service import main

sys.exit(main())
