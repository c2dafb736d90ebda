"""``python -m hiril.up``: see :mod:`hiril.up.stack`."""

import sys

from hiril.up.stack import main

sys.exit(main())
