"""The embedded trainer's configuration (``python -m hiril.train --help`` lists every field).

The method's options are the library's dataclasses, nested, not copied: the takeover rule
(InterventionConfig), the agent options (AgentOptions), the training view (ViewConfig), the
update schedule (LearnConfig) and the replay (ReplayConfig). hiril.gate, hiril.learner,
hiril.sim and hiril.up nest the same classes, so every entry point runs one configuration
of the method (tests/test_defaults.py checks it). Their options keep flat flags
(``--tau-risk``, ``--bc-weight``), except the replay's (``--replay.capacity``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from hiril.agents import AgentConfig
from hiril.agents.options import AgentOptions, Algo, LearnConfig
from hiril.env.drive_env import EnvConfig
from hiril.env.observation import check_slots
from hiril.env.training_view import ViewConfig
from hiril.gate.intervention import InterventionConfig, settle_lookahead
from hiril.replay.buffer import ReplayConfig

OperatorName = Literal["expert", "erroneous", "novice", "none"]


@dataclass(frozen=True)
class TrainConfig:
    """Embedded training run. Defaults are the paper's (Tables A1-A2) where it gives one."""

    algo: Algo = "hiril"
    """Learner: hiril (the paper's method) or a baseline: td3, iarl, hula."""
    scenario: str = "0"
    """Training scenario: 0-5, s0-s5, the stem of another spec in hiril/sumo_scenarios/ (s0_mixed), or a file path."""
    seed: int = 0
    """Seeds the env resets, the agent, the operator and the replay sampling."""
    episodes: int = 400
    """Training episodes (Table A1: 400)."""
    operator: OperatorName = "expert"
    """Simulated human: expert, erroneous (25% random), novice, or none (no takeovers)."""
    obs: Literal["kinematic", "bev"] = "kinematic"
    """Observation: kinematic vector (default) or the paper's BEV raster."""
    intervention: Annotated[InterventionConfig, tyro.conf.OmitArgPrefixes] = field(
        default_factory=InterventionConfig)
    """Who drives: the takeover threshold (Eq. 22-23) and its budget rule, the minimum hold,
    the Eq. (25) onset shaping (hiril.gate.intervention.InterventionConfig; hiril.gate nests the same)."""
    agent: Annotated[AgentOptions, tyro.conf.OmitArgPrefixes] = field(default_factory=AgentOptions)
    """Agent options and ablation switches (hiril.agents.options; each applies to the algorithms
    that have it, and one given to an algorithm without it is refused)."""
    obs_gaps: bool = EnvConfig.obs_gaps
    """Kinematic obs: other vehicles as bumper-to-bumper gaps; --no-obs-gaps = centre offsets
    (hiril.env.EnvConfig.obs_gaps; hiril.evaluate reads it from config.json)."""
    obs_slots: str = EnvConfig.obs_slots
    """Kinematic obs: "lanes" (a neighbour role per vehicle block) or "nearest" (hiril.env.EnvConfig.obs_slots)."""
    view: Annotated[ViewConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=ViewConfig)
    """What the agent sees while it trains: sensing range, observation noise (hiril.env.training_view)."""
    learn: Annotated[LearnConfig, tyro.conf.OmitArgPrefixes] = field(default_factory=LearnConfig)
    """When and where the agent learns: first update, update-to-data ratio, torch --device (hiril.learner
    nests the same)."""
    checkpoint_every: int = 50
    """Write a checkpoint every this many episodes (and always at the end)."""
    eval_every: int = 25
    """Every this many episodes, run the greedy actor alone (no noise, no human) for
    eval_episodes episodes of the training scenario on validation seeds; writes eval.jsonl,
    plots/eval.png and checkpoints/best.pt (highest success, then reward). 0 = off."""
    eval_episodes: int = 10
    """Greedy episodes per periodic evaluation."""
    eval_seed: int = 20_000
    """First validation seed: apart from the training seeds and from hiril.evaluate's
    test seeds (10,000+), so choosing best.pt does not see the test episodes."""
    max_steps: int | None = None
    """Stop after this many env steps in total (smoke tests); None = run all episodes."""
    time_limit_s: float | None = None
    """Override the scenario's episode time limit (s)."""
    runs_root: Path = Path("runs")
    """Where run directories are created."""
    run_dir: Path | None = None
    """Exact run directory (default: runs_root / {scenario}__{algo}__{seed}__{time})."""
    resume: Path | None = None
    """Continue the run in this directory from its last checkpoint."""
    threads: int = 2
    """torch CPU threads."""
    progress: bool = True
    """Show a progress bar."""
    tensorboard: bool = True
    """Also write TensorBoard event files into RUN_DIR/tb/ (``tensorboard --logdir runs``): the
    rollout/, human/, train/, risk/, replay/ and eval/ scalars of the JSONL files, at the env-step
    count (hiril.train.tensorboard). --no-tensorboard: the JSONL files only."""
    transitions: bool = True
    """Keep every transition, labels included (a_RL, a_H, DU, who drove, raw and shaped reward), in
    RUN_DIR/transitions.log, the log hiril.learner keeps (hiril.transport.translog), for
    ``python -m hiril.experiments.export``; about 1 KB per env step with the kinematic observation,
    100 KB with bev. It does not change training. --no-transitions: none (an export then reads the
    replay of checkpoints/last.pt: the last replay.capacity steps, weight versions unknown)."""
    demos: str | None = None
    """A Minari dataset id (hiril.experiments.export's --out, e.g. hiril/s0-expert-v0): before training,
    its human-driven steps pre-fill the human part (D2, Delta = 1) of the replay, so the takeovers of an
    earlier run are learned from again (hiril.train.demos). Its observations must be this run's
    (shape and obs options). None: start with an empty replay. Not with --algo td3 (no D2)."""
    demos_path: Path | None = None
    """Where --demos is looked up: a Minari datasets directory. None: $MINARI_DATASETS_PATH, else
    ~/.minari/datasets."""
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Prioritized replay (Tables A1-A2: capacity 38,400, alpha 1, beta 1, eps 1e-3)."""

    def __post_init__(self) -> None:
        if self.operator not in ("expert", "erroneous", "novice", "none"):
            raise ValueError(f"operator must be expert, erroneous, novice or none, got {self.operator!r}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        check_slots(self.obs_slots, "--obs-slots")
        if self.eval_every < 0 or self.eval_episodes < 1:
            raise ValueError(f"eval_every must be >= 0 (0 = off) and eval_episodes >= 1, got {self.eval_every}, "
                             f"{self.eval_episodes}")
        if self.checkpoint_every < 1 or self.threads < 1:
            raise ValueError(f"checkpoint_every and threads must be >= 1, got {self.checkpoint_every}, {self.threads}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 or None, got {self.max_steps}")
        check_demos(self.demos, self.algo)
        settle_lookahead(self, self.algo, self.obs, self.scenario, has_operator=self.operator != "none")
        self.agent_config()  # validates algo and refuses options the algorithm does not have

    def agent_config(self) -> AgentConfig:
        """The agent's config: this run's algorithm, seed, agent options and --device."""
        return self.agent.agent_config(self.algo, self.seed, self.learn.device, self.learn.compile)


def check_demos(demos: str | None, algo: str) -> None:
    """Refuse --demos where it cannot apply: an empty id, or td3 (no human part of the replay)."""
    if demos is not None and not demos.strip():
        raise ValueError("--demos must be a Minari dataset id (e.g. hiril/s0-expert-v0), or None")
    if demos is not None and algo == "td3":
        raise ValueError("--algo td3 has no option --demos (applies to hiril, iarl, hula): td3 keeps no "
                         "human-driven (D2) transitions")


#: Where each option of a config.json written before the options were nested now lives.
NESTED = {"intervention": InterventionConfig, "agent": AgentOptions, "view": ViewConfig, "learn": LearnConfig,
          "replay": ReplayConfig}


def nest_flat(saved: dict[str, Any], cls: type, nested: dict[str, type] = NESTED) -> dict[str, Any]:
    """``saved`` (a config.json) with the options of the nested dataclasses in ``nested`` gathered
    under their field name: a config.json of a run made before the nesting has them flat
    (``"tau_risk": 0.1`` for ``"intervention": {"tau_risk": 0.1}``). Fields that ``cls`` no longer
    has are dropped; those added since take their defaults."""
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, Any] = {k: v for k, v in saved.items() if k in names and k not in nested}
    for key, sub in nested.items():
        if key not in names:
            continue
        known = {f.name for f in dataclasses.fields(sub)}
        part = {k: v for k, v in (saved.get(key) or {}).items() if k in known} if isinstance(saved.get(key), dict) \
            else {}
        part.update({k: v for k, v in saved.items() if k in known and k not in names})  # the flat, older form
        out[key] = sub(**{k: tuple(v) if isinstance(v, list) else v for k, v in part.items()})
    for k in ("run_dir", "runs_root", "resume"):
        if out.get(k) is not None:
            out[k] = Path(out[k])
    return {k: tuple(v) if isinstance(v, list) else v for k, v in out.items()}


def config_from_json(saved: dict[str, Any]) -> TrainConfig:
    """The TrainConfig a run's config.json describes (either layout, see :func:`nest_flat`)."""
    return TrainConfig(**nest_flat(saved, TrainConfig))
