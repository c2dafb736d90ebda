"""``python -m hiril.train``: see :mod:`hiril.train.loop`."""

import sys

from hiril.train.loop import main

sys.exit(main())
