"""Evaluate a trained policy alone (no human) on test scenarios (paper §6.3).

    python -m hiril.evaluate --run runs/s0__hiril__0__... --scenarios 1-5 --episodes 30 [--control-noise 0.05]

Greedy actor (no exploration noise), the same seed sequence in every scenario. Prints a
table and writes ``eval[_noise{std}].json`` (+ .md) into the run directory (or --out).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hiril.agents import agent_from_state
from hiril.metrics import EpisodeMetrics, EpisodeRecorder, summarize
from hiril.train.rundir import RunDir

log = logging.getLogger(__name__)


def parse_scenarios(text: str) -> list[str]:
    """"1-5" -> ["1".."5"], "0,2,4" -> ["0", "2", "4"], a path stays a path."""
    out: list[str] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part and all(p.strip().isdigit() for p in part.split("-", 1)):
            lo, hi = (int(p) for p in part.split("-", 1))
            if lo > hi:
                raise ValueError(f"scenario range {part!r} is empty: write low-high, e.g. 1-5")
            out.extend(str(i) for i in range(lo, hi + 1))
        else:
            out.append(part)
    if not out:
        raise ValueError(f"no scenarios in {text!r}; use e.g. 1-5 or 0,2,4")
    return out


@dataclass(frozen=True)
class EvalConfig:
    """Greedy evaluation of a run's checkpoint."""

    run: Path
    """Run directory written by hiril.train."""
    scenarios: str = "1-5"
    """Scenarios to test: a range (1-5), a list (0,2,4) or scenario spec paths."""
    episodes: int = 30
    """Episodes per scenario (the paper: 30, same seed sequence in every scenario)."""
    control_noise: float = 0.0
    """Gaussian control noise std as a fraction of the control range (paper §6.3: 0.05)."""
    checkpoint: str = "last.pt"
    """Checkpoint file in run/checkpoints/."""
    seed: int = 10_000
    """First evaluation seed (kept apart from the training seeds)."""
    out: Path | None = None
    """Output JSON path (default: run/eval[_noise{std}].json)."""
    progress: bool = True

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if not 0.0 <= self.control_noise <= 1.0:
            raise ValueError(f"control_noise is a fraction of the control range in [0, 1], got {self.control_noise}")


def load_policy(run: Path, checkpoint: str, obs_shape: tuple[int, ...], act_dim: int, info: dict | None = None):
    """The agent of ``run`` with its checkpoint loaded; ``info`` (if given) gets the checkpoint's episode."""
    rd = RunDir(run)
    ckpt = rd.checkpoints / checkpoint
    if not ckpt.exists():
        raise FileNotFoundError(f"checkpoint {ckpt} not found; train first or pick one of "
                                f"{sorted(p.name for p in rd.checkpoints.glob('*.pt'))}")
    state = torch.load(ckpt, weights_only=False)
    if info is not None:
        info["episode"] = int(state.get("episode", -1))
    return agent_from_state(state["agent"], obs_shape, act_dim)


def env_for_run(run_cfg: dict, scenario: str):
    """A DriveEnv on ``scenario`` with the observation the run trained on (its config.json): a
    config from before ``obs_gaps`` existed means centre offsets, the observation of those runs."""
    from hiril.env import DriveEnv, EnvConfig

    return DriveEnv(scenario, obs=run_cfg.get("obs", "kinematic"),
                    config=EnvConfig(obs_gaps=run_cfg.get("obs_gaps", False),
                                      obs_slots=run_cfg.get("obs_slots", "nearest")))


def greedy_episodes(env, agent, seeds: Iterable[int], stop: Callable[[], bool] | None = None) -> list[EpisodeMetrics]:
    """Run the agent's greedy actor (no exploration, no human) for one episode per seed; ``stop()``
    true before an episode ends the evaluation there (a service asked to shut down)."""
    eps = []
    for k, seed in enumerate(seeds):
        if stop is not None and stop():
            break
        obs, _ = env.reset(seed=int(seed))
        rec = EpisodeRecorder(k)
        done = False
        while not done:
            a = agent.act(obs[None], explore=False)[0]
            obs, r, term, trunc, info = env.step(a)
            rec.step(float(r), 0.0, False, info)
            done = term or trunc
        eps.append(rec.finish(seed=int(seed)))
    return eps


