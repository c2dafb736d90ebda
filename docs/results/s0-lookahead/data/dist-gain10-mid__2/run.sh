#!/bin/bash
# issue 21: look-ahead gain 10 (mid-overlap placement), DISTRIBUTED (hiril.up, 2 workers, 2 stations), seeds 2 and 3,
# commit e3fc67e (the code of seeds 0-1 plus the distributed parity fixes), one after the other.
cd /work/la9; export PYTHONPATH=/work/la9
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
for s in 2 3; do
  echo "dist gain10-mid seed $s starts $(date -u)"
  $PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed $s --lookahead-steps 20 \
    --run-dir runs/dist/gain10-mid__$s > runs/dist-up-$s.log 2>&1
  echo "trained $(date -u) rc=$?"
  $PY -m hiril.evaluate --run runs/dist/gain10-mid__$s --scenarios 0-5 --episodes 30 --no-progress > runs/dist-eval-$s.log 2>&1
  $PY -m hiril.evaluate --run runs/dist/gain10-mid__$s --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/dist-evalnoise-$s.log 2>&1
  $PY -m hiril.evaluate --run runs/dist/gain10-mid__$s --scenarios r1,r2,r3 --episodes 30 --out runs/dist/gain10-mid__$s/eval_roads.json --no-progress > runs/dist-evalroads-$s.log 2>&1
  echo "evaluated seed $s $(date -u)"
done
echo DONE; date -u
