"""The slow leader (issue 21): what a final policy sees of the vehicle ahead in its lane before it
rear-ends it on S3 / S5, whether it brakes, and how much braking behind a closing leader its replay
holds at the end of training. Run from the repository root:

    python docs/results/s0-slow-leader/data/slow_leader.py RUN_DIR [RUN_DIR ...] [--episodes 30] [--out F.json]

Part 1 drives the run's final policy (checkpoints/last.pt) greedily on S3 and S5 over hiril.evaluate's
test seeds (10,000 + k: the same episodes its eval.json scored). Every step it reads the leader block
of the kinematic observation (block 0 of the default "lanes" slots: the nearest vehicle ahead in the
ego's lane; bumper gap along the road, relative speed, length) and the policy's accel command. For
each collision it records the partner's block (the one with the smallest gap after the step), the
last 3 s before it: the smallest time to collision (gap / closing speed) and the accel commands,
and whether the policy ever braked (accel < 0) in that window.

Part 2 reads the replay of checkpoints/last.pt (the last replay.capacity steps, all of S0): the
rows with a leader closing in (time to collision under 2 s / 4 s), how many of them the operator
drove, and the accel command taken there, against the same counts on the S3 / S5 steps of part 1.
Part 3 counts the same over every step of the run (its transitions.log), per 100 episodes: was the
situation ever in the data, and who drove it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from hiril.train.evaluate import env_for_run, load_policy
from hiril.train.rundir import RunDir

EGO, BLOCK = 12, 9
ROLES = ("leader", "follower", "left ahead", "left behind", "right ahead", "right behind")
TEST_SEED = 10_000  # hiril.evaluate's first test seed


def leader(obs: np.ndarray, max_speed: float) -> dict | None:
    """The leader block of a kinematic observation [12 + 9 K] ("lanes" slots), or None when absent:
    bumper gap (m), closing speed (m/s, > 0 when the ego gains on it), length (m), ego speed (m/s)."""
    b = obs[EGO:EGO + BLOCK]
    if b[0] <= 0.5:
        return None
    gap, closing = float(b[1]) * 30.0, -float(b[3]) * 10.0
    return {"gap": gap, "closing": closing, "length": float(b[7]) * 10.0, "v": float(obs[0]) * max_speed,
            "ttc": gap / closing if closing > 1e-3 else float("inf")}


def nearest_role(obs: np.ndarray) -> str:
    """The role of the block with the smallest |gap| (the partner of a collision just happened)."""
    best = None
    for j, role in enumerate(ROLES):
        b = obs[EGO + BLOCK * j:EGO + BLOCK * (j + 1)]
        if b[0] > 0.5:
            g = abs(float(b[1])) + abs(float(b[2]))
            if best is None or g < best[0]:
                best = (g, role)
    return best[1] if best else "none"


def greedy_on(run: Path, scenario: str, episodes: int) -> dict:
    cfg = RunDir(run).config()
    env = env_for_run(cfg, scenario)
    max_speed = float(env.unwrapped.model.max_speed)
    agent = load_policy(run, "last.pt", env.observation_space.shape, int(env.action_space.shape[0]))
    hz = int(round(1.0 / env.unwrapped.cfg.step_length))
    out = {"episodes": 0, "collisions": [], "steps": 0, "close_2s": 0, "close_2s_braking": 0,
           "close_4s": 0, "close_4s_braking": 0, "leader_lengths": []}
    for k in range(episodes):
        obs, _ = env.reset(seed=TEST_SEED + k)
        trace: list[dict] = []
        done, info = False, {}
        while not done:
            a = agent.act(obs[None], explore=False)[0]
            lead = leader(obs, max_speed)
            trace.append({"lead": lead, "accel": float(a[1]), "steer": float(a[0])})
            if lead is not None and lead["ttc"] < 4.0:
                out["close_4s"] += 1
                out["close_4s_braking"] += int(a[1] < 0)
                if lead["ttc"] < 2.0:
                    out["close_2s"] += 1
                    out["close_2s_braking"] += int(a[1] < 0)
            obs, _, term, trunc, info = env.step(a)
            done = term or trunc
        out["episodes"] += 1
        out["steps"] += len(trace)
        first = next((t["lead"] for t in trace if t["lead"] is not None), None)
        if first is not None:
            out["leader_lengths"].append(first["length"])
        if info.get("collision"):
            window = trace[-3 * hz:]
            ttcs = [t["lead"]["ttc"] for t in window if t["lead"] is not None]
            accels = [t["accel"] for t in window]
            out["collisions"].append({
                "episode": k, "seed": TEST_SEED + k, "step": len(trace), "partner_role": nearest_role(obs),
                "partner": info.get("collision_with"),
                "leader_at_3s": trace[-3 * hz]["lead"] if len(trace) >= 3 * hz else None,
                "min_ttc_3s": min(ttcs) if ttcs else None,
                "braked_3s": any(x < 0 for x in accels),
                "mean_accel_3s": float(np.mean(accels)),
                "accel_last_1s": [round(x, 2) for x in accels[-hz:]],
                "steer_last_1s": [round(t["steer"], 2) for t in window[-hz:]],
            })
    env.close()
    return out


def replay_counts(run: Path) -> dict:
    state = torch.load(RunDir(run).checkpoints / "last.pt", weights_only=False)
    rep = state["replay"]
    parts = [rep["data"], rep.get("human_data") or {}]
    obs = np.concatenate([np.asarray(p["obs"]) for p in parts if "obs" in p and len(p["obs"])])
    act = np.concatenate([np.asarray(p["action"]) for p in parts if "action" in p and len(p["action"])])
    delta = np.concatenate([np.asarray(p["delta"]) for p in parts if "delta" in p and len(p["delta"])]).astype(bool)
    b = obs[:, EGO:EGO + BLOCK]
    present = b[:, 0] > 0.5
    gap, closing = b[:, 1] * 30.0, -b[:, 3] * 10.0
    ttc = np.where(present & (closing > 1e-3), gap / np.maximum(closing, 1e-3), np.inf)
    length = b[:, 7] * 10.0
    out = {"rows": int(len(obs)), "human_rows": int(delta.sum()), "leader_rows": int(present.sum())}
    for name, sel in (("close_2s", ttc < 2.0), ("close_4s", ttc < 4.0)):
        out[name] = int(sel.sum())
        out[name + "_human"] = int((sel & delta).sum())
        out[name + "_braking"] = int((sel & (act[:, 1] < 0)).sum())
        out[name + "_long_leader"] = int((sel & (length > 8.0)).sum())
    out["closing_p99"] = float(np.percentile(closing[present], 99)) if present.any() else None
    out["leader_length_max"] = float(length[present].max()) if present.any() else None
    out["long_leader_rows"] = int((present & (length > 8.0)).sum())
    return out


def log_counts(run: Path) -> dict | None:
    """Part 3: closing-leader steps over the whole run (transitions.log), per 100 episodes."""
    from hiril.transport.codec import Decoder
    from hiril.transport.messages import Transition, TransitionMessage
    from hiril.transport.translog import read_records

    path = run / "transitions.log"
    if not path.exists():
        return None
    dec = Decoder(TransitionMessage)
    out: dict[str, dict[str, int]] = {}
    for _, payload in read_records(path):
        m = dec.decode(payload)
        if not isinstance(m, Transition):
            continue
        o = np.frombuffer(m.obs, np.float32)
        lead = leader(o, 10.0)
        key = f"{100 * (m.episode // 100)}-{100 * (m.episode // 100) + 99}"
        c = out.setdefault(key, {"steps": 0, "human": 0, "close_4s": 0, "close_4s_human": 0, "close_2s": 0,
                                 "close_2s_human": 0, "long_leader": 0})
        c["steps"] += 1
        c["human"] += int(bool(m.delta))
        if lead is not None:
            c["long_leader"] += int(lead["length"] > 8.0)
            for name, lim in (("close_4s", 4.0), ("close_2s", 2.0)):
                if lead["ttc"] < lim:
                    c[name] += 1
                    c[name + "_human"] += int(bool(m.delta))
    return dict(sorted(out.items(), key=lambda kv: int(kv[0].split("-")[0])))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--scenarios", default="3,5")
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    result = {}
    for run in a.runs:
        if not (run / "checkpoints" / "last.pt").exists():
            print(f"{run}: no checkpoints/last.pt", file=sys.stderr)
            return 2
        r = {"replay": replay_counts(run), "log": log_counts(run)}
        for s in a.scenarios.split(","):
            r[f"s{s}"] = greedy_on(run, s, a.episodes)
        result[str(run)] = r
        g = {k: v for k, v in r.items() if k not in ("replay", "log")}
        print(run, json.dumps({"replay": r["replay"], "log": r["log"], **{k: {**v, "collisions": len(v["collisions"]),
                                                               "leader_lengths": None} for k, v in g.items()}}))
    if a.out is not None:
        a.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
