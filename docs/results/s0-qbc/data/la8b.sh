#!/bin/bash
# issue 21: the same Q-filter wait with the expert, seed 3 (against s0-qbc's filter from the first update, seed 3:
# 9.75%, and the defaults' seed 3: 6.75%). Commit 88400db. Starts once batch.sh has launched its last job.
cd /work/la8
export PYTHONPATH=/work/la8
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
# (batch.sh had finished when this started)
sleep 30
while [ "$(pgrep -f hiril.train | wc -l)" -ge 2 ]; do sleep 20; done
echo "qbc10k-expert seed 3 starts $(date -u)"
$PY -m hiril.experiments.compare --arms "qbc10k-expert=hiril --bc-filter q --bc-filter-after 10000" \
  --seeds 3 --episodes 400 --parallel 1 --runs-root runs/qbc --out runs/out-expert-s3 > runs/compare-expert-s3.log 2>&1
echo DONE; date -u
