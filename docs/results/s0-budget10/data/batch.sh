#!/bin/bash
# issue 21: the <= 10% human-step point (budget 0.2 -> 0.06) with and without the look-ahead, from a clone at 712955f.
cd /work/b10; export PYTHONPATH=/work/b10
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
$PY -m hiril.experiments.compare --arms "gain10-b20=hiril --lookahead-steps 20 --budget-start 0.2 --budget-end 0.06" \
  "hiril-b20=hiril --budget-start 0.2 --budget-end 0.06" --seeds 0 1 --episodes 400 --parallel 2 \
  --eval-scenarios 0-5 --eval-episodes 30 --control-noise 0.05 --runs-root runs/s0 --out runs/out-b20
echo "done $(date -u) rc=$?"
