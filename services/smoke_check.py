"""Watch a running stack's metrics until every requirement holds, or time runs out.

    python services/smoke_check.py --zenoh tcp/127.0.0.1:7447 --run smoke --timeout-s 90 \
        --need learner:train/updates --need gate:human/human_steps

Subscribes to ``hiril/<run>/v1/metrics/**`` (the Metrics every process publishes) and
keeps the latest value of each metric per process. A requirement ``ROLE:METRIC`` holds
when some process of ROLE reports METRIC > 0. Exits 0 as soon as all hold, 1 when
``--timeout-s`` passes first; either way it prints the latest metrics of every process
it heard and, last, one JSON line with the verdict and the values checked.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from hiril.transport.codec import Decoder, Rejected
from hiril.transport.keys import ROLES, Keys
from hiril.transport.messages import Metrics
from hiril.transport.session import Node


def parse_need(text: str) -> tuple[str, str]:
    """``ROLE:METRIC`` -> (role, metric); ValueError naming the fix otherwise."""
    role, sep, metric = text.partition(":")
    if not sep or not metric or role not in ROLES:
        raise ValueError(f"--need {text!r}: use ROLE:METRIC with ROLE one of {', '.join(ROLES)}, "
                         "e.g. learner:train/updates")
    return role, metric


def best(latest: dict[tuple[str, str], dict[str, float]], role: str, metric: str) -> float:
    """The largest value of ``metric`` reported by any process of ``role`` (0 when none)."""
    return max((v.get(metric, 0.0) for (r, _), v in latest.items() if r == role), default=0.0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--zenoh", default="tcp/127.0.0.1:7447")
    p.add_argument("--run", default="default")
    p.add_argument("--timeout-s", type=float, default=90.0)
    p.add_argument("--need", action="append", default=[], metavar="ROLE:METRIC")
    p.add_argument("--expect", action="append", default=[], metavar="ROLE:METRIC=VALUE",
                   help="also require that some process of ROLE reports METRIC equal to VALUE")
    a = p.parse_args(argv)
    try:
        needs = [parse_need(n) for n in a.need]
        expects = [(*parse_need(e.rpartition("=")[0]), float(e.rpartition("=")[2])) for e in a.expect]
    except ValueError as exc:
        p.error(f"{exc} (--expect: ROLE:METRIC=VALUE)")
    if not (needs or expects) or a.timeout_s <= 0:
        p.error("give at least one --need ROLE:METRIC and a --timeout-s > 0")

    keys, dec = Keys(a.run), Decoder(Metrics)
    latest: dict[tuple[str, str], dict[str, float]] = {}
    t0 = time.monotonic()
    ok = False
    with Node.connect(a.zenoh, keys, "station", "smoke-check", timeout_s=min(30.0, a.timeout_s)) as node:
        sub = node.subscribe(keys.metrics_all)
        while time.monotonic() - t0 < a.timeout_s:
            item = sub.get(timeout=1.0)
            if item is None:
                continue
            msg = dec.decode(item.payload, key=item.key)
            if isinstance(msg, Rejected):
                continue
            latest[(msg.role, msg.sender)] = dict(msg.values)
            if all(best(latest, r, m) > 0 for r, m in needs) and all(
                    any(v.get(m) == x for (rr, _), v in latest.items() if rr == r) for r, m, x in expects):
                ok = True
                break
    for (role, sender), values in sorted(latest.items()):
        shown = {k: v for k, v in sorted(values.items()) if not k.startswith("transport/rejected/")}
        print(f"{role:8s} {sender}: {json.dumps(shown)}")
    checked = {f"{r}:{m}": best(latest, r, m) for r, m in needs}
    checked.update({f"{r}:{m}=={x:g}": [v.get(m) for (rr, _), v in latest.items() if rr == r] for r, m, x in expects})
    print(json.dumps({"ok": ok, "elapsed_s": round(time.monotonic() - t0, 1), "checked": checked,
                      "processes": len(latest)}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
