#!/bin/bash
# issue 21: look-ahead gain 10 (the default gain) with the mid-overlap placement, DISTRIBUTED (hiril.up, 2 workers,
# 2 stations), seed 1, commit 88400db (distributed episodes carry extra.lookahead_steps). Starts when /work/la7's
# batch is DONE, beside the qbc runs.
cd /work/la8; export PYTHONPATH=/work/la8
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
# (started directly)
echo "dist gain10-mid seed 1 starts $(date -u)"
$PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed 1 --lookahead-steps 20 \
  --run-dir runs/dist/gain10-mid__1 > runs/dist-up1.log 2>&1
echo "trained $(date -u)"
$PY -m hiril.evaluate --run runs/dist/gain10-mid__1 --scenarios 0-5 --episodes 30 --no-progress > runs/dist-eval1.log 2>&1
$PY -m hiril.evaluate --run runs/dist/gain10-mid__1 --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/dist-evalnoise1.log 2>&1
$PY -m hiril.evaluate --run runs/dist/gain10-mid__1 --scenarios r1,r2,r3 --episodes 30 --out runs/dist/gain10-mid__1/eval_roads.json --no-progress > runs/dist-evalroads1.log 2>&1
echo DONE; date -u
