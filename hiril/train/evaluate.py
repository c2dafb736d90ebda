"""Evaluate a trained policy on test scenarios: alone, with no human (paper §6.3), or with an operator on call.

    python -m hiril.evaluate --run runs/s0__hiril__0__... --scenarios 1-5 --episodes 30 [--control-noise 0.05]
    python -m hiril.evaluate --run runs/<run> --scenarios 0-5 --episodes 1 --video videos/   # and watch them

Greedy actor (no exploration noise), the same seed sequence in every scenario. Prints a
table and writes ``eval[_noise{std}].json`` (+ .md) into the run directory (or --out).
``--video DIR`` films the first ``--video-episodes`` episodes of each scenario (one MP4 each, or
GIF where no ffmpeg is found; hiril.env.video) with who drives (always the policy here: no human)
and its risk score (HiRIL's DU, HULA's Var Z; TD3 and IARL have none) on a gauge centred on the
tau_risk the run had reached at the checkpoint; filming does not change the episodes.

``--operator NAME`` puts a simulated operator on call (not in the paper; the paper tests the policy
alone): the run's own takeover rule hands it the steps it would have handed it in training, Eq. (23)
at the tau the run had reached at the checkpoint (held fixed; ``--tau-risk`` sets another), with its
minimum hold and its look-ahead (``--lookahead-steps`` sets another). That is the policy as deployed
with a person or a safety driver on call; the JSON then gives the operator's share of the steps and
its takeovers beside the success rates, in ``eval_operator-NAME[_noise{std}].json``.

A kinematic policy is tested on scenarios of the other observation layout too: one trained on S0-S5
("paper") on the city scenarios C1-C4 ("city-v1") and back, each observation read as the other
(hiril.env.obs_adapt: the paper's 66 entries are the city observation's first 66); the JSON names the
scenarios so read ("adapted").
"""

from __future__ import annotations

import json
import logging
import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hiril.agents import agent_from_state
from hiril.env.obs_adapt import ObservationAdapter, obs_version_of
from hiril.env.video import EpisodeVideo, VideoError, outcome, prepare_video_dir, video_format, video_name
from hiril.gate.intervention import run_tau
from hiril.metrics import EpisodeMetrics, EpisodeRecorder, summarize
from hiril.train.rundir import RunDir, save_checkpoint

log = logging.getLogger(__name__)


class EvalError(ValueError):
    """An evaluation that cannot run as asked (the message says what to change)."""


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
    video: Path | None = None
    """Folder (created if missing) for one video per filmed episode: the top-down view with who drives,
    the risk score's gauge, step and speed drawn on; MP4, or GIF where no ffmpeg is found. Needs
    pip install 'hiril[video]'."""
    video_episodes: int = 1
    """With --video: how many episodes of each scenario are filmed (the first ones; rendering slows
    the evaluation)."""
    progress: bool = True
    operator: str = "none"
    """A simulated operator on call (hiril.operators.models.OPERATORS), given the steps the run's
    takeover rule gives it; "none": the policy alone (the paper's protocol)."""
    tau_risk: float | None = None
    """With --operator: Eq. (23)'s threshold at test time (None: the tau the run had reached at the
    checkpoint)."""
    lookahead_steps: int | None = None
    """With --operator: the look-ahead's horizon at test time, whatever the run trained with (0: none;
    None: the run's own)."""

    def __post_init__(self) -> None:
        from hiril.operators.models import OPERATORS

        if self.operator != "none" and self.operator not in OPERATORS:
            raise ValueError(f"--operator must be 'none' or one of {', '.join(OPERATORS)}, got {self.operator!r}")
        if self.operator == "none" and (self.tau_risk is not None or self.lookahead_steps is not None):
            raise ValueError("--tau-risk and --lookahead-steps set the operator's takeover rule: they apply only "
                             "with --operator NAME; add it or drop them")
        if self.tau_risk is not None and not (math.isfinite(self.tau_risk) and self.tau_risk >= 0):
            raise ValueError(f"--tau-risk must be a finite value >= 0, got {self.tau_risk}")
        if self.lookahead_steps is not None and self.lookahead_steps < 0:
            raise ValueError(f"--lookahead-steps must be >= 0 (0: no look-ahead), got {self.lookahead_steps}")
        if self.operator != "none" and self.video is not None:
            raise ValueError("--video films the policy alone: drop --video or --operator")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if not 0.0 <= self.control_noise <= 1.0:
            raise ValueError(f"control_noise is a fraction of the control range in [0, 1], got {self.control_noise}")
        if self.video_episodes < 1:
            raise ValueError(f"video_episodes must be >= 1 (episodes filmed per scenario), got {self.video_episodes}")
        if self.video is None and self.video_episodes != type(self).__dataclass_fields__["video_episodes"].default:
            raise ValueError(f"--video-episodes {self.video_episodes} applies only with --video DIR: add it or drop "
                             "--video-episodes")
        if self.video is not None and self.video_episodes > self.episodes:
            raise ValueError(f"--video-episodes {self.video_episodes} exceeds --episodes {self.episodes}: only "
                             "evaluated episodes are filmed; lower it or raise --episodes")


