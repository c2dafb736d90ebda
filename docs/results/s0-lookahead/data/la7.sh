#!/bin/bash
# issue 21: gain 10 with the mid-overlap placement (commit c9842d5), seeds 0-3; issue 23: a compiled
# defaults run, seed 0 (learning parity against hiril__0). Two at a time.
cd /work/la7
export PYTHONPATH=/work/la7
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
ntrain() { pgrep -f "hiril.train" | wc -l; }
job() {  # name arm seed
  $PY -m hiril.experiments.compare --arms "$1=$2" --seeds $3 --episodes 400 --parallel 1 \
    --runs-root runs/s0 --out runs/out-$1-s$3 > runs/compare-$1-s$3.log 2>&1
  for r in runs/s0/$1__$3; do
    $PY -m hiril.evaluate --run $r --scenarios 1-5 --episodes 30 --control-noise 0.05 > runs/evalnoise-$1-s$3.log 2>&1
    $PY -m hiril.evaluate --run $r --scenarios r1,r2,r3 --episodes 30 --out $r/eval_roads.json > runs/evalroads-$1-s$3.log 2>&1
  done
  echo "$1 seed $3 done $(date -u)"
}
for spec in "gain10-mid|hiril --lookahead-steps 20|0" "gain10-mid|hiril --lookahead-steps 20|1" \
            "compiled|hiril --compile|0" "gain10-mid|hiril --lookahead-steps 20|2" "gain10-mid|hiril --lookahead-steps 20|3"; do
  IFS='|' read -r name arm seed <<< "$spec"
  while [ "$(ntrain)" -ge 2 ]; do sleep 20; done
  echo "$name seed $seed starts $(date -u)"
  job "$name" "$arm" "$seed" &
  sleep 60
done
wait
echo DONE; date -u
