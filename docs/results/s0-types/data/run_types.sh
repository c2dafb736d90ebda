#!/bin/bash
# issue 21: train on s0_types (S0's positions, sedans/trucks/buses/motorcycles drawn per episode) instead of
# S0: does a slow long leader in training fix S3 / S5? Embedded, one at a time (a distributed batch runs beside).
# Arm types-gain10: the look-ahead at gain 10 (compare: s0 gain10-mid seeds 0-3, c9842d5); arm types: defaults.
cd /work/ty1; export PYTHONPATH=/work/ty1
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
job() {  # name arm seed
  $PY -m hiril.experiments.compare --arms "$1=$2" --seeds $3 --episodes 400 --parallel 1 --scenario s0_types \
    --runs-root runs/s0t --out runs/out-$1-s$3 > runs/compare-$1-s$3.log 2>&1
  r=runs/s0t/$1__$3
  $PY -m hiril.evaluate --run $r --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/evalnoise-$1-s$3.log 2>&1
  $PY -m hiril.evaluate --run $r --scenarios r1,r2,r3 --episodes 30 --out $r/eval_roads.json --no-progress > runs/evalroads-$1-s$3.log 2>&1
  echo "$1 seed $3 done $(date -u)"
}
job types-gain10 "hiril --lookahead-steps 20" 0
job types-gain10 "hiril --lookahead-steps 20" 1
job types "hiril" 0
job types-gain10 "hiril --lookahead-steps 20" 2
job types "hiril" 1
echo DONE; date -u