def load_policy(run: Path, checkpoint: str, obs_shape: tuple[int, ...], act_dim: int, info: dict | None = None):
    """The agent of ``run`` with its checkpoint loaded; ``info`` (if given) gets the checkpoint's
    episode and its ``tau_risk`` (:func:`checkpoint_tau`)."""
    rd = RunDir(run)
    ckpt = rd.checkpoints / checkpoint
    if not ckpt.exists():
        raise FileNotFoundError(f"checkpoint {ckpt} not found; train first or pick one of "
                                f"{sorted(p.name for p in rd.checkpoints.glob('*.pt'))}")
    state = torch.load(ckpt, weights_only=False)
    if info is not None:
        info["episode"] = int(state.get("episode", -1))
        info["tau_risk"] = checkpoint_tau(state)
    return agent_from_state(state["agent"], obs_shape, act_dim)


def checkpoint_tau(state: dict) -> float | None:
    """tau_risk of Eq. (23) as the run had it at a checkpoint: the fixed value, or the budget rule's
    adapted one (hiril.gate.intervention.RiskThreshold.tau = exp(log_tau)); None where the checkpoint
    holds neither (best.pt of a budget run keeps no threshold)."""
    iv = (state.get("config") or {}).get("intervention") or {}
    if iv.get("threshold") == "fixed" and "tau_risk" in iv:
        return float(iv["tau_risk"])
    if "threshold" in state:
        return math.exp(float(state["threshold"]["log_tau"]))
    return None


RISK_NAMES = {"hiril": "DU", "hula": "Var Z"}
"""The name of each agent's risk score on a video (agent.risk: DU of Eq. (16)-(20), HULA's return
variance); TD3 and IARL have none."""


def env_for_run(run_cfg: dict, scenario: str, render_mode: str | None = None):
    """A DriveEnv on ``scenario`` with the observation the run trained on (its config.json): a
    config from before ``obs_gaps`` existed means centre offsets, the observation of those runs.
    Where the run's training scenario gave the other kinematic layout (the paper's S0-S5 vs the city
    C1-C4), the env is wrapped to read as the run's (hiril.env.obs_adapt.ObservationAdapter)."""
    from hiril.env import DriveEnv, EnvConfig

    env = DriveEnv(scenario, obs=run_cfg.get("obs", "kinematic"), render_mode=render_mode,
                   config=EnvConfig(obs_gaps=run_cfg.get("obs_gaps", False),
                                    obs_slots=run_cfg.get("obs_slots", "nearest")))
    trained_on = (obs_version_of(run_cfg["scenario"])  # which layout the policy reads
                  if run_cfg.get("obs", "kinematic") == "kinematic" and "scenario" in run_cfg else None)
    if trained_on is not None and env.obs_version != trained_on:
        return ObservationAdapter(env, trained_on)
    return env


