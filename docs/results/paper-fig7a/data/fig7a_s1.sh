#!/bin/bash
# Fig. 7(a) (issue 16), seed 1, from this clone's commit (that of the Fig. 5 runs and of seed 0).
# The budget-end 0.1 arm is the default HiRIL with the expert: Fig. 5's hiril-expert__1 run, copied.
cd /work/fig5
export PYTHONPATH=/work/fig5
date -u; git log --oneline | head -1
[ -d runs/paper/fig7a/budget0.1__1 ] || cp -a runs/paper/fig5/hiril-expert__1 runs/paper/fig7a/budget0.1__1
/work/main/.venv/bin/python -m hiril.experiments.paper fig7a --seeds 0 1 --episodes 400 --parallel 2 \
  --sweep-tau 0.1 0.3 1.0 --sweep-budget 0.03 0.1 0.2 \
  --runs-root runs/paper/fig7a --out runs/paper-out/fig7a
echo RC=$?; date -u
