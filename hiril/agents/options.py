"""The agent options an entry point offers, and the update schedule, over all four algorithms.

Every default here *is* the algorithm's own library default (a reference to the field of
HiRILConfig, BCConfig, DistributionalConfig or AgentConfig, never a copy), so
``hiril.train``, ``hiril.gate``, ``hiril.learner`` and ``hiril.up`` build the same agent
for the same options. ``AgentOptions.agent_config(algo, seed)`` refuses an option that the
chosen algorithm does not have (``--bc-weight 5 --algo hula``) instead of ignoring it.

``LearnConfig`` is the learning side's: when the agent learns (``--learning-starts``, ``--utd``),
where (``--device``) and how (``--compile``). Only the processes that update the agent nest it
(hiril.train, hiril.learner, and hiril.up, which hands it to the learner alone), so the gate and
the local-inference workers, which act on the CPU with the NumPy mirror, never see a device
option: they build their agents with AgentConfig's ``cpu`` and load the learner's CPU-tensor
weights whatever device made them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import tyro

from hiril.agents import CONFIGS
from hiril.agents.base import AgentConfig, BCConfig, check_device_name
from hiril.agents.distributional import DistributionalConfig
from hiril.agents.hiril import HiRILConfig

__all__ = ["Algo", "AgentOptions", "LearnConfig", "applies_to"]

Algo = Literal["hiril", "td3", "iarl", "hula"]
"""The learners: hiril (the paper's method) and the baselines td3, iarl, hula."""

_BIQN = ("kappa", "kl_weight")  # options that set a field of the agent's BIQNConfig


@dataclass(frozen=True)
class AgentOptions:
    """Agent options (each applies to the algorithms that have it; the default is theirs)."""

    du_mode: Literal["dual", "epistemic", "aleatoric"] = HiRILConfig.du_mode
    """hiril: risk score, dual (Eq. 16-20), epistemic or aleatoric only (Fig. 6 ablation)."""
    bc: bool = BCConfig.bc
    """hiril, iarl: behaviour cloning on human samples (Eq. 32); --no-bc is the ablation."""
    bc_weight: float = BCConfig.bc_weight
    """hiril, iarl: lambda of Eq. (32) (the paper gives none; docs/hiril.md)."""
    bc_filter: Literal["none", "q"] = BCConfig.bc_filter
    """hiril, iarl: "q" clones a human action only where the critic rates it above the policy's own
    (Q-filtered BC, Nair et al. 2018; not in the paper); "none" = Eq. (32) as printed."""
    bc_filter_after: int = BCConfig.bc_filter_after
    """hiril, iarl: with --bc-filter q, updates during which BC still clones every human row (the
    critic is young); 0 = filter from the first update."""
    q_normalize: bool = BCConfig.q_normalize
    """hiril, iarl: divide the actor's Q term by mean |Q| (TD3+BC) so lambda is scale-free;
    --no-q-normalize is Eq. (32) as printed."""
    risk_difference: bool = HiRILConfig.risk_difference
    """hiril: the Eq. (28) risk-difference priority; --no-risk-difference is the ablation."""
    rd_scale: float | None = HiRILConfig.rd_scale
    """hiril: the Eq. (28) risk difference made scale-free and bounded, kappa (DU_RL - DU_H) /
    (|DU_RL| + |DU_H|) with kappa = rd_scale; None = exp(DU_RL - DU_H) as printed (docs/hiril.md)."""
    target_drop: int = DistributionalConfig.target_drop
    """hiril, hula: drop this many of the k_tau = 8 highest target samples per weight sample
    (TQC truncation against the single critic's overestimation; 0 = Eq. (13) as printed)."""
    kappa: float | None = None
    """hiril, hula: Huber threshold kappa of the quantile loss (Eq. 13); None = BIQNConfig's."""
    kl_weight: float | None = None
    """hiril, hula: weight of the BIQN KL term; None = BIQNConfig's."""
    expl_decay_steps: int = AgentConfig.expl_decay_steps
    """All: env steps over which the Eq. (21) exploration std decays from 1 to 0.05 (Table A1 ends)."""

    def agent_config(self, algo: str, seed: int, device: str = AgentConfig.device,
                     compile: bool = AgentConfig.compile) -> AgentConfig:
        """The config of agent ``algo`` with these options, ``seed``, torch ``device`` and ``compile``
        (the learning side's ``LearnConfig``; acting processes keep the defaults); ValueError for an
        option set away from its default that ``algo`` does not have."""
        if algo not in CONFIGS:
            raise ValueError(f"algo must be one of {sorted(CONFIGS)}, got {algo!r}")
        cls = CONFIGS[algo]
        given = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                 if getattr(self, f.name) != f.default}
        foreign = sorted(k for k in given if algo not in applies_to(k))
        if foreign:
            raise ValueError(f"--algo {algo} has no option " + ", ".join(
                f"--{k.replace('_', '-')} (applies to {', '.join(applies_to(k)) or 'none'})" for k in foreign)
                + "; drop it or choose an algorithm that has it")
        names = {f.name for f in dataclasses.fields(cls)}
        kw: dict[str, Any] = {k: getattr(self, k) for k in names & {f.name for f in dataclasses.fields(self)}}
        biqn = {k: given[k] for k in _BIQN if k in given}
        if biqn:
            kw["biqn"] = dataclasses.replace(cls().biqn, **biqn)  # type: ignore[attr-defined]
        return cls(**kw, seed=seed, device=device, compile=compile)


def applies_to(option: str) -> tuple[str, ...]:
    """The algorithms whose config has ``option`` (the BIQN options: those with a BIQN critic)."""
    field_name = "biqn" if option in _BIQN else option
    return tuple(a for a, cls in CONFIGS.items() if field_name in {f.name for f in dataclasses.fields(cls)})


@dataclass(frozen=True)
class LearnConfig:
    """When and where the agent learns: the same schedule and device option in the embedded trainer and
    the learner service (the acting processes do not nest it: see the module docstring)."""

    learning_starts: int = 256
    """Env steps (transitions) collected before the first update."""
    updates_per_step: Annotated[float, tyro.conf.arg(aliases=("--utd",))] = 1.0
    """Update-to-data ratio (--utd): gradient updates per env step after learning_starts (Algorithm 1: 1).
    A fraction accumulates (0.5 = one update every second step). The distributed learner keeps it
    with --utd-slack (hiril.learner)."""
    device: str = AgentConfig.device
    """Torch device of the learning agent's networks and updates: cpu, cuda, cuda:N or mps. Replay stays
    in NumPy on the CPU (each batch is moved over once per update); checkpoints and the weights sent
    to the gates are CPU tensors. A device this machine lacks is refused at start-up, before
    anything is trained (hiril.agents.base.require_device). In hiril.train the agent also acts on
    it (the torch path: no NumPy mirror off the CPU)."""
    compile: bool = AgentConfig.compile
    """torch.compile the update's critic and actor objectives (hiril.agents.base.AgentConfig.compile:
    the same draws and mathematics, a compile of some tens of seconds at the first update, a C++
    compiler needed; the measured gain is in docs/benchmarks.md)."""

    def __post_init__(self) -> None:
        if not isinstance(self.learning_starts, int) or self.learning_starts < 0:
            raise ValueError(f"learning_starts must be an int >= 0, got {self.learning_starts!r}")
        if not 0 <= self.updates_per_step < float("inf"):
            raise ValueError(f"updates_per_step (the update-to-data ratio) must be >= 0, got {self.updates_per_step}")
        check_device_name(self.device)
