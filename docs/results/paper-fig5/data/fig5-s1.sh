#!/bin/bash
# Fig. 5 seeds 0 and 1 (issue 16), from this clone's commit; resumes if cut off.
cd /work/fig5
export PYTHONPATH=/work/fig5
date -u; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.experiments.paper fig5 --seeds 0 1 --episodes 400 --parallel 2 \
  --runs-root runs/paper/fig5 --out runs/paper-out/fig5
echo RC=$?; date -u
