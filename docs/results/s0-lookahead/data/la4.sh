#!/bin/bash
# Issue 21 batch, after the Fig. 6 batch (S0, 400 episodes, embedded unless said):
# 1. /work/la4 (commit 7a63991, the 1 cm placement of seeds 0-2): seed 3 of today's defaults, gain 10, gain 1000;
# 2. /work/la5 (commit 01772ed, the mid-overlap placement): gain inf, seeds 0 and 1;
# 3. /work/la6 (commit b8bdfc8): Q-filtered BC with the erroneous operator, seeds 0 and 1 (against Fig. 5's hiril-erroneous);
# 4. /work/la4: the low-budget point (budget 0.25 -> 0.04, ~9% human steps), defaults and gain 10, seed 3;
# 5. /work/la4: a second distributed seed (1) of gain 10.
while pgrep -f "runs/fig6.sh" > /dev/null; do sleep 30; done
cd /work/la4; export PYTHONPATH=/work/la4
date -u; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.experiments.compare --arms "hiril=hiril" "gain10=hiril --lookahead-steps 20" \
  "gain1000=hiril --lookahead-steps 20 --lookahead-gain 1000" \
  --seeds 3 --episodes 400 --parallel 2 --runs-root runs/s0-lookahead --out runs/s0-lookahead-out-s3
echo "== compare s3 RC=$?"; date -u
cd /work/la5; export PYTHONPATH=/work/la5
date -u; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.experiments.compare --arms "gaininf-mid=hiril --lookahead-steps 20 --lookahead-gain inf" \
  --seeds 0 1 --episodes 400 --parallel 2 --runs-root runs/s0-lookahead --out runs/s0-lookahead-out-inf-mid
echo "== compare inf-mid RC=$?"; date -u
cd /work/la6; export PYTHONPATH=/work/la6
date -u; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.experiments.compare --arms "qbc-erroneous=hiril@erroneous --bc-filter q" \
  --seeds 0 1 --episodes 400 --parallel 2 --runs-root runs/qbc --out runs/qbc-out
echo "== compare qbc RC=$?"; date -u
cd /work/la4; export PYTHONPATH=/work/la4
/work/main/.venv/bin/python -m hiril.experiments.compare --arms "low=hiril --budget-start 0.25 --budget-end 0.04" \
  "low-gain10=hiril --budget-start 0.25 --budget-end 0.04 --lookahead-steps 20" \
  --seeds 3 --episodes 400 --parallel 2 --runs-root runs/s0-lookahead --out runs/s0-lookahead-out-low
echo "== compare low RC=$?"; date -u
/work/main/.venv/bin/python -m hiril.up --workers 2 --operators 2 --episodes 400 --seed 1 --lookahead-steps 20 \
  --run-dir runs/dist-lookahead/gain10__1 --listen tcp/127.0.0.1:7462
echo "== trained rc=$?"; date -u
/work/main/.venv/bin/python -m hiril.evaluate --run runs/dist-lookahead/gain10__1 --scenarios 0-5 --episodes 30 --no-progress
echo "== evaluated rc=$?"; date -u
