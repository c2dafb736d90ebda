#!/bin/bash
# issue 21: the look-ahead as a detector, constant velocity against IDM traffic, on the final policies
# of the distributed gain-10 runs (seeds 1-5, both placements) and the rule-off runs: S3 and S5 greedy,
# S0 with exploration noise, 10 episodes each (evaluation seeds 10,000 on).
cd /work/idm; export PYTHONPATH=/work/idm
PY=/work/main/.venv/bin/python
date -u; git log --oneline | head -1
for run in /work/fix/runs/dist/local-gain10__1 /work/fix/runs/dist/local-gain10__2 /work/s45/runs/dist/local-gain10__4 /work/s45/runs/dist/local-gain10__5 /work/la10/runs/dist/gate-gain10__2 /work/la10/runs/dist/gate-gain10__3 /work/s45/runs/dist/gate-gain10__4 /work/s45/runs/dist/gate-gain10__5 /work/la10/runs/dist/off__2 /work/la10/runs/dist/off__3; do
  for sc in 3 5; do for tr in constant idm; do
    $PY docs/results/s0-lookahead/data/alarm_kinds.py $run --scenario $sc --episodes 10 --traffic $tr
  done; done
  for tr in constant idm; do
    $PY docs/results/s0-lookahead/data/alarm_kinds.py $run --scenario 0 --episodes 10 --explore --traffic $tr
  done
done
date -u
