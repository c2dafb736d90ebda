#!/usr/bin/env bash
# Random-takeover control (issue 16): HiRIL with --takeover-score random, seeds 0 and 1, S0, 400 episodes.
set -u
cd /work/exp3
export PYTHONPATH=/work/exp3
PY=/work/main/.venv/bin/python
R=runs/paper/random
echo "commit $(git rev-parse HEAD)" > $R/batch.log
job() {
  s=$1; d=$R/random__$s
  echo "== $(date -u +%FT%TZ) start random__$s" >> $R/batch.log
  $PY -m hiril.train --algo hiril --seed $s --scenario 0 --episodes 400 --operator expert --threads 1 \
      --run-dir $d --no-progress --takeover-score random > $d.train.log 2>&1
  echo "== $(date -u +%FT%TZ) trained random__$s rc=$?" >> $R/batch.log
  touch $d/TRAINED
  $PY -m hiril.evaluate --run $d --scenarios 0-5 --episodes 30 --no-progress > $d.eval.log 2>&1
  $PY -m hiril.evaluate --run $d --checkpoint best.pt --out $d/eval_best.json --scenarios 0-5 --episodes 30 --no-progress > $d.evalbest.log 2>&1
  echo "== $(date -u +%FT%TZ) evaluated random__$s rc=$?" >> $R/batch.log
}
job 0 &
job 1 &
wait
echo "== $(date -u +%FT%TZ) done" >> $R/batch.log
