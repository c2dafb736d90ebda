#!/bin/bash
# issue 21: the final policies of the distributed runs tested with the expert on call under each
# run's own takeover rule (hiril.evaluate --operator expert), at the tau its gate had at the end
# (rebuilt from transitions.log by final_tau.py: these gates kept no threshold file), S1-S5, 30
# episodes each; the rule-off runs also with the look-ahead (--lookahead-steps 20).
cd /work/idm; export PYTHONPATH=/work/idm
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
for run in /work/fix/runs/dist/local-gain10__1 /work/fix/runs/dist/local-gain10__2 /work/s45/runs/dist/local-gain10__4 /work/s45/runs/dist/local-gain10__5 /work/la10/runs/dist/gate-gain10__2 /work/la10/runs/dist/gate-gain10__3 /work/s45/runs/dist/gate-gain10__4 /work/s45/runs/dist/gate-gain10__5 /work/la10/runs/dist/off__2 /work/la10/runs/dist/off__3; do
  tau=$($PY docs/results/s0-lookahead/data/final_tau.py $run | $PY -c 'import json,sys; print(json.loads(sys.stdin.read())["tau"])')
  name=$(basename $run)
  echo "$name tau $tau"
  $PY -m hiril.evaluate --run $run --scenarios 1-5 --episodes 30 --operator expert --tau-risk $tau --no-progress \
    --out runs/oncall/$name.json | tail -8
  case $name in off__*)
    $PY -m hiril.evaluate --run $run --scenarios 1-5 --episodes 30 --operator expert --tau-risk $tau \
      --lookahead-steps 20 --no-progress --out runs/oncall/$name-la20.json | tail -8;;
  esac
done
date -u
