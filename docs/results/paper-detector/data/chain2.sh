#!/usr/bin/env bash
# After fig8: a TD3 run for the detector's twin-Q baseline, then the detector, then Table A3 again.
set -u
cd /work/exp4
export PYTHONPATH=/work/exp4
PY=/work/main/.venv/bin/python
L=runs/paper/chain2.log
for i in $(seq 1 600); do grep -q "fig8 rc" runs/paper/chain.log && break; sleep 15; done
git pull -q /work/main main
echo "commit $(git rev-parse HEAD)" > $L
echo "== $(date -u +%FT%TZ) td3__0" >> $L
$PY -m hiril.train --algo td3 --seed 0 --scenario 0 --episodes 400 --threads 1 --run-dir runs/paper/td3__0 \
    --no-progress > runs/paper/td3__0.train.log 2>&1
echo "== $(date -u +%FT%TZ) td3 rc=$?; detector" >> $L
$PY -m hiril.experiments.paper detector --out runs/paper-out/detector \
    --from-runs /work/exp3/runs/paper/random/hiril__0 /work/exp3/runs/paper/random/hiril__1 \
    --td3-runs runs/paper/td3__0 > runs/paper/detector.log 2>&1
echo "== $(date -u +%FT%TZ) detector rc=$?" >> $L
