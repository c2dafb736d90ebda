"""How far behind the learner the weights that acted were, from a distributed run's transitions.log:
each Transition carries the ``weight_version`` its action came from; the learner publishes a version
every 50 updates (hiril.learner --publish-every) and, at UTD 1 after 256 rows (--learning-starts),
has made about (rows received - 256) updates by the i-th row. So the lag of row i, in versions, is
about (i - 256) / 50 - weight_version. Run from the repository root on a run directory's log:

    python docs/results/s0-lookahead/data/weight_lag.py RUN/transitions.log [...]
"""

from __future__ import annotations

import sys

import msgspec
import numpy as np

from hiril.agents.options import LearnConfig
from hiril.learner.service import LearnerConfig
from hiril.transport.messages import Transition, TransitionMessage
from hiril.transport.translog import read_records

PUBLISH_EVERY, LEARNING_STARTS = LearnerConfig.publish_every, LearnConfig.learning_starts

dec = msgspec.msgpack.Decoder(TransitionMessage)
for path in sys.argv[1:]:
    versions = np.array([m.weight_version for m in (dec.decode(p) for _, p in read_records(path))
                         if isinstance(m, Transition)])
    lag = (np.arange(len(versions)) - LEARNING_STARTS) / PUBLISH_EVERY - versions
    lag = lag[LEARNING_STARTS:]
    print(f"{path}: {len(versions)} transitions; lag in versions: p50 {np.percentile(lag, 50):.1f}, "
          f"p90 {np.percentile(lag, 90):.1f}, p99 {np.percentile(lag, 99):.1f}")
