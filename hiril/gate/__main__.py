"""``python -m hiril.gate``: see :mod:`hiril.gate.service`."""

import sys

from hiril.gate.service import main

sys.exit(main())
