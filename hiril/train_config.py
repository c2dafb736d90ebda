"""The embedded trainer's configuration (``python -m hiril.train --help`` lists every field).

Defaults are the paper's (Tables A1-A2) where it gives one; hiril.gate and hiril.learner
build their agents from the same class, so the three entry points agree.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from hiril.agents import CONFIGS
from hiril.env.observation import check_slots
from hiril.env.training_view import check_view_options
from hiril.intervention import InterventionConfig
from hiril.replay.buffer import ReplayConfig
from hiril.risk import DUMode

Algo = Literal["hiril", "td3", "iarl", "hula"]
OperatorName = Literal["expert", "erroneous", "novice", "none"]


@dataclass(frozen=True)
class TrainConfig:
    """Embedded training run. Defaults are the paper's (Tables A1-A2) where it gives one."""

    algo: Algo = "hiril"
    """Learner: hiril (the paper's method) or a baseline: td3, iarl, hula."""
    scenario: str = "0"
    """Training scenario: 0-5, s0-s5, the stem of another spec in sumo_scenarios/ (s0_mixed), or a path to your own."""
    seed: int = 0
    """Seeds the env resets, the agent, the operator and the replay sampling."""
    episodes: int = 400
    """Training episodes (Table A1: 400)."""
    operator: OperatorName = "expert"
    """Simulated human: expert, erroneous (25% random), novice, or none (no takeovers)."""
    obs: Literal["kinematic", "bev"] = "kinematic"
    """Observation: kinematic vector (default) or the paper's BEV raster."""
    tau_risk: float = 0.1
    """Takeover threshold of Eq. (23) on the agent's risk score (hiril: DU; hula: return variance):
    constant with --threshold fixed, the starting value with --threshold budget. The paper gives
    no value; 0.1 from a first sweep on S0 (docs/results/tau-sweep.md)."""
    threshold: Literal["fixed", "budget"] = "budget"
    """tau_risk rule: "budget" (tau adapts so the human-driven fraction of steps tracks
    budget_start -> budget_end; hiril.intervention.RiskThreshold) or "fixed" (Eq. 23 as
    printed). Default budget: with a fixed tau the takeover rate drifted to 0 or 1 on S0
    (docs/results/s0-fixed-tau/)."""
    budget_start: float = 0.8
    """"budget" threshold: target human-step fraction at the start."""
    budget_end: float = 0.1
    """"budget" threshold: target human-step fraction after budget_decay_steps env steps."""
    budget_decay_steps: int = 30_000
    """"budget" threshold: env steps of the linear decay."""
    threshold_lr: float = 0.02
    """"budget" threshold: step of log(tau) per env step and unit of rate error."""
    r_p: float = -1.0
    """Onset shaping of Eq. (25) (<= 0), added once per takeover, excluded from the reported reward."""
    shaping: bool = True
    """Apply Eq. (25); --no-shaping is the paper's ablation."""
    min_hold_steps: int = 10
    """A takeover lasts at least this many steps (1 = the paper's per-step Eq. (23))."""
    du_mode: DUMode = DUMode.DUAL
    """HiRIL risk: dual, epistemic or aleatoric (Fig. 6 ablation)."""
    bc: bool = True
    """Behaviour cloning on human samples (hiril, iarl); --no-bc is the ablation."""
    bc_weight: float = 100.0
    """lambda of Eq. (32) (hiril, iarl). The paper gives none; with the Q term normalised (~1),
    lambda = 1 let the greedy S0 policy fall from 100% to 0% in a short run
    (docs/results/s0-short-runs.md). With role blocks and the live critic, lambda = 100 against
    50 (4 seeds x 400 episodes on S0) took the S2 / S3 / S5 means from 75 / 79 / 75% to
    100 / 87 / 90%; docs/results/s0-lanes (50) and s0-lanes-bc100 (100)."""
    kappa: float | None = None
    """hiril, hula: Huber threshold kappa of the quantile loss (Eq. 13); None = BIQNConfig's."""
    kl_weight: float | None = None
    """hiril, hula: weight of the BIQN KL term; None = BIQNConfig's."""
    target_drop: int = 2
    """hiril, hula: drop this many of the k_tau = 8 highest target samples per weight sample
    (TQC truncation against the single critic's overestimation; 0 = Eq. (13) as printed)."""
    q_normalize: bool = True
    """Divide the actor's Q term by mean |Q| (TD3+BC) so lambda is scale-free (hiril, iarl);
    --no-q-normalize is Eq. (32) as printed."""
    risk_difference: bool = True
    """The Eq. (28) risk-difference priority (hiril); --no-risk-difference is the ablation."""
    rd_scale: float | None = 1.0
    """hiril: the Eq. (28) risk difference made scale-free and bounded, kappa (DU_RL - DU_H) /
    (|DU_RL| + |DU_H|) with kappa = rd_scale; None = exp(DU_RL - DU_H) as printed (docs/hiril.md)."""
    obs_gaps: bool = True
    """Kinematic obs: other vehicles as bumper-to-bumper gaps (EnvConfig.obs_gaps); --no-obs-gaps =
    centre offsets, the observation of runs made before 2026-12-12 (hiril.evaluate reads it from
    config.json, a run without the key used centre offsets)."""
    obs_slots: str = "lanes"
    """Kinematic obs: "lanes" (default) gives each of the six vehicle blocks a role, leader and
    follower in the ego's lane and in the lanes left and right of it; "nearest" fills them with
    the nearest vehicles by gap, the observation of runs before 2026-12-12 17:00 (hiril.evaluate
    reads it from config.json, a run without the key used "nearest"; docs/hiril.md)."""
    obs_noise: float = 0.0
    """Std of Gaussian noise added to every observation the agent sees while training (then
    clipped to the observation space): a robustness regulariser against over-fitting S0's
    fixed layout. The operator (it reads the scene), the periodic eval and hiril.evaluate see
    clean observations. 0 = off, as in the paper."""
    sensor_range: tuple[float, float] | None = (0.0, 60.0)
    """Each training episode draws a sensing range R ~ U[lo, hi] m and hides the vehicles whose gap
    to the ego exceeds R from the agent (their slots read as absent, as the env encodes missing
    vehicles), so that it also learns from views with fewer vehicles than S0's seven: without it
    a policy trained on S0, which always shows six, stopped on S1's empty road. The nearest
    vehicles, the dangerous ones, stay visible; the operator and every evaluation see
    everything. Kinematic obs only (ignored with --obs bev). --sensor-range None = off, as in
    the paper."""
    learning_starts: int = 256
    """Env steps collected before the first update."""
    updates_per_step: int = 1
    """Gradient updates per env step after learning_starts (Algorithm 1: 1)."""
    expl_decay_steps: int = 30_000
    """Env steps over which the exploration std decays from 1 to 0.05 (Table A1 ends)."""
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
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    """Prioritized replay (Tables A1-A2: capacity 38,400, alpha 1, beta 1, eps 1e-3)."""

    def __post_init__(self) -> None:
        if self.algo not in CONFIGS:
            raise ValueError(f"algo must be one of {sorted(CONFIGS)}, got {self.algo!r}")
        if self.operator not in ("expert", "erroneous", "novice", "none"):
            raise ValueError(f"operator must be expert, erroneous, novice or none, got {self.operator!r}")
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        check_view_options(self.sensor_range, self.obs_noise)
        check_slots(self.obs_slots, "--obs-slots")
        if self.eval_every < 0 or self.eval_episodes < 1:
            raise ValueError(f"eval_every must be >= 0 (0 = off) and eval_episodes >= 1, got {self.eval_every}, "
                             f"{self.eval_episodes}")
        for name in ("learning_starts", "updates_per_step", "checkpoint_every", "threads"):
            if getattr(self, name) < (0 if name in ("learning_starts", "updates_per_step") else 1):
                raise ValueError(f"{name} must be >= {0 if name in ('learning_starts', 'updates_per_step') else 1}, "
                                 f"got {getattr(self, name)}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 or None, got {self.max_steps}")
        object.__setattr__(self, "du_mode", DUMode(self.du_mode))
        self.intervention()  # validates tau_risk / r_p / min_hold_steps

    def agent_config(self):
        """The agent's config with this run's seed, ablation switches and schedule."""
        cls = CONFIGS[self.algo]
        names = {f.name for f in dataclasses.fields(cls)}
        wanted = {"seed": self.seed, "expl_decay_steps": self.expl_decay_steps, "du_mode": self.du_mode,
                  "bc": self.bc, "bc_weight": self.bc_weight, "risk_difference": self.risk_difference,
                  "q_normalize": self.q_normalize, "target_drop": self.target_drop, "rd_scale": self.rd_scale}
        biqn = {k: v for k, v in (("kappa", self.kappa), ("kl_weight", self.kl_weight)) if v is not None}
        if biqn and "biqn" in names:
            wanted["biqn"] = dataclasses.replace(cls().biqn, **biqn)
        return cls(**{k: v for k, v in wanted.items() if k in names})

    def intervention(self) -> InterventionConfig:
        return InterventionConfig(tau_risk=self.tau_risk, r_p=self.r_p, shaping=self.shaping,
                                  min_hold_steps=self.min_hold_steps, threshold=self.threshold,
                                  budget_start=self.budget_start, budget_end=self.budget_end,
                                  budget_decay_steps=self.budget_decay_steps, threshold_lr=self.threshold_lr)


def config_from_json(saved: dict[str, Any]) -> TrainConfig:
    """The TrainConfig a run's config.json describes. Fields added since take their defaults;
    fields since removed are ignored (their effect, if any, is in the checkpoint)."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    kw: dict[str, Any] = {}
    for k, v in saved.items():
        if k not in names:
            continue
        if k == "replay" and isinstance(v, dict):
            known = {f.name for f in dataclasses.fields(ReplayConfig)}
            v = ReplayConfig(**{a: b for a, b in v.items() if a in known})
        elif k in ("run_dir", "runs_root", "resume") and v is not None:
            v = Path(v)
        elif isinstance(v, list):
            v = tuple(v)
        kw[k] = v
    return TrainConfig(**kw)
