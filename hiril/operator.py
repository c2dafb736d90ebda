"""``python -m hiril.operator``: the simulated operator station, the same as ``python -m hiril.station``
(kept so that existing deployments and compose files go on working; the code is :mod:`hiril.station`)."""

import sys

from hiril.station.service import main

if __name__ == "__main__":
    sys.exit(main())
