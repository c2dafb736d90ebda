#!/bin/bash
# Issue 21, commit b8bdfc8 (today's placement, Q-filtered BC): gain inf at the low budget (seed 3, against la4's low__3)
# and Q-filtered BC with the expert (seed 0, against Fig. 5's hiril-expert__0), one job per core.
cd /work/la6; export PYTHONPATH=/work/la6
date -u; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.experiments.compare --arms "low-gaininf=hiril --budget-start 0.25 --budget-end 0.04 --lookahead-steps 20 --lookahead-gain inf" \
  "qbc-expert=hiril --bc-filter q" --seeds 3 --episodes 400 --parallel 2 --runs-root runs/b --out runs/b-out
echo "== RC=$?"; date -u
