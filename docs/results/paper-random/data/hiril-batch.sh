#!/usr/bin/env bash
# Embedded re-check of the reference (seed 0) on the code of this clone's commit.
set -u
cd /work/exp2
export PYTHONPATH=/work/exp2
PY=/work/main/.venv/bin/python
echo "commit $(git rev-parse HEAD)" > runs/emb/batch.log
echo "== $(date -u +%FT%TZ) start hiril__0" >> runs/emb/batch.log
$PY -m hiril.train --algo hiril --seed 0 --scenario 0 --episodes 400 --operator expert --threads 1 \
    --run-dir runs/emb/hiril__0 --no-progress > runs/emb/hiril__0.train.log 2>&1
echo "== $(date -u +%FT%TZ) trained rc=$?" >> runs/emb/batch.log
$PY -m hiril.evaluate --run runs/emb/hiril__0 --scenarios 0-5 --episodes 30 --no-progress > runs/emb/hiril__0.eval.log 2>&1
echo "== $(date -u +%FT%TZ) evaluated rc=$?" >> runs/emb/batch.log