def greedy_episode(env, agent, seed: int, k: int = 0, video: EpisodeVideo | None = None) -> EpisodeMetrics:
    """One episode of the agent's greedy actor (no exploration, no human) from ``env.reset(seed)``,
    numbered ``k``. With ``video`` every state is filmed with the risk score of the action taken from it
    (the env must render rgb_array); scoring draws only on the agent's risk generators, so the episode
    is the one run without a video."""
    obs, _ = env.reset(seed=int(seed))
    rec = EpisodeRecorder(k)
    scored = video is not None and agent.name in RISK_NAMES
    done, info = False, {}
    while not done:
        a = agent.act(obs[None], explore=False)[0]
        if video is not None:
            video.add(env, "rl", float(agent.risk(obs[None], a[None])[0]) if scored else None)
        obs, r, term, trunc, info = env.step(a)
        rec.step(float(r), 0.0, False, info)
        done = term or trunc
    if video is not None:
        video.add(env, None, None, outcome=outcome(info))
    return rec.finish(seed=int(seed))


class OnCall:
    """The run's takeover rule with a simulated operator on call, for evaluation (``--operator``): the
    same :class:`hiril.gate.decision.Gate` as training, at a fixed tau, its minimum hold
    (:class:`hiril.gate.intervention.EpisodeInterventions`) and its look-ahead; nothing is learnt."""

    def __init__(self, agent, run_cfg: dict, operator: str, tau: float, lookahead_steps: int | None,
                 seed: int) -> None:
        import dataclasses

        from hiril.gate.decision import Gate
        from hiril.gate.intervention import EpisodeInterventions, InterventionConfig
        from hiril.operators.models import DangerMonitor, make_operator

        if agent.name == "td3":
            raise EvalError("--operator: td3 has no takeover rule (no risk score, no operator of its own)")
        known = {f.name for f in dataclasses.fields(InterventionConfig)}
        iv = {k: v for k, v in (run_cfg.get("intervention") or {}).items() if k in known}
        iv.update(threshold="fixed", tau_risk=float(tau))
        if lookahead_steps is not None:
            iv["lookahead_steps"] = lookahead_steps
            iv["lookahead_every"] = min(int(iv.get("lookahead_every", 5)), max(lookahead_steps, 1))
        self.config = InterventionConfig(**iv)
        self.gate = Gate(agent, self.config, has_operator=True, seed=seed)
        self.operator = make_operator(operator, seed=seed + 7919)
        self.monitor = DangerMonitor()
        self.interventions = EpisodeInterventions(self.config)
        self._episodes = 0  # the look-ahead's model is built once per episode number: one per episode run here

    def episode(self, env, seed: int, k: int = 0) -> EpisodeMetrics:
        """One episode from ``env.reset(seed)``: the greedy a_RL where the rule lets the policy drive,
        the operator's action where it hands the step over."""
        obs, _ = env.reset(seed=int(seed))
        base = env.unwrapped
        self.operator.reset(seed=int(seed))
        self.monitor.reset()
        self.interventions.reset()
        la = self.gate.lookahead
        self._episodes += 1
        model = la.model("", self._episodes, base.scene().to_dict()["road"], base.layout()) if la is not None else None
        rec = EpisodeRecorder(k)
        done, info = False, {}
        while not done:
            d = self.gate.propose(obs[None], explore=False, wants_control=lambda i: self.monitor.wants_control(
                base.scene()), holding=np.array([self.interventions.holding]), models=[model])
            delta = bool(d.delta[0])
            a = np.asarray(self.operator.act(base.scene()), dtype=np.float32) if delta else d.a_rl[0]
            obs, r, term, trunc, info = env.step(a)
            self.interventions.record(delta, float(r))
            rec.step(float(r), 0.0, delta, info, lookahead=None if d.ahead is None else bool(d.ahead[0]))
            done = term or trunc
        return rec.finish(seed=int(seed))


