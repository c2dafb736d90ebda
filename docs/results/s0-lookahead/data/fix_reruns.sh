#!/bin/bash
# issue 21: the placement after the rate-limiter fix (9e7a5e3: the learner holds the workers
# throughout a periodic evaluation), 2026-12-25 01:53-02:48 UTC, "bash runs/batch.sh 1 7477" and "bash runs/batch.sh 2 7487" side by side. gain 10 (--lookahead-steps 20) with the default placement
# (--inference local), seed $1, router port $2; seeds 1 and 2 were the weakest before the fix.
cd /work/fix; export PYTHONPATH=/work/fix
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
d=runs/dist/local-gain10__$1
echo "start seed $1 $(date -u)"
$PY -m hiril.up --workers 2 --operators 2 --episodes 400 --seed $1 --lookahead-steps 20 --inference local \
  --listen tcp/127.0.0.1:$2 --run-dir $d > runs/up-$1.log 2>&1
echo "trained $1 $(date -u) rc=$?"
$PY -m hiril.evaluate --run $d --scenarios 0-5 --episodes 30 --no-progress > runs/eval-$1.log 2>&1
$PY -m hiril.evaluate --run $d --scenarios 1-5 --episodes 30 --control-noise 0.05 --no-progress > runs/evalnoise-$1.log 2>&1
$PY -m hiril.evaluate --run $d --scenarios r1,r2,r3 --episodes 30 --out $d/eval_roads.json --no-progress > runs/evalroads-$1.log 2>&1
echo "evaluated $1 $(date -u)"
