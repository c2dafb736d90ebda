"""The look-ahead as a detector, constant-velocity against IDM traffic: totals per scenario and
driving mode over the rows of alarm_kinds.py (one row per run, scenario, traffic model). Run from the
repository root:

    python docs/results/s0-lookahead/data/idm_detector.py docs/results/s0-lookahead/data/idm_detector.jsonl
"""

from __future__ import annotations

import json
import statistics
import sys
from collections import defaultdict

rows = [json.loads(x) for x in open(sys.argv[1]) if x.startswith("{")]
tot: dict[tuple, dict] = defaultdict(lambda: defaultdict(float))
leads: dict[tuple, list] = defaultdict(list)
for r in rows:
    key = (r["scenario"], "exploring" if r["explore"] else "greedy", r["traffic"])
    for k in ("steps", "alarms", "came_true", "collisions", "caught"):
        tot[key][k] += r[k]
    tot[key]["runs"] += 1
    leads[key] += r["lead"]
print("| scenario | driving | traffic | runs | steps | alarms (% of steps) | alarms that came true "
      "| collisions caught | lead, median (min) steps |")
print("|---|---|---|---|---|---|---|---|---|")
for key in sorted(tot):
    t, ld = tot[key], leads[key]
    prec = f"{100 * t['came_true'] / t['alarms']:.0f}%" if t["alarms"] else "-"
    lead = f"{statistics.median(ld):g} ({min(ld)})" if ld else "-"
    print(f"| S{key[0]} | {key[1]} | {key[2]} | {t['runs']:.0f} | {t['steps']:.0f} | {t['alarms']:.0f} "
          f"({100 * t['alarms'] / t['steps']:.1f}%) | {prec} | {t['caught']:.0f} / {t['collisions']:.0f} | {lead} |")
