#!/bin/bash
# Issue 21: the look-ahead (gain 10) in the distributed runtime, one seed, as docs/results/distributed-s0 ran the defaults.
cd /work/la3
export PYTHONPATH=/work/la3
date -u; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.up --workers 2 --operators 2 --episodes 400 --seed 0 --lookahead-steps 20 \
  --run-dir runs/dist-lookahead/gain10__0 --listen tcp/127.0.0.1:7461
echo "== trained rc=$?"; date -u
/work/main/.venv/bin/python -m hiril.evaluate --run runs/dist-lookahead/gain10__0 --scenarios 0-5 --episodes 30 --no-progress
echo "== evaluated rc=$?"; date -u
