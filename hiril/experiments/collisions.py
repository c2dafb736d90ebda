"""Where a run's training collisions come from: who drove, and how long after a takeover handed back.

    python -m hiril.experiments.collisions RUN_DIR [RUN_DIR ...] [--episodes 0 100] [--out FILE.json]

Reads each run's ``transitions.log`` (hiril.train's and hiril.learner's: the same records), groups
its Transitions by (worker, episode), and puts every episode that ended in a collision (the env's
``collision`` flag on its last step) in one class by the steps before it:

- ``human``: the operator (or the fallback) drove the colliding step: the takeover came too late;
- ``after_handback_1_5`` / ``after_handback_6_10``: the policy drove it, 1-5 or 6-10 steps after a
  takeover handed back (within hiril.metrics.COLLISION_GRACE_STEPS);
- ``after_handback_11_30``, ``after_handback_over_30``: longer after one;
- ``no_takeover``: no step of the episode was taken from the policy.

Also counts handbacks (a step back to the policy after one taken from it) and how many of them a
collision followed within 10 steps, and the mean DU(s, a_RL) over the policy's steps just before its
collisions next to the episode's own mean (is DU up when the policy is about to crash?). Episodes
the learner aborted (EpisodeAbort) are left out. Prints a table per run and the total; ends with ONE
JSON line (also written to ``--out``).
"""

from __future__ import annotations

import json
import sys
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import tyro

from hiril.metrics import COLLISION_GRACE_STEPS

__all__ = ["CLASSES", "CollisionsConfig", "anatomy", "classify"]

CLASSES = ("human", "after_handback_1_5", "after_handback_6_10", "after_handback_11_30", "after_handback_over_30",
           "no_takeover")
"""The classes of a collision, in the order the table prints them (see the module docstring)."""


@dataclass(frozen=True)
class CollisionsConfig:
    """Classify the training collisions of runs by who drove and the steps since the last handback."""

    runs: Annotated[tuple[Path, ...], tyro.conf.Positional]
    """Run directories with a transitions.log (hiril.train --run-dir, hiril.learner --run-dir)."""
    episodes: tuple[int, int] = (0, 100)
    """Episode numbers [first, last) to look at (0 100: the first hundred, where most collisions are)."""
    out: Path | None = None
    """Also write the final JSON line here."""

    def __post_init__(self) -> None:
        lo, hi = self.episodes
        if not 0 <= lo < hi:
            raise ValueError(f"--episodes {lo} {hi}: need 0 <= first < last")
        for r in self.runs:
            if not (Path(r) / "transitions.log").is_file():
                raise FileNotFoundError(f"{r}/transitions.log not found: pass run directories that hiril.train or "
                                        "hiril.learner wrote (with the transition log)")


def classify(taken: list[bool]) -> str:
    """The class of a collision from the episode's steps, ``taken[t]`` = step t was not driven by the
    policy (human or fallback); the last step is the colliding one."""
    if taken[-1]:
        return "human"
    last = max((t for t, x in enumerate(taken) if x), default=None)
    if last is None:
        return "no_takeover"
    k = len(taken) - 1 - last  # steps the policy drove since the handback, the colliding one included
    return ("after_handback_1_5" if k <= 5 else "after_handback_6_10" if k <= 10
            else "after_handback_11_30" if k <= 30 else "after_handback_over_30")


def anatomy(run: Path, episodes: tuple[int, int] = (0, 100)) -> dict[str, Any]:
    """The collision classes, handback counts and DU before collisions of one run (module docstring)."""
    from hiril.transport.codec import Decoder
    from hiril.transport.messages import EpisodeAbort, Transition, TransitionMessage
    from hiril.transport.translog import read_records

    lo, hi = episodes
    dec = Decoder(TransitionMessage)
    steps: dict[tuple[str, int], dict[int, tuple[bool, float, bool]]] = defaultdict(dict)
    aborted: set[tuple[str, int]] = set()
    for _, payload in read_records(Path(run) / "transitions.log"):
        m = dec.decode(payload)
        if not lo <= m.episode < hi:
            continue
        if isinstance(m, EpisodeAbort):
            aborted.add((m.worker, m.episode))
        elif isinstance(m, Transition):  # a re-sent step keeps its first copy (the learner drops repeats)
            steps[(m.worker, m.episode)].setdefault(
                m.step, (m.source != "rl", float(m.du_rl), bool(m.info.get("collision", False))))
    classes: Counter[str] = Counter()
    handbacks = followed = 0
    du_before, du_all = [], []
    n_episodes = 0
    for key, by_step in steps.items():
        if key in aborted:
            continue
        n_episodes += 1
        rows = [by_step[t] for t in sorted(by_step)]
        taken = [r[0] for r in rows]
        collided = rows[-1][2]
        for t in range(1, len(taken)):
            if taken[t - 1] and not taken[t]:
                handbacks += 1
                followed += int(collided and len(taken) - t <= 10)
        if collided:
            classes[classify(taken)] += 1
            if not taken[-1]:
                du_before += [r[1] for r in rows[-5:] if not r[0]]
                du_all += [r[1] for r in rows if not r[0]]
    n = sum(classes.values())
    return {"run": str(run), "episodes": [lo, hi], "episodes_seen": n_episodes, "collisions": n,
            "classes": {c: classes.get(c, 0) for c in CLASSES},
            "within_grace": sum(classes.get(c, 0) for c in ("after_handback_1_5", "after_handback_6_10")),
            "grace_steps": COLLISION_GRACE_STEPS, "handbacks": handbacks, "handbacks_followed_by_collision": followed,
            "du_rl_last5_before_policy_collisions": float(np.mean(du_before)) if du_before else None,
            "du_rl_policy_steps_of_those_episodes": float(np.mean(du_all)) if du_all else None}


def main(cfg: CollisionsConfig) -> dict[str, Any]:
    per_run = [anatomy(r, cfg.episodes) for r in cfg.runs]
    total = {c: sum(r["classes"][c] for r in per_run) for c in CLASSES}
    width = max(len(Path(r["run"]).name) for r in per_run)
    head = ["collisions", *CLASSES, "handbacks", "followed<=10"]
    print(f"episodes {cfg.episodes[0]}-{cfg.episodes[1] - 1}")
    print(f"{'run':{width}s}  " + "  ".join(head))
    for r in per_run:
        vals = [r["collisions"], *r["classes"].values(), r["handbacks"], r["handbacks_followed_by_collision"]]
        print(f"{Path(r['run']).name:{width}s}  " + "  ".join(f"{v:>{len(h)}d}" for v, h in zip(vals, head)))
    out = {"episodes": list(cfg.episodes), "runs": per_run, "total": {"collisions": sum(total.values()), **total}}
    line = json.dumps(out)
    if cfg.out is not None:  # before the print: a reader that closed the pipe early loses nothing
        cfg.out.parent.mkdir(parents=True, exist_ok=True)
        cfg.out.write_text(line + "\n")
    print(line)
    return out


if __name__ == "__main__":
    try:
        main(tyro.cli(CollisionsConfig))
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
