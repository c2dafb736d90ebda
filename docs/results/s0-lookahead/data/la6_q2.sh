#!/bin/bash
# issue 21, after gain inf seeds 2/3 are launched: (1) gain inf at a lower budget (0.12 -> 0.02), seed 3, in /work/la6
# (commit b8bdfc8, as low-gaininf__3); (2) gain inf distributed (hiril.up), seed 0, in /work/la5 (commit 01772ed).
ntrain() { pgrep -f "hiril.train" | wc -l; }
while ! grep -q "seed 3 starts" /work/la5/runs/gaininf_s23.log; do sleep 20; done
sleep 60
while [ "$(ntrain)" -ge 2 ]; do sleep 20; done
cd /work/la6; export PYTHONPATH=/work/la6
echo "lower starts $(date -u)"; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.experiments.compare \
  --arms "lower-gaininf=hiril --budget-start 0.12 --budget-end 0.02 --lookahead-steps 20 --lookahead-gain inf" \
  --seeds 3 --episodes 400 --parallel 1 --runs-root runs/s0-lookahead --out runs/s0-lookahead-out-lower > runs/compare-lower.log 2>&1 &
sleep 120
while [ "$(ntrain)" -ge 2 ]; do sleep 20; done
cd /work/la5; export PYTHONPATH=/work/la5
echo "distributed starts $(date -u)"; git log --oneline | head -1
/work/main/.venv/bin/python -m hiril.up --workers 2 --operators 2 --episodes 400 --seed 0 --lookahead-steps 20 \
  --lookahead-gain inf --run-dir runs/dist-lookahead/gaininf__0 > runs/dist-gaininf0.log 2>&1
echo "distributed RC=$? $(date -u)"
/work/main/.venv/bin/python -m hiril.evaluate --run runs/dist-lookahead/gaininf__0 --scenarios 0-5 --episodes 30 --no-progress > runs/dist-gaininf0-eval.log 2>&1
echo "eval RC=$? $(date -u)"
wait
echo DONE $(date -u)
