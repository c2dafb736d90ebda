#!/usr/bin/env bash
# Distributed S0 evidence batch (issue 14), run from a clone at a recorded commit.
set -u
cd /work/exp
export PYTHONPATH=/work/exp
PY=/work/main/.venv/bin/python
OUT=runs/dist-s0
echo "commit $(git rev-parse HEAD)" > $OUT/batch.log
run() {  # name, extra args
  local name=$1; shift
  echo "== $(date -u +%FT%TZ) start $name: $*" >> $OUT/batch.log
  $PY -m hiril.up --workers 2 --operators 2 --episodes 400 --run-dir $OUT/$name --run $name "$@" \
      > $OUT/$name.up.log 2>&1
  echo "== $(date -u +%FT%TZ) trained $name rc=$?" >> $OUT/batch.log
  $PY -m hiril.evaluate --run $OUT/$name --scenarios 0-5 --episodes 30 --no-progress > $OUT/$name.eval.log 2>&1
  echo "== $(date -u +%FT%TZ) evaluated $name rc=$?" >> $OUT/batch.log
}
run hiril__0 --seed 0 --listen tcp/127.0.0.1:7471
run hiril__1 --seed 1 --listen tcp/127.0.0.1:7472
run novice_expert__0 --seed 0 --model novice expert --listen tcp/127.0.0.1:7473
echo "== $(date -u +%FT%TZ) done" >> $OUT/batch.log
