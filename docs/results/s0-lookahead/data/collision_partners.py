"""Which neighbour each training collision of episodes 0-99 was with: the observation block nearest the
ego (smallest |gap|) after the colliding step, in the default observation (one block per neighbour
role, bumper gaps). Run from the repository root:

    python docs/results/s0-lookahead/data/collision_partners.py RUN_DIR ...
"""

from __future__ import annotations

import collections
import sys

import numpy as np

from hiril.transport.codec import Decoder
from hiril.transport.messages import Transition, TransitionMessage
from hiril.transport.translog import read_records

ROLES = ("leader", "follower", "left ahead", "left behind", "right ahead", "right behind")

dec = Decoder(TransitionMessage)
for run in sys.argv[1:]:
    kinds: collections.Counter[str] = collections.Counter()
    for _, p in read_records(run + "/transitions.log"):
        m = dec.decode(p)
        if m.episode >= 100:
            break
        if isinstance(m, Transition) and m.info.get("collision"):
            o = np.frombuffer(m.next_obs, np.float32)
            best = None
            for j in range(len(ROLES)):
                b = o[12 + 9 * j:21 + 9 * j]
                if b[0] > 0.5:
                    g = abs(b[1] * 30) + abs(b[2] * 30)
                    if best is None or g < best[0]:
                        best = (g, j)
            kinds[ROLES[best[1]] if best else "none"] += 1
    print(run.rstrip("/").split("/")[-1], dict(kinds))
