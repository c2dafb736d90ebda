#!/usr/bin/env bash
# After the random-control batch (/work/exp3): Table A3 alone on the machine, then the Fig. 8 ablation.
set -u
cd /work/exp4
export PYTHONPATH=/work/exp4
PY=/work/main/.venv/bin/python
L=runs/paper/chain.log
echo "commit $(git rev-parse HEAD)" > $L
for i in $(seq 1 200); do grep -q "done" /work/exp3/runs/paper/random/batch.log && break; sleep 15; done
echo "== $(date -u +%FT%TZ) random batch done; cost" >> $L
$PY -m hiril.experiments.paper cost --out runs/paper-out/cost > runs/paper/cost.log 2>&1
echo "== $(date -u +%FT%TZ) cost rc=$?; fig8" >> $L
$PY -m hiril.experiments.paper fig8 --seeds 0 1 --episodes 400 --parallel 2 --out runs/paper-out/fig8 > runs/paper/fig8.log 2>&1
echo "== $(date -u +%FT%TZ) fig8 rc=$?" >> $L
