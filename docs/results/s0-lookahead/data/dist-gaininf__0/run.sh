#!/bin/bash
# Gain inf (mid-overlap placement), distributed, seed 0: from the clone at commit 01772ed (/work/la5),
# started by data/la6_q2.sh at 12:27 UTC 2026-12-24 beside one embedded training.
cd /work/la5; export PYTHONPATH=/work/la5
/work/main/.venv/bin/python -m hiril.up --workers 2 --operators 2 --episodes 400 --seed 0 --lookahead-steps 20 \
  --lookahead-gain inf --run-dir runs/dist-lookahead/gaininf__0
/work/main/.venv/bin/python -m hiril.evaluate --run runs/dist-lookahead/gaininf__0 --scenarios 0-5 --episodes 30 --no-progress
