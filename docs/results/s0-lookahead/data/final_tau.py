"""The budget rule's tau at the end of a run, rebuilt from its transitions.log, for runs whose gate
kept no threshold file (distributed runs from before 2026-12-25). The rule (hiril.gate.intervention.
RiskThreshold) moves log tau by threshold_lr * (h_t - rho_t) per executed step, so after N steps

    log tau_N = log tau_risk + threshold_lr * (H - sum_{t < N} rho_t)

with H the steps taken from the policy (human or fallback) and rho_t the schedule: the order of the
steps does not matter (the +-50 clip on log tau is never reached). Checked against an embedded
run's last.pt, which keeps the rule's state. Run from the repository root:

    python docs/results/s0-lookahead/data/final_tau.py RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import msgspec
import numpy as np

from hiril.transport.messages import Transition, TransitionMessage
from hiril.transport.translog import read_records

dec = msgspec.msgpack.Decoder(TransitionMessage)

for run in map(Path, sys.argv[1:]):
    iv = json.loads((run / "config.json").read_text())["intervention"]
    src = [m.source for m in (dec.decode(p) for _, p in read_records(run / "transitions.log"))
           if isinstance(m, Transition)]
    n, h = len(src), sum(s != "rl" for s in src)
    t = np.arange(n, dtype=np.float64)
    decay = iv["budget_decay_steps"]
    frac = np.minimum(t / decay, 1.0) if decay > 0 else np.ones(n)
    rho = iv["budget_start"] + frac * (iv["budget_end"] - iv["budget_start"])
    log_tau = math.log(iv["tau_risk"]) + iv["threshold_lr"] * (h - float(rho.sum()))
    row = {"run": run.name, "steps": n, "taken": h, "log_tau": log_tau, "tau": math.exp(log_tau)}
    ck = run / "checkpoints" / "last.pt"
    if ck.exists():
        import torch

        state = torch.load(ck, weights_only=False)
        if "threshold" in state:
            row["checkpoint_tau"] = math.exp(float(state["threshold"]["log_tau"]))
            row["checkpoint_steps"] = int(state["threshold"]["steps"])
    print(json.dumps(row))
