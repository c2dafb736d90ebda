#!/bin/bash
# issue 21: the look-ahead off in the distributed runtime with the default placement (--inference local),
# seeds 2 and 3, to set beside dist-gain10-mid__2/3 (seeds 0-1 of the off rule ran 12-24 at e3fc67e). Commit 4a1bf8b.
cd /work/la10; export PYTHONPATH=/work/la10
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
run() {  # name seed lookahead
  local d=runs/dist/$1__$2
  echo "start $1 seed $2 $(date -u)"
  $PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed $2 --lookahead-steps $3 \
    --run-dir $d > runs/$1-up-$2.log 2>&1
  echo "trained $1 $2 $(date -u) rc=$?"
  $PY -m hiril.evaluate --run $d --scenarios 0-5 --episodes 30 --no-progress > runs/$1-eval-$2.log 2>&1
  $PY -m hiril.evaluate --run $d --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/$1-evalnoise-$2.log 2>&1
  $PY -m hiril.evaluate --run $d --scenarios r1,r2,r3 --episodes 30 --out $d/eval_roads.json --no-progress > runs/$1-evalroads-$2.log 2>&1
  echo "evaluated $1 $2 $(date -u)"
}
run off 2 0
run off 3 0
echo DONE; date -u
