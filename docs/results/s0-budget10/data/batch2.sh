#!/bin/bash
# issue 21: the <= 10% human-step point, seed 2 of both arms (one at a time), from the clone at 712955f.
cd /work/b10; export PYTHONPATH=/work/b10
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
$PY -m hiril.experiments.compare --arms "gain10-b20=hiril --lookahead-steps 20 --budget-start 0.2 --budget-end 0.06" \
  "hiril-b20=hiril --budget-start 0.2 --budget-end 0.06" --seeds 2 --episodes 400 --parallel 1 \
  --eval-scenarios 0-5 --eval-episodes 30 --control-noise 0.05 --runs-root runs/s0 --out runs/out-b20-s2
echo "done $(date -u) rc=$?"
