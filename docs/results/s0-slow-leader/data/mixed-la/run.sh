#!/bin/bash
# issue 21, the slow leader: HiRIL with the look-ahead (--lookahead-steps 20, what "auto" makes of it) trained on
# s0_mixed (S0's sedans with IDM desired speeds 4.8-7.2 m/s: slower leaders to close on) instead of s0, seeds 0 and 1,
# embedded, commit e3fc67e. Starts when batch2.sh is DONE. Against: gain10-mid__0-3 on s0 (docs/results/s0-lookahead).
cd /work/la9; export PYTHONPATH=/work/la9
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
true
echo "mixed-la starts $(date -u)"
$PY -m hiril.experiments.compare --arms "mixed-la=hiril --lookahead-steps 20" --scenario s0_mixed --seeds 0 1 \
  --episodes 400 --eval-scenarios 0-5 --eval-episodes 30 --control-noise 0.05 --parallel 2 \
  --out runs/mixed-la --runs-root runs/mixed-la/runs > runs/mixed-la.log 2>&1
echo "compared $(date -u) rc=$?"
for s in 0 1; do
  $PY -m hiril.evaluate --run runs/mixed-la/runs/mixed-la__$s --scenarios r1,r2,r3 --episodes 30 \
    --out runs/mixed-la/runs/mixed-la__$s/eval_roads.json --no-progress > runs/mixed-la-roads-$s.log 2>&1
done
echo DONE; date -u
