#!/bin/bash
# issue 21: gain inf with the mid-overlap placement (commit 01772ed), seeds 2 and 3, each started when a core frees.
cd /work/la5
export PYTHONPATH=/work/la5
ntrain() { pgrep -f "hiril.train" | wc -l; }
date -u; git log --oneline | head -1
for s in 2 3; do
  while [ "$(ntrain)" -ge 2 ]; do sleep 20; done
  echo "seed $s starts $(date -u)"
  /work/main/.venv/bin/python -m hiril.experiments.compare --arms "gaininf-mid=hiril --lookahead-steps 20 --lookahead-gain inf" \
    --seeds $s --episodes 400 --parallel 1 --runs-root runs/s0-lookahead --out runs/s0-lookahead-out-inf-mid-s$s > runs/compare-s$s.log 2>&1 &
  sleep 90
done
wait
echo DONE; date -u
