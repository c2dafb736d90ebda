#!/bin/bash
# issue 21: the same-code baseline of the distributed look-ahead runs: hiril.up, 2 workers, 2 stations, look-ahead
# OFF (--lookahead-steps 0; e3fc67e's default), seeds 0 and 1, commit e3fc67e. Starts when batch.sh is DONE.
cd /work/la9; export PYTHONPATH=/work/la9
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
until grep -q "^DONE" runs/batch.log; do sleep 20; done
for s in 0 1; do
  echo "dist off seed $s starts $(date -u)"
  $PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed $s --lookahead-steps 0 \
    --run-dir runs/dist/off__$s > runs/dist-off-up-$s.log 2>&1
  echo "trained $(date -u) rc=$?"
  $PY -m hiril.evaluate --run runs/dist/off__$s --scenarios 0-5 --episodes 30 --no-progress > runs/dist-off-eval-$s.log 2>&1
  $PY -m hiril.evaluate --run runs/dist/off__$s --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/dist-off-evalnoise-$s.log 2>&1
  $PY -m hiril.evaluate --run runs/dist/off__$s --scenarios r1,r2,r3 --episodes 30 --out runs/dist/off__$s/eval_roads.json --no-progress > runs/dist-off-evalroads-$s.log 2>&1
  echo "evaluated seed $s $(date -u)"
done
echo DONE; date -u
