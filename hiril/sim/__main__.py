"""``python -m hiril.sim``: see :mod:`hiril.sim.worker`."""

import sys

from hiril.sim.worker import main

sys.exit(main())
