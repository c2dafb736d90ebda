"""Agents: hiril (the paper's method), td3, iarl, hula baselines; all with prioritized replay."""

from __future__ import annotations

import dataclasses
from typing import Any

from hiril.agents.base import Agent, AgentConfig, BaseAgent, UpdateStats, soft_update
from hiril.agents.hiril import HiRILAgent, HiRILConfig
from hiril.agents.hula import HULAAgent, HULAConfig
from hiril.agents.iarl import IARLAgent, IARLConfig
from hiril.agents.td3 import TD3Agent, TD3Config
from hiril.nets.critic import BIQNConfig

__all__ = [
    "Agent", "AgentConfig", "BaseAgent", "UpdateStats", "soft_update",
    "HiRILAgent", "HiRILConfig", "HULAAgent", "HULAConfig", "IARLAgent", "IARLConfig", "TD3Agent", "TD3Config",
    "AGENTS", "CONFIGS", "make_agent", "config_from_state", "agent_from_state",
]

AGENTS: dict[str, type[BaseAgent]] = {"hiril": HiRILAgent, "td3": TD3Agent, "iarl": IARLAgent, "hula": HULAAgent}
CONFIGS: dict[str, type[AgentConfig]] = {"hiril": HiRILConfig, "td3": TD3Config, "iarl": IARLConfig, "hula": HULAConfig}


def make_agent(name: str, obs_shape: tuple[int, ...], act_dim: int, config: AgentConfig | None = None) -> BaseAgent:
    """Build agent ``name`` ("hiril" | "td3" | "iarl" | "hula") with ``config`` (default: its paper defaults)."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; choose one of {sorted(AGENTS)}")
    cfg = CONFIGS[name]() if config is None else config
    if type(cfg) is not CONFIGS[name]:
        raise TypeError(f"agent {name!r} needs a {CONFIGS[name].__name__}, got {type(cfg).__name__}")
    return AGENTS[name](obs_shape, act_dim, cfg)


def config_from_state(state: dict[str, Any], device: str = AgentConfig.device) -> AgentConfig:
    """Rebuild the config saved in ``BaseAgent.state_dict()`` (plain values; lists -> tuples), on
    ``device``: where the agent runs is the caller's choice, not the checkpoint's (a GPU run's
    checkpoint is evaluated or resumed on a CPU machine; the saved ``device`` is only a record)."""
    name = state.get("name")
    if name not in CONFIGS:
        raise ValueError(f"checkpoint names agent {name!r}; expected one of {sorted(CONFIGS)}")
    cls = CONFIGS[name]
    saved = state["config"]
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name not in saved or f.name == "device":
            continue  # a field added since the checkpoint was written keeps its default; the device is given
        v = saved[f.name]
        if isinstance(v, dict):
            v = BIQNConfig(**{k: tuple(x) if isinstance(x, list) else x for k, x in v.items()})
        elif isinstance(v, list):
            v = tuple(v)
        kw[f.name] = v
    return cls(**kw, device=device)


def agent_from_state(state: dict[str, Any], obs_shape: tuple[int, ...], act_dim: int,
                     device: str = AgentConfig.device) -> BaseAgent:
    """A ready agent on ``device`` from a ``state_dict()``: same config, weights, optimizers, counters, RNG
    (the torch generators' only from a state of the same device type: BaseAgent.load_state_dict)."""
    agent = make_agent(state["name"], obs_shape, act_dim, config_from_state(state, device))
    agent.load_state_dict(state)
    return agent
