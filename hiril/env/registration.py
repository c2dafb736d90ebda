"""gymnasium ids: hiril/Drive-S0-v0 .. hiril/Drive-S5-v0, the city scenarios hiril/Drive-C1-v0 ..
hiril/Drive-C4-v0 (hiril.env.city; C1, C2, C4 need the [city] extra) and hiril/Drive-v0 (scenario=PATH_OR_NAME).

String entry points, so registering imports neither SUMO (libsumo, traci) nor the env module.
Keyword arguments of gymnasium.make go to DriveEnv, e.g. ``backend="traci"`` (EnvConfig.backend).
"""

from __future__ import annotations

import gymnasium as gym

ENTRY_POINT = "hiril.env.drive_env:DriveEnv"
NUM_SCENARIOS = 6
CITY_SCENARIOS = ("c1", "c2", "c3", "c4")


def register_envs() -> None:
    """Register the ids (idempotent)."""
    for i in range(NUM_SCENARIOS):
        env_id = f"hiril/Drive-S{i}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"scenario": f"s{i}"})
    for name in CITY_SCENARIOS:
        env_id = f"hiril/Drive-{name.upper()}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=ENTRY_POINT, kwargs={"scenario": name})
    if "hiril/Drive-v0" not in gym.registry:
        gym.register(id="hiril/Drive-v0", entry_point=ENTRY_POINT)
