"""Shared pytest set-up: keep torch to few threads (the CI machine has 2 shared cores)."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
