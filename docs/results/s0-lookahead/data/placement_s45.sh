#!/bin/bash
# issue 21: the placement, seeds 4 and 5: gain 10 (--lookahead-steps 20) with the default placement
# (--inference local) and with --inference gate. Chain $1 (local or gate) on router port $2. Commit 95f4d98; run as "bash runs/batch.sh local 7447" and "bash runs/batch.sh gate 7457" side by side, 2026-12-25 00:29-02:02 UTC.
cd /work/s45; export PYTHONPATH=/work/s45
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
place=$1; port=$2
run() {  # name seed
  local d=runs/dist/$1__$2
  echo "start $1 seed $2 $(date -u)"
  $PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed $2 --lookahead-steps 20 --inference $place --listen tcp/127.0.0.1:$port \
    --run-dir $d > runs/$1-up-$2.log 2>&1
  echo "trained $1 $2 $(date -u) rc=$?"
  $PY -m hiril.evaluate --run $d --scenarios 0-5 --episodes 30 --no-progress > runs/$1-eval-$2.log 2>&1
  $PY -m hiril.evaluate --run $d --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/$1-evalnoise-$2.log 2>&1
  $PY -m hiril.evaluate --run $d --scenarios r1,r2,r3 --episodes 30 --out $d/eval_roads.json --no-progress > runs/$1-evalroads-$2.log 2>&1
  echo "evaluated $1 $2 $(date -u)"
}
run $place-gain10 4
run $place-gain10 5
echo DONE; date -u
