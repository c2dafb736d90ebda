#!/bin/bash
# issue 21: Q-filtered BC that waits 10,000 updates (~ the first 60 episodes), erroneous operator, seeds 0 and 1
# (commit 88400db). Starts once /work/la7's batch has launched its last job; two trainings at a time overall.
cd /work/la8
export PYTHONPATH=/work/la8
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
until grep -q "gain10-mid seed 3 starts" /work/la7/runs/batch.log; do sleep 30; done
ntrain() { pgrep -f "hiril.train" | wc -l; }
for seed in 0 1; do
  while [ "$(ntrain)" -ge 2 ]; do sleep 20; done
  echo "qbc-after seed $seed starts $(date -u)"
  ( $PY -m hiril.experiments.compare --arms "qbc10k-erroneous=hiril@erroneous --bc-filter q --bc-filter-after 10000" \
      --seeds $seed --episodes 400 --parallel 1 --runs-root runs/qbc --out runs/out-s$seed > runs/compare-s$seed.log 2>&1
    echo "seed $seed done $(date -u)" ) &
  sleep 60
done
wait
echo DONE; date -u
