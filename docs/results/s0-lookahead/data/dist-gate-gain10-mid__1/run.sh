#!/bin/bash
# issue 21: is the distributed look-ahead's weak greedy policy the local placement's? Seed 1 (the weakest local
# run, S3 40%) again with --inference gate (the gate computes a_RL, DU and every look-ahead, lockstep), commit e3fc67e.
cd /work/la9; export PYTHONPATH=/work/la9
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
$PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed 1 --lookahead-steps 20 --inference gate \
  --run-dir runs/dist/gain10-mid-gate__1 > runs/dist-gate-up-1.log 2>&1
echo "trained $(date -u) rc=$?"
$PY -m hiril.evaluate --run runs/dist/gain10-mid-gate__1 --scenarios 0-5 --episodes 30 --no-progress > runs/dist-gate-eval-1.log 2>&1
$PY -m hiril.evaluate --run runs/dist/gain10-mid-gate__1 --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/dist-gate-evalnoise-1.log 2>&1
$PY -m hiril.evaluate --run runs/dist/gain10-mid-gate__1 --scenarios r1,r2,r3 --episodes 30 --out runs/dist/gain10-mid-gate__1/eval_roads.json --no-progress > runs/dist-gate-evalroads-1.log 2>&1
echo DONE; date -u
