#!/bin/bash
# issue 21: the <= 10% human-step point with the human time front-loaded (budget 0.8 -> 0.03 over 10,000 steps
# instead of 30,000), with and without the look-ahead, from the clone at 712955f.
cd /work/b10; export PYTHONPATH=/work/b10
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
$PY -m hiril.experiments.compare \
  --arms "gain10-front=hiril --lookahead-steps 20 --budget-start 0.8 --budget-end 0.03 --budget-decay-steps 10000" \
  "hiril-front=hiril --budget-start 0.8 --budget-end 0.03 --budget-decay-steps 10000" --seeds 0 1 --episodes 400 \
  --parallel 2 --eval-scenarios 0-5 --eval-episodes 30 --control-noise 0.05 --runs-root runs/s0 --out runs/out-front
echo "seeds 0 1 done $(date -u) rc=$?"
$PY -m hiril.experiments.compare \
  --arms "gain10-front=hiril --lookahead-steps 20 --budget-start 0.8 --budget-end 0.03 --budget-decay-steps 10000" \
  --seeds 2 --episodes 400 --parallel 1 --eval-scenarios 0-5 --eval-episodes 30 --control-noise 0.05 \
  --runs-root runs/s0 --out runs/out-front-s2
echo "done $(date -u) rc=$?"