def periodic_eval(rundir: RunDir, env, agent, episode: int, env_steps: int, first_seed: int, episodes: int,
                  best: tuple[float, float] | None, config: dict,
                  stop: Callable[[], bool] | None = None) -> tuple[dict[str, float] | None, tuple[float, float] | None]:
    """The periodic greedy evaluation of a training run (hiril.train and hiril.learner): ``episodes``
    greedy episodes on validation seeds from ``first_seed``, a row in eval.jsonl (and its ``eval/``
    scalars at ``env_steps`` in the event files, when the run writes them), and
    checkpoints/best.pt when this one is at least as good as ``best`` (success, then reward).
    Returns (row, the new best); (None, best) when ``stop()`` cut it short (nothing written)."""
    eps = greedy_episodes(env, agent, range(first_seed, first_seed + episodes), stop)
    if len(eps) < episodes:
        return None, best
    row = summary_row(eps)
    row = {"episode": episode, "env_steps": env_steps, **row}
    rundir.append("eval.jsonl", row, step=env_steps)  # and eval/ scalars, where the run writes event files
    key = (row["success_rate"], row["mean_reward"])
    if best is None or key >= best:
        best = key
        rundir.checkpoints.mkdir(parents=True, exist_ok=True)
        tmp = rundir.checkpoints / "best.pt.tmp"
        torch.save({"agent": agent.state_dict(), "episode": episode, "eval": row, "config": config}, tmp)
        tmp.replace(rundir.checkpoints / "best.pt")
    log.info("greedy eval after %d episodes: success %.2f, collision %.2f", episode, row["success_rate"],
             row["collision_rate"])
    return row, best


def summary_row(eps: list[EpisodeMetrics]) -> dict[str, float]:
    """The per-scenario figures of an evaluation (success, collision, off-road, distance, reward)."""
    s = summarize(eps)
    return {"episodes": s.episodes, "success_rate": s.success_rate, "collision_rate": s.collision_rate,
            "mean_distance_m": s.mean_distance_m, "mean_reward": s.mean_reward,
            "off_road_rate": float(np.mean([e.off_road for e in eps]))}


def evaluate(config: EvalConfig) -> dict:
    from tqdm.auto import tqdm

    from hiril.env import ControlNoise

    run_cfg = RunDir(config.run).config()
    results: dict[str, dict] = {}
    agent = None
    ck_info: dict = {}
    scenarios = parse_scenarios(config.scenarios)
    bar = tqdm(total=len(scenarios) * config.episodes, disable=not config.progress, unit="ep")
    for scen in scenarios:
        env = env_for_run(run_cfg, scen)
        if config.control_noise > 0:
            env = ControlNoise(env, config.control_noise)
        try:
            if agent is None:
                agent = load_policy(config.run, config.checkpoint, env.observation_space.shape,
                                    int(env.action_space.shape[0]), ck_info)
            eps = []
            for k in range(config.episodes):
                eps += greedy_episodes(env, agent, [config.seed + k])
                bar.update(1)
            results[scen] = summary_row(eps)
        finally:
            env.close()
    bar.close()
    out = {"run": str(config.run), "checkpoint": config.checkpoint, "checkpoint_episode": ck_info.get("episode", -1),
           "control_noise": config.control_noise,
           "episodes_per_scenario": config.episodes, "first_seed": config.seed, "scenarios": results}
    path = config.out or Path(config.run) / (f"eval_noise{config.control_noise:g}.json" if config.control_noise
                                             else "eval.json")
    path.write_text(json.dumps(out, indent=2))
    path.with_suffix(".md").write_text(format_table(out))
    return out


def format_table(result: dict) -> str:
    lines = [f"Evaluation of {result['run']} ({result['checkpoint']}, control noise {result['control_noise']:g}, "
             f"{result['episodes_per_scenario']} episodes per scenario)", "",
             "| scenario | success | collision | off road | distance (m) | reward |", "|---|---|---|---|---|---|"]
    for scen, r in result["scenarios"].items():
        lines.append(f"| {scen} | {r['success_rate']:.1%} | {r['collision_rate']:.1%} | {r['off_road_rate']:.1%} | "
                     f"{r['mean_distance_m']:.1f} | {r['mean_reward']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    import tyro

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    cfg = tyro.cli(EvalConfig, args=argv, description=__doc__)
    torch.set_num_threads(2)
    print(format_table(evaluate(cfg)))


if __name__ == "__main__":
    main()