def greedy_episodes(env, agent, seeds: Iterable[int], stop: Callable[[], bool] | None = None) -> list[EpisodeMetrics]:
    """:func:`greedy_episode` once per seed; ``stop()`` true before an episode ends the evaluation
    there (a service asked to shut down)."""
    eps = []
    for k, seed in enumerate(seeds):
        if stop is not None and stop():
            break
        eps.append(greedy_episode(env, agent, int(seed), k))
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
        save_checkpoint({"agent": agent.state_dict(), "episode": episode, "eval": row, "config": config},
                        rundir.checkpoints / "best.pt")
    log.info("greedy eval after %d episodes: success %.2f, collision %.2f", episode, row["success_rate"],
             row["collision_rate"])
    return row, best


def summary_row(eps: list[EpisodeMetrics], on_call: bool = False) -> dict[str, float]:
    """The per-scenario figures of an evaluation (success, collision, off-road, distance, reward; with
    ``on_call``, an operator on call, its share of the steps and its takeovers per episode)."""
    s = summarize(eps)
    row = {"episodes": s.episodes, "success_rate": s.success_rate, "collision_rate": s.collision_rate,
           "mean_distance_m": s.mean_distance_m, "mean_reward": s.mean_reward,
           "off_road_rate": float(np.mean([e.off_road for e in eps])),
           "timeout_rate": float(np.mean([e.timeout for e in eps]))}
    if on_call:  # --operator: how much it drove
        row["human_step_share"] = sum(e.human_steps for e in eps) / max(sum(e.steps for e in eps), 1)
        row["takeovers_per_episode"] = float(np.mean([e.takeovers for e in eps]))
    if all("red_lights_run" in e.extra for e in eps):  # a city scenario: signals the ego drove through on red
        row["red_light_episode_rate"] = float(np.mean([e.extra["red_lights_run"] > 0 for e in eps]))
    return row


