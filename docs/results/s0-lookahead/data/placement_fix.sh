#!/bin/bash
# issue 21: the placement after the rate-limiter fix, from a clone at 046b288 (2026-12-25): local seed 3 beside
# gate seed 1 (03:39-04:50 UTC, beside the test suite), then gate seed 2 (04:40-), then gate seed 3 beside local
# seed 4. "bash runs/batch.sh PLACEMENT SEED PORT".
# issue 21: the placement after the rate-limiter fix, 4+ seeds: placement $1 (local|gate), seed $2, port $3.
cd /work/fix2; export PYTHONPATH=/work/fix2
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
d=runs/dist/$1-gain10__$2
echo "start $1 seed $2 $(date -u)"
$PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed $2 --lookahead-steps 20 --inference $1 \
  --listen tcp/127.0.0.1:$3 --run-dir $d > runs/up-$1-$2.log 2>&1
echo "trained $1 $2 $(date -u) rc=$?"
$PY -m hiril.evaluate --run $d --scenarios 0-5 --episodes 30 --no-progress > runs/eval-$1-$2.log 2>&1
$PY -m hiril.evaluate --run $d --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/evalnoise-$1-$2.log 2>&1
$PY -m hiril.evaluate --run $d --scenarios r1,r2,r3 --episodes 30 --out $d/eval_roads.json --no-progress > runs/evalroads-$1-$2.log 2>&1
echo "evaluated $1 $2 $(date -u)"
