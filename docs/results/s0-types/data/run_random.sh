#!/bin/bash
# issue 21: train on s0_random (S0's density, the s0_types mixture, positions drawn per episode as S3-S5 draw
# theirs) with the look-ahead at gain 10, seeds 0 and 1. Embedded, one at a time beside another embedded queue.
cd /work/ty2; export PYTHONPATH=/work/ty2
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
job() {  # name arm seed
  $PY -m hiril.experiments.compare --arms "$1=$2" --seeds $3 --episodes 400 --parallel 1 --scenario s0_random \
    --runs-root runs/s0r --out runs/out-$1-s$3 > runs/compare-$1-s$3.log 2>&1
  r=runs/s0r/$1__$3
  $PY -m hiril.evaluate --run $r --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/evalnoise-$1-s$3.log 2>&1
  $PY -m hiril.evaluate --run $r --scenarios r1,r2,r3 --episodes 30 --out $r/eval_roads.json --no-progress > runs/evalroads-$1-s$3.log 2>&1
  echo "$1 seed $3 done $(date -u)"
}
job random-gain10 "hiril --lookahead-steps 20" 0
job random-gain10 "hiril --lookahead-steps 20" 1
echo DONE; date -u
