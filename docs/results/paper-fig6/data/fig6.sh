#!/bin/bash
# Fig. 6 (issue 16), seeds 0 and 1, from this clone's commit (that of the Fig. 5 runs), after Fig. 7(a).
# The dual-budget arm is the default HiRIL with the expert: Fig. 5's hiril-expert__{0,1} runs, copied.
cd /work/fig5
export PYTHONPATH=/work/fig5
while pgrep -f "runs/fig7a.sh" > /dev/null; do sleep 30; done
date -u; git log --oneline | head -1
mkdir -p runs/paper/fig6
for s in 0 1; do
  [ -d runs/paper/fig6/dual-budget__$s ] || cp -a runs/paper/fig5/hiril-expert__$s runs/paper/fig6/dual-budget__$s
done
/work/main/.venv/bin/python -m hiril.experiments.paper fig6 --seeds 0 1 --episodes 400 --parallel 2 \
  --runs-root runs/paper/fig6 --out runs/paper-out/fig6
echo RC=$?; date -u