def evaluate(config: EvalConfig) -> dict:
    """Evaluate ``config.run`` (see the module docstring); returns what it writes to the JSON.
    A --video that cannot be written (no imageio, a file in the way) raises VideoError before any episode."""
    from tqdm.auto import tqdm

    from hiril.env import ControlNoise

    fmt = video_format() if config.video is not None else None
    video_dir = prepare_video_dir(config.video) if config.video is not None else None
    run_cfg = RunDir(config.run).config()
    results: dict[str, dict] = {}
    videos: list[dict] = []
    agent = None
    ck_info: dict = {}
    scenarios = parse_scenarios(config.scenarios)
    adapted: dict[str, str] = {}
    on_call: OnCall | None = None
    bar = tqdm(total=len(scenarios) * config.episodes, disable=not config.progress, unit="ep")
    for scen in scenarios:
        env = env_for_run(run_cfg, scen, render_mode="rgb_array" if video_dir is not None else None)
        if isinstance(env, ObservationAdapter):  # the other layout, read as the run's
            adapted[scen] = f"{env.source}->{env.target}"
        if config.control_noise > 0:
            env = ControlNoise(env, config.control_noise)
        try:
            if agent is None:
                agent = load_policy(config.run, config.checkpoint, env.observation_space.shape,
                                    int(env.action_space.shape[0]), ck_info)
                if config.operator != "none":
                    tau = config.tau_risk if config.tau_risk is not None else run_tau(
                        config.run, run_cfg, lambda: ck_info["tau_risk"])
                    if tau is None:
                        raise EvalError(f"--operator: no tau for {config.checkpoint} of {config.run} (a best.pt of "
                                        "a budget run, or a distributed run whose gate kept no threshold-*.json "
                                        "in its gate/ folder): give --tau-risk, or evaluate last.pt")
                    on_call = OnCall(agent, run_cfg, config.operator, tau, config.lookahead_steps, config.seed)
            eps = []
            for k in range(config.episodes):
                seed = config.seed + k
                if on_call is not None:
                    eps.append(on_call.episode(env, seed, k))
                elif video_dir is None or k >= config.video_episodes:
                    eps.append(greedy_episode(env, agent, seed, k))
                else:
                    name = env.unwrapped.spec_.name
                    path = video_dir / video_name(name, k, seed, fmt)
                    risk_name = RISK_NAMES.get(agent.name)
                    with EpisodeVideo(path, fmt, env.metadata["render_fps"], scenario=name, episode=k, seed=seed,
                                      risk_name=risk_name, tau=ck_info["tau_risk"] if risk_name else None) as video:
                        eps.append(greedy_episode(env, agent, seed, k, video))
                    videos.append({"scenario": scen, "episode": k, "seed": seed, "path": str(path),
                                   "frames": video.frames, "steps": eps[-1].steps, "risk": risk_name,
                                   "risk_max": video.risk_max, "steps_over_tau": video.over_tau})
                bar.update(1)
            results[scen] = summary_row(eps, on_call=on_call is not None)
        finally:
            env.close()
    bar.close()
    out = {"run": str(config.run), "checkpoint": config.checkpoint, "checkpoint_episode": ck_info.get("episode", -1),
           "control_noise": config.control_noise,
           **({"operator": config.operator, "tau_risk": on_call.config.tau_risk,
               "lookahead_steps": on_call.config.lookahead_steps} if on_call is not None else {}),
           "episodes_per_scenario": config.episodes, "first_seed": config.seed, "scenarios": results}
    if adapted:
        out["adapted"] = adapted
    if videos:
        out["videos"] = videos
    stem = "eval" if on_call is None else f"eval_operator-{config.operator}"
    path = config.out or Path(config.run) / (f"{stem}_noise{config.control_noise:g}.json" if config.control_noise
                                             else f"{stem}.json")
    path.write_text(json.dumps(out, indent=2))
    path.with_suffix(".md").write_text(format_table(out))
    return out


def format_table(result: dict) -> str:
    who = (f", operator {result['operator']} on call at tau {result['tau_risk']:.4g}, look-ahead "
           f"{result['lookahead_steps']} steps" if "operator" in result else "")
    lines = [f"Evaluation of {result['run']} ({result['checkpoint']}, control noise {result['control_noise']:g}, "
             f"{result['episodes_per_scenario']} episodes per scenario{who})", "",
             "| scenario | success | collision | off road | timeout | ran a red light | distance (m) | reward "
             "| operator's steps | takeovers / episode |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for scen, r in result["scenarios"].items():
        timeout = f"{r['timeout_rate']:.1%}" if "timeout_rate" in r else "-"  # not in results written before it
        red = f"{r['red_light_episode_rate']:.1%}" if "red_light_episode_rate" in r else "-"  # road scenarios: none
        human = f"{r['human_step_share']:.1%}" if "human_step_share" in r else "-"  # the policy alone: none
        takeovers = f"{r['takeovers_per_episode']:.2f}" if "takeovers_per_episode" in r else "-"
        lines.append(f"| {scen} | {r['success_rate']:.1%} | {r['collision_rate']:.1%} | {r['off_road_rate']:.1%} | "
                     f"{timeout} | {red} | {r['mean_distance_m']:.1f} | {r['mean_reward']:.1f} | {human} "
                     f"| {takeovers} |")
    if result.get("adapted"):
        lines += ["", "Observations read across layouts (hiril.env.obs_adapt): "
                  + ", ".join(f"{k} {v}" for k, v in result["adapted"].items())]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    import tyro

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    cfg = tyro.cli(EvalConfig, args=argv, description=__doc__)
    torch.set_num_threads(2)
    try:
        result = evaluate(cfg)
    except (VideoError, EvalError) as e:  # one line and exit 2, as for a bad option
        print(f"hiril.evaluate: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    print(format_table(result))


if __name__ == "__main__":
    main()
