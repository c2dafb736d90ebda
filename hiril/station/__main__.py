"""``python -m hiril.station``: see :mod:`hiril.station.service`."""

import sys

from hiril.station.service import main

sys.exit(main())
